"""Shape statistics of OpenLane-V2 r50 GT centerlines: real AV2 frames next to the synthetic world.

For each frame's centerlines (201 points, ego frame, from ``topomask.gt``) it prints

* the heading change of each line (range of the unwrapped heading along it, degrees) and the share
  of lines above 30 / 60 / 90 degrees, for mid-block (``is_intersection_or_connector`` false) and
  intersection lines separately;
* the minimum curvature radius (metres) of each mid-block line: the circumradius of the points 5 m
  before and after each point along the line (a 10 m baseline, so the corners of AV2's coarse
  boundary polylines do not read as kinks); lines shorter than 10 m are skipped.

Run from the repository root::

    .venv/bin/python benchmarks/lane_shape_stats.py [--default-logs N] [--frames-per-log F]

Real frames come from av2-api's real test logs where present (``docs/reference/data-formats.md``, "Real test
data"; the column is left out otherwise); the synthetic frames from the ``tiny`` preset (one log per city,
like ``topomask.raster.report.synth_gt``) and, with ``--default-logs N``, from N logs per city of the ``default``
preset, written with minimal sensors into a temporary folder.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
AV2_DATA = REPO / ".." / "shared" / "data" / "av2-api-testdata"
BASELINE_M = 5.0
HEADING_THRESHOLDS_DEG = (30.0, 60.0, 90.0)
RADIUS_THRESHOLDS_M = (10.0, 20.0, 30.0, 50.0)


def heading_change_deg(points: np.ndarray) -> float:
    """Range (max - min) of the unwrapped heading along a (K, >=2) polyline, degrees."""
    step = np.diff(points[:, :2], axis=0)
    step = step[np.linalg.norm(step, axis=1) > 1e-6]
    if len(step) == 0:
        return 0.0
    return float(np.degrees(np.ptp(np.unwrap(np.arctan2(step[:, 1], step[:, 0])))))


def min_radius_m(points: np.ndarray, baseline_m: float = BASELINE_M) -> float:
    """Smallest circumradius (m) of the (s - b, s, s + b) point triples along a (K, >=2) polyline.

    ``inf`` for a straight line or one shorter than ``2 b``.
    """
    xy = points[:, :2].astype(np.float64)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    if s[-1] < 2 * baseline_m:
        return float("inf")
    mid = np.arange(baseline_m, s[-1] - baseline_m + 1e-9, 0.5)

    def at(q: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(q, s, xy[:, 0]), np.interp(q, s, xy[:, 1])], axis=1)

    a, b, c = at(mid - baseline_m), at(mid), at(mid + baseline_m)
    ab, bc, ca = (np.linalg.norm(u - v, axis=1) for u, v in ((a, b), (b, c), (c, a)))
    cross = np.abs((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])
    radius = np.where(cross > 1e-9, ab * bc * ca / np.maximum(2 * cross, 1e-12), np.inf)
    return float(radius.min())


def frames_of(data_root: Path, frames_per_log: int) -> list[dict]:
    """Dense (201-point) r50 annotations of ``frames_per_log`` evenly spread poses of every log under ``data_root``."""
    from topomask.av2 import find_logs, read_map, read_poses
    from topomask.gt.annotate import LogAnnotator
    from topomask.gt.ranges import get_range

    out = []
    for log in find_logs(data_root):
        poses = read_poses(log)
        annotator = LogAnnotator(read_map(log), get_range("r50"))
        picks = np.unique(np.linspace(0, len(poses.timestamps_ns) - 1, frames_per_log).astype(int))
        out += [annotator.annotate(poses.at(int(ts))) for ts in poses.timestamps_ns[picks]]
    return out


def stats(frames: list[dict]) -> dict[str, str]:
    """Rows of the printed table for one set of frames."""
    lines = [lane for f in frames for lane in f["lane_centerline"]]
    mid = [np.asarray(x["points"]) for x in lines if not x["is_intersection_or_connector"]]
    junction = [np.asarray(x["points"]) for x in lines if x["is_intersection_or_connector"]]
    rows = {"frames / lines (mid-block + intersection)": f"{len(frames)} / {len(mid)} + {len(junction)}"}
    for name, group in (("mid-block", mid), ("intersection", junction)):
        h = np.array([heading_change_deg(p) for p in group])
        if len(h) == 0:
            rows[f"{name} heading change"] = "-"
            continue
        rows[f"{name} heading change p50 / p90 / max (deg)"] = (f"{np.median(h):.1f} / {np.percentile(h, 90):.1f}"
                                                               f" / {h.max():.1f}")
        rows[f"{name} share > 30 / 60 / 90 deg"] = " / ".join(f"{np.mean(h > t):.3f}" for t in HEADING_THRESHOLDS_DEG)
    r = np.array([min_radius_m(p) for p in mid])
    r = r[np.isfinite(r)]
    if len(r):
        rows["mid-block min radius p5 / p50 / min (m)"] = (f"{np.percentile(r, 5):.1f} / {np.median(r):.1f}"
                                                        f" / {r.min():.1f}")
        rows["mid-block share min radius < 10 / 20 / 30 / 50 m"] = " / ".join(
            f"{np.mean(r < t):.3f}" for t in RADIUS_THRESHOLDS_M)
    all_h = np.array([heading_change_deg(np.asarray(x["points"])) for x in lines])
    rows["all lines share > 30 / 60 / 90 deg"] = " / ".join(f"{np.mean(all_h > t):.3f}" for t in HEADING_THRESHOLDS_DEG)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames-per-log", type=int, default=4)
    parser.add_argument("--default-logs", type=int, default=0, help="also N logs per city of the default preset")
    args = parser.parse_args()
    from topomask.synth import generate_world, make_config

    columns: dict[str, dict[str, str]] = {}
    if AV2_DATA.is_dir():
        columns["real AV2"] = stats(frames_of(AV2_DATA, args.frames_per_log))
    sensors = {"workers": 1, "lidar": {"beams": 4, "azimuth_steps": 90}}
    worlds = [("synth tiny", make_config("tiny", seed=0, logs_per_city=1, keyframes_per_log=4, **sensors))]
    if args.default_logs:
        worlds.append(("synth default", make_config("default", seed=0, logs_per_city=args.default_logs,
                                                    keyframes_per_log=8, **sensors)))
    with tempfile.TemporaryDirectory(prefix="lane-shape-stats-") as tmp:
        for name, cfg in worlds:
            root = generate_world(cfg, out=Path(tmp) / name.replace(" ", "_"), progress=False)
            columns[name] = stats(frames_of(root, args.frames_per_log))
    keys = list(dict.fromkeys(k for col in columns.values() for k in col))
    width = max(len(k) for k in keys)
    print(f"{'r50 GT centerlines':<{width}}  " + "  ".join(f"{c:>22}" for c in columns))
    for k in keys:
        print(f"{k:<{width}}  " + "  ".join(f"{col.get(k, '-'):>22}" for col in columns.values()))


if __name__ == "__main__":
    main()
