"""``python -m topomask.gt``: AV2 logs -> OpenLane-V2-format ground truth for one range and split.

Example::

    python -m topomask.gt --logs /data/av2/sensor --out /data/olv2-r50 --range r50 --split near \\
        --openlane-dict data_dict_subset_A.json --zones zones.json
"""

from __future__ import annotations

import argparse
import json
import sys

from topomask.gt.build import GroundTruthBuildError, build_dataset
from topomask.gt.ranges import RANGES
from topomask.gt.splits import SPLIT_NAMES


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m topomask.gt", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--logs", required=True, help="folder of AV2 sensor logs (searched recursively) or a "
                        "synthetic world folder (world.json, logs/, COMPLETE)")
    parser.add_argument("--out", required=True, help="output folder; reruns resume")
    parser.add_argument("--range", default="r50", help=f"range box: {', '.join(RANGES)} (default r50)")
    parser.add_argument("--split", default=None, help=f"split: {', '.join(SPLIT_NAMES)} (default original; with "
                        "--split-json: any name, default the file's stem)")
    parser.add_argument("--openlane-dict", default=None, help="OpenLane-V2 data_dict_subset_A.json: keyframes and "
                        "original split of real logs")
    parser.add_argument("--split-json", default=None, help="released split JSON in data_dict format (e.g. the "
                        "TopoMaskV3 authors' data_dict_subset_A_near.json)")
    parser.add_argument("--zones", default=None, help="zone file {zones, far_folds} for near/far (a synthetic "
                        "world brings its own)")
    parser.add_argument("--lilja", default=None, help="checkout of LiljaAdam/geographical-splits: near/far from "
                        "its log lists")
    parser.add_argument("--lane-types", default=None, help="comma-separated AV2 lane types kept as centerlines "
                        "(default all: VEHICLE,BIKE,BUS)")
    parser.add_argument("--info-json", action="store_true", help="also write the split as an OpenLane-V2 release "
                        "in the official layout under <out>/release/<split>/ (info JSONs, linked images)")
    parser.add_argument("--workers", type=int, default=None, help="processes (default: CPU count)")
    parser.add_argument("--skip-bad-logs", action="store_true", help="write the split even if some logs failed")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random original split of unmatched logs")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.range not in RANGES:
        print(f"error: unknown range {args.range!r}; valid ranges: {', '.join(RANGES)}", file=sys.stderr)
        return 2
    if args.split_json is None and args.split is not None and args.split not in SPLIT_NAMES:
        print(f"error: unknown split {args.split!r}; valid splits: {', '.join(SPLIT_NAMES)} "
              "(or pass --split-json FILE)", file=sys.stderr)
        return 2
    lane_types = tuple(t.strip() for t in args.lane_types.split(",")) if args.lane_types else None
    try:
        result = build_dataset(
            args.logs, args.out, args.range, args.split, openlane_dict=args.openlane_dict,
            split_json=args.split_json, zones=args.zones, lilja=args.lilja, lane_types=lane_types,
            info_json=args.info_json, workers=args.workers, progress=not args.no_progress,
            skip_bad_logs=args.skip_bad_logs, seed=args.seed,
        )
    except GroundTruthBuildError as exc:
        print(f"error: {exc}\nthe other logs are complete under {args.out}; fix or remove the failed logs and "
              "rerun (finished logs are not redone), or pass --skip-bad-logs", file=sys.stderr)
        return 1
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    split = result.split
    frames = {p: len(json.loads(result.data_dict_path.read_text())[p]) for p in ("train", "val", "test")}
    print(f"split {split.name}: logs {split.counts()} (segments {frames}); {split.rule}")
    overlap = split.overlap
    for part in ("val", "test"):
        share = overlap.get(part)
        if share is not None:
            print(f"overlap {part}: {100 * share:.1f}% of {overlap[f'{part}_keyframes']} keyframes within "
                  f"{overlap['radius_m']:g} m of a train keyframe")
    if split.left_out:
        print(f"left out: {len(split.left_out)} log(s)")
    if result.failures:
        print(f"skipped {len(result.failures)} failed log(s)", file=sys.stderr)
    for part, path in result.collections.items():
        print(f"{part}: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
