"""Sanity plots of generated ground truth (matplotlib): one keyframe's centerlines, topology and dividers.

``python -m topomask.gt.plot --logs DIR --openlane-dict FILE --log LOG_ID --out docs/gt/frame.png``
draws the first keyframe of a log at r50 and r100 side by side, in the ego frame (x forward = up,
y left = left, like the BEV grid). ``python -m topomask.gt.plot splits --gt OUT --zones WORLD --out PNG``
draws, per city, the val/test zones and every log's trajectory coloured by its part in the Near split
and the Original split of a dataset built with ``python -m topomask.gt``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from topomask.av2 import SensorLog, find_logs
from topomask.gt.annotate import LogAnnotator
from topomask.gt.formats import read_data_dict
from topomask.gt.keyframes import log_segments
from topomask.gt.ranges import RANGES, RangeBox
from topomask.gt.splits import LogSummary
from topomask.gt.zones import ZoneSet, read_zone_file

PART_COLORS = {"train": "tab:blue", "val": "tab:orange", "test": "tab:red"}


def plot_annotation(ax: Any, annotation: dict[str, Any], box: RangeBox, title: str = "") -> None:
    """Draw centerlines (blue; orange in intersections), their directions, topology joints and dividers (grey)."""
    for item in annotation.get("lane_divider", []):
        p = item["points"]
        ax.plot(-p[:, 1], p[:, 0], color="0.55", lw=0.9, ls="--")
    for item in annotation["lane_centerline"]:
        p = item["points"]
        color = "tab:orange" if item["is_intersection_or_connector"] else "tab:blue"
        ax.plot(-p[:, 1], p[:, 0], color=color, lw=1.3)
        mid = len(p) // 2
        d = p[mid + 1] - p[mid - 1]
        ax.annotate("", xy=(-p[mid + 1, 1], p[mid + 1, 0]), xytext=(-p[mid + 1, 1] + d[1], p[mid + 1, 0] - d[0]),
                    arrowprops={"arrowstyle": "->", "color": color, "lw": 1.0})
    lanes = annotation["lane_centerline"]
    for i in np.flatnonzero(annotation["topology_lclc"].any(axis=1)):
        end = lanes[i]["points"][-1]
        ax.plot(-end[1], end[0], "o", ms=3, color="tab:green")
    ax.plot(0, 0, marker=(3, 0, 0), ms=9, color="k")
    ax.add_patch(plt.Rectangle((-box.half_y, -box.half_x), 2 * box.half_y, 2 * box.half_x, fill=False, lw=0.8))
    ax.set_xlim(-box.half_y - 2, box.half_y + 2)
    ax.set_ylim(-box.half_x - 2, box.half_x + 2)
    ax.set_aspect("equal")
    ax.set_xlabel("-y (m, right)")
    ax.set_ylabel("x (m, forward)")
    ax.set_title(title, fontsize=9)


def plot_split(ax: Any, logs: list[LogSummary], zones: ZoneSet, assignment: dict[str, str], city: str,
               title: str = "") -> None:
    """One city's val/test zones (filled) and its logs' trajectories coloured by part (city frame, metres)."""
    for part in ("val", "test"):
        for poly in zones.zones.get(city, {}).get(part, []):
            ax.fill(poly[:, 0], poly[:, 1], color=PART_COLORS[part], alpha=0.15, lw=0)
    for log in logs:
        if log.city == city and log.log_id in assignment:
            ax.plot(log.trajectory_xy[:, 0], log.trajectory_xy[:, 1], color=PART_COLORS[assignment[log.log_id]],
                    lw=1.5)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    ax.tick_params(labelsize=7)


def plot_splits_main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description="plot Original vs Near split trajectories per city")
    parser.add_argument("--gt", required=True, help="output folder of python -m topomask.gt (both splits built)")
    parser.add_argument("--zones", required=True, help="zone file or synthetic world folder")
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    gt = Path(args.gt)
    zones = read_zone_file(args.zones)
    logs = [LogSummary.from_json(json.loads(p.read_text())) for p in sorted(gt.glob("logs/*/log.json"))]
    splits = {n: json.loads((gt / "splits" / f"{n}.json").read_text()) for n in ("original", "near")}
    cities = sorted({log.city for log in logs})
    fig, axes = plt.subplots(2, len(cities), figsize=(2.6 * len(cities), 5.6), squeeze=False)
    for row, name in enumerate(("original", "near")):
        overlap = splits[name]["overlap"]
        for col, city in enumerate(cities):
            plot_split(axes[row, col], logs, zones, splits[name]["assignment"], city, f"{name}: {city}")
        axes[row, 0].set_ylabel(f"{name}\nval {100 * (overlap['val'] or 0):.0f}% / test "
                                f"{100 * (overlap['test'] or 0):.0f}% within 5 m", fontsize=8)
    fig.suptitle("trajectories: train blue, val orange, test red; shaded: val/test zones", fontsize=9)
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "splits":
        plot_splits_main(argv[1:])
        return
    parser = argparse.ArgumentParser(description="plot one keyframe's ground truth at r50 and r100")
    parser.add_argument("--logs", required=True)
    parser.add_argument("--openlane-dict", default=None, help="OpenLane-V2 data_dict (else 2 Hz keyframes)")
    parser.add_argument("--log", required=True, help="log id")
    parser.add_argument("--frame", type=int, default=0, help="keyframe index in the segment")
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    log_dir = next(p for p in find_logs(args.logs) if p.name == args.log)
    log = SensorLog(log_dir)
    amap, poses = log.map, log.poses
    segment = log_segments(log, read_data_dict(args.openlane_dict) if args.openlane_dict else None)[0]
    ts = segment.timestamps_ns[args.frame]
    fig, axes = plt.subplots(1, 2, figsize=(11, 10), gridspec_kw={"width_ratios": [1, 2]})
    for ax, name in zip(axes, ("r50", "r100")):
        ann = LogAnnotator(amap, RANGES[name]).annotate(poses.at(ts))
        title = (f"{name}: {len(ann['lane_centerline'])} centerlines, {int(ann['topology_lclc'].sum())} edges, "
                 f"{len(ann['lane_divider'])} dividers\nlog {args.log[:8]} ({amap.city_name}), segment "
                 f"{segment.segment_id[:8]}, t={ts}")
        plot_annotation(ax, ann, RANGES[name], title)
    fig.tight_layout()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)


if __name__ == "__main__":
    main()
