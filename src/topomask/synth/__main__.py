"""``python -m topomask.synth --preset {tiny,default} [--out DIR] [--seed S] [--workers N] [--traffic-elements]``."""

from __future__ import annotations

import argparse
import sys
import time

from .config import PRESETS, make_config
from .world import generate_world, world_root


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m topomask.synth", description=__doc__)
    ap.add_argument("--preset", choices=sorted(PRESETS), default="default")
    ap.add_argument("--out", default=None, help="world root (default: $TOPOMASK_CACHE/synth/<hash> or ~/.cache/...)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--traffic-elements", action="store_true",
                    help="add traffic lights and road signs and their front-camera boxes (docs/traffic-elements.md)")
    args = ap.parse_args(argv)
    try:
        cfg = make_config(args.preset, seed=args.seed, workers=args.workers, traffic_elements=args.traffic_elements)
        t0 = time.perf_counter()
        root = generate_world(cfg, args.out)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"world: {root} ({time.perf_counter() - t0:.1f} s; cache key {world_root(cfg, None).name})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
