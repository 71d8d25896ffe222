"""``python -m topomask.viz``: pictures of a trained run's predictions against the GT.

    python -m topomask.viz runs/train/<hash>                      # frame 0, mask output
    python -m topomask.viz runs/train/<hash> --frames 0 5 9 --output-type fusion --out docs/figures

For each frame: ``<out>/<hash>_<frame>_<output>_bev.png`` (GT vs predictions in BEV, direction
arrows, topology edges, height as colour) and ``..._cams.png`` (the same lanes in the seven camera
images). The predictions are re-decoded from the run's cached raw outputs under the run's decode
settings (or ``decode.*`` overrides given as ``key=value``), never by re-running the network.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from topomask.harness.figures import draw_bev, draw_cameras
from topomask.harness.jobs import data_key
from topomask.harness.pipeline import builder
from topomask.harness.raw_cache import RawCache, cache_path
from topomask.harness.records import read_record
from topomask.harness.resolvers import register_resolvers


def run_inputs(trained_dir: Path, overrides: list[str]) -> tuple[DictConfig, RawCache, dict]:
    """The config (the run's, with ``decode.*`` ``overrides``), cached raw outputs and GT frames of the finished
    training run in ``trained_dir``.

    Raises:
        FileNotFoundError: not a finished training run, or it has no cached raw outputs.
    """
    register_resolvers()
    record = read_record(trained_dir)
    if record is None:
        raise FileNotFoundError(f"{trained_dir}: no final_metrics.json (not a finished training run)")
    cfg = OmegaConf.merge(OmegaConf.create(record.config), OmegaConf.from_dotlist(overrides))
    raw_file = cache_path(trained_dir, data_key(cfg))
    if not raw_file.is_file():
        raise FileNotFoundError(f"{raw_file}: no cached raw outputs; run `python -m topomask.run task=eval` first")
    return cfg, RawCache(raw_file), builder(cfg, "ground_truth")(cfg)


def decode_frames(cfg: DictConfig, raw: Mapping, output_type: str) -> dict:
    """The submission ``results`` of ``output_type`` for the raw frames ``raw``, under ``cfg``'s decode settings."""
    decode_cfg = OmegaConf.to_container(cfg.decode, resolve=True)
    return builder(cfg, "decoder")(raw, output_type=output_type, decode=decode_cfg, cfg=cfg)["results"]


def render_run(trained_dir: Path, frames: list[int], output_type: str, out: Path, overrides: list[str]) -> list[Path]:
    """Draw ``frames`` (indices into the sorted evaluation frames) of the run in ``trained_dir``."""
    cfg, raw, gt = run_inputs(trained_dir, overrides)
    keys = sorted(raw)
    chosen = {keys[i]: raw[keys[i]] for i in frames if i < len(keys)}
    if not chosen:
        raise IndexError(f"frames {frames} out of range: the run has {len(keys)} evaluation frames")
    predictions = decode_frames(cfg, chosen, output_type)
    from topomask.harness.stack import dataset

    data_root = Path(dataset(cfg)["data_root"])
    extent = (*cfg.range.x_m, *cfg.range.y_m)
    paths = []
    for index, key in zip(frames, chosen):
        stem = f"{trained_dir.name}_{index:03d}_{output_type}"
        title = f"{trained_dir.name} frame {index} {key} ({output_type}, tau={cfg.decode.tau})"
        paths.append(draw_bev(gt[key], predictions[key], out / f"{stem}_bev.png", title, extent))
        paths.append(draw_cameras(gt[key], predictions[key], data_root, out / f"{stem}_cams.png"))
    return paths


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m topomask.viz", description=__doc__.split("\n")[0])
    parser.add_argument("run", type=Path, help="a training run folder (runs/train/<hash>)")
    parser.add_argument("overrides", nargs="*", help="decode.* overrides, e.g. decode.tau=0.5")
    parser.add_argument("--frames", type=int, nargs="+", default=[0])
    parser.add_argument("--output-type", default="mask", choices=["bezier", "mask", "fusion"])
    parser.add_argument("--out", type=Path, default=Path("reports") / "figures")
    args = parser.parse_intermixed_args(argv)
    try:
        paths = render_run(args.run, args.frames, args.output_type, args.out, args.overrides)
    except (FileNotFoundError, IndexError, ValueError) as err:
        print(f"[topomask] viz: {err}", file=sys.stderr)
        return 1
    print("\n".join(str(p) for p in paths))
    return 0


if __name__ == "__main__":
    sys.exit(main())
