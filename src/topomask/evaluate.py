"""``python -m topomask.evaluate GT PRED``: score an OpenLane-V2 submission.

Prints a table, or with ``--json`` one JSON object with ``DET_l, DET_l_ch, TOP_ll, OLS_l,
DET_l_per_threshold`` (plus ``DET_t, TOP_lt, OLS`` when the GT has traffic elements).
Exit status 2 on malformed input, with a message naming the file, frame, instance and field.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from topomask.metrics import TOPOLOGY_MODES, EvaluationInputError, evaluate

_TABLE_KEYS = ("DET_l", "DET_l_ch", "TOP_ll", "OLS_l", "DET_t", "TOP_lt", "OLS")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m topomask.evaluate", description=__doc__.split("\n")[0])
    p.add_argument("gt", help="ground-truth pickle ({(split, segment, timestamp): {'annotation': ...}})")
    p.add_argument("pred", help="submission pickle ({'results': {token: {'predictions': ...}}, ...})")
    p.add_argument("--topology", choices=list(TOPOLOGY_MODES), default="v1.1",
                   help="topology metric mode: v1.1 as shipped, remapped (P + 1[P > 0.05]), "
                        "fixed (rank threshold and penalty 0.01); default v1.1")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.add_argument("--workers", type=int, default=1, help="processes to split frames over (default 1)")
    return p


def format_table(metrics: dict) -> str:
    """A small fixed-width table of the headline metrics (x100, as papers print them)."""
    rows = [(k, metrics[k]) for k in _TABLE_KEYS if k in metrics]
    rows += [(f"DET_l@{t}m", v) for t, v in metrics["DET_l_per_threshold"].items()]
    rows += [(f"DET_l_ch@{t}m", v) for t, v in metrics["DET_l_ch_per_threshold"].items()]
    width = max(len(k) for k, _ in rows)
    lines = [f"topology mode: {metrics['topology']}   frames: {metrics['frames']}"]
    lines += [f"{k:<{width}}  {100 * v:6.2f}" for k, v in rows]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        metrics = evaluate(args.gt, args.pred, args.topology, workers=args.workers, progress=not args.json)
    except EvaluationInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        keys = [k for k in (*_TABLE_KEYS, "DET_l_per_threshold", "DET_l_ch_per_threshold", "frames", "topology")
                if k in metrics]
        print(json.dumps({k: metrics[k] for k in keys}))
    else:
        print(format_table(metrics))
    return 0


if __name__ == "__main__":
    sys.exit(main())
