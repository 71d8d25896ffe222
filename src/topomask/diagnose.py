"""``python -m topomask.diagnose``: why a trained run's lanes miss DET_l, pieces against extent.

    python -m topomask.diagnose runs/train/<hash>                          # mask output, confidence >= 0.5
    python -m topomask.diagnose runs/train/<hash> decode.tau=0.7 --output-type fusion --json diag.json

Prints, on the run's evaluation frames (re-decoded from its cached raw outputs, never by re-running the network):
predicted pieces per GT lane, the share of GT lanes covered, the recall each Fréchet threshold could reach with a
perfect ranking, and for each GT lane's nearest prediction its start, end and lateral errors
(:mod:`topomask.metrics.extent` defines each).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from topomask.io import write_json_atomic
from topomask.lit.predictions import OUTPUT_TYPES
from topomask.metrics.extent import ExtentDiagnosis, diagnose
from topomask.viz import decode_frames, run_inputs


def diagnose_run(trained_dir: Path, output_type: str, overrides: list[str], min_confidence: float
                 ) -> ExtentDiagnosis:
    """The :class:`ExtentDiagnosis` of ``output_type`` of the run in ``trained_dir`` on its evaluation frames."""
    cfg, raw, gt = run_inputs(trained_dir, overrides)
    return diagnose(gt, decode_frames(cfg, raw, output_type), min_confidence)


def summary(d: ExtentDiagnosis) -> str:
    """A few lines of text."""
    n = d.nearest
    ceiling = ", ".join(f"{t} m {v * 100:.1f} %" for t, v in d.ceiling.items())
    return "\n".join([
        f"{d.frames} frames, {d.gt_lanes} GT lanes, {d.predictions} predictions with confidence >= "
        f"{d.min_confidence:g} ({d.along_no_gt_lane} along no GT lane)",
        f"pieces per GT lane {d.pieces_per_gt_lane:.2f}: none {d.share_without_piece * 100:.1f} %, one "
        f"{d.share_one_piece * 100:.1f} %, three or more {d.share_three_or_more * 100:.1f} %; GT length covered "
        f"{d.coverage * 100:.1f} %",
        f"GT lanes with a prediction within relaxed Frechet (DET_l's recall ceiling): {ceiling}",
        f"nearest prediction of {n['lanes']:.0f} GT lanes (medians): start error {n['start_m']:.2f} m, end error "
        f"{n['end_m']:.2f} m, lateral {n['lateral_m']:.2f} m; length {n['pred_length_m']:.1f} m against the GT's "
        f"{n['gt_length_m']:.1f} m; an end error over twice the lateral in "
        f"{n['share_ends_over_twice_lateral'] * 100:.1f} %",
    ])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m topomask.diagnose", description=__doc__.split("\n")[0])
    parser.add_argument("run", type=Path, help="a training run folder (runs/train/<hash>)")
    parser.add_argument("overrides", nargs="*", help="decode.* overrides, e.g. decode.tau=0.7")
    parser.add_argument("--output-type", default="mask", choices=OUTPUT_TYPES)
    parser.add_argument("--min-confidence", type=float, default=0.5)
    parser.add_argument("--json", type=Path, default=None, help="also write the figures to this JSON file")
    args = parser.parse_intermixed_args(argv)
    try:
        result = diagnose_run(args.run, args.output_type, args.overrides, args.min_confidence)
    except (FileNotFoundError, KeyError, ValueError) as err:
        print(f"[topomask] diagnose: {err}", file=sys.stderr)
        return 1
    print(summary(result))
    if args.json is not None:
        write_json_atomic(args.json, {"run": str(args.run), "output_type": args.output_type,
                                      "overrides": args.overrides, **result.as_dict()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
