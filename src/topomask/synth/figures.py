"""Regenerate the synthetic-world figures in ``docs/synth/``: ``python -m topomask.synth.figures``.

Everything is read back from generated AV2 files with the shared reader ``topomask.av2``:

- ``contact_sheet.png``: one keyframe at the default resolution: the seven ring cameras in their
  AV2 ring layout, the BEV map (lane centre lines coloured by direction of travel) and the LiDAR
  BEV coloured by intensity, both in the ego frame.
- ``city_<CODE>.png``: one per city style: the city's lane map coloured by height, and three
  front cameras of one keyframe at a larger resolution (``camera.scale`` = 0.2).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ..av2 import SensorLog, read_lidar_sweep
from .config import make_config
from .world import _city, generate_world

DOCS = Path(__file__).resolve().parents[3] / "docs" / "synth"
LAYOUT = (
    ("ring_front_left", 0, 0), ("ring_front_center", 0, 1), ("ring_front_right", 0, 2),
    ("ring_side_left", 1, 0), ("ring_side_right", 1, 2), ("ring_rear_left", 2, 0), ("ring_rear_right", 2, 2),
)


def _image(log: SensorLog, cam: str, ts: int) -> np.ndarray:
    return cv2.imread(str(log.camera_path(cam, ts)))[..., ::-1]


def _centre(lane) -> np.ndarray:  # type: ignore[no-untyped-def]
    from ..av2 import compute_midpoint_line

    return compute_midpoint_line(lane.left_boundary, lane.right_boundary, 10)[0]


def contact_sheet(log_dir: Path, out: Path) -> None:
    log = SensorLog(log_dir)
    ts = int(log.lidar_timestamps()[len(log.lidar_timestamps()) // 2])
    ego_SE3_city = log.poses.at(ts).inverse()
    fig = plt.figure(figsize=(15, 9.5))
    grid = fig.add_gridspec(3, 5, width_ratios=[1, 1, 1, 1.15, 1.15])
    for cam, r, c in LAYOUT:
        ax = fig.add_subplot(grid[r, c] if cam != "ring_front_center" else grid[0:2, 1])
        ax.imshow(_image(log, cam, ts), interpolation="nearest")
        ax.set_title(cam, fontsize=8)
        ax.axis("off")
    ax = fig.add_subplot(grid[:, 3])
    for area in log.map.drivable_areas.values():
        p = ego_SE3_city.transform_points(area)
        ax.fill(-p[:, 1], p[:, 0], color="0.88", lw=0)
    for lane in log.map.lane_segments.values():
        p = ego_SE3_city.transform_points(_centre(lane))
        d = p[-1, :2] - p[0, :2]
        hue = (np.arctan2(d[1], d[0]) / (2 * np.pi)) % 1.0
        colour = matplotlib.colors.hsv_to_rgb([hue, 0.9, 0.85])
        ax.plot(-p[:, 1], p[:, 0], color=colour, lw=1.6 if lane.is_intersection else 2.2,
                ls=":" if lane.is_intersection else "-")
        ax.annotate("", xy=(-p[-1, 1], p[-1, 0]), xytext=(-p[-2, 1], p[-2, 0]),
                    arrowprops={"arrowstyle": "->", "color": colour, "lw": 1.2})
    ax.plot([0], [0], "k^", ms=8)
    ax.set_xlim(-30, 30)
    ax.set_ylim(-55, 55)
    ax.set_aspect("equal")
    ax.set_title("HD map, ego frame (x up = forward)\ncentre lines coloured by direction; dotted = junction",
                 fontsize=8)
    ax = fig.add_subplot(grid[:, 4])
    pts = read_lidar_sweep(log.lidar_path(ts))
    order = np.argsort(pts[:, 3])
    sc = ax.scatter(-pts[order, 1], pts[order, 0], c=pts[order, 3], s=0.4, cmap="inferno",
                    norm=matplotlib.colors.LogNorm(vmin=3, vmax=200))
    ax.plot([0], [0], "c^", ms=8)
    ax.set_facecolor("black")
    ax.set_xlim(-30, 30)
    ax.set_ylim(-55, 55)
    ax.set_aspect("equal")
    ax.set_title(f"LiDAR sweep ({len(pts)} points), intensity", fontsize=8)
    fig.colorbar(sc, ax=ax, fraction=0.04, pad=0.01)
    fig.suptitle(f"topomask synthetic world: log {log.log_id} ({log.city_name}), keyframe {ts}", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def city_picture(cfg, city_index: int, log_dir: Path, out: Path) -> None:  # type: ignore[no-untyped-def]
    city = _city(cfg, city_index)
    st = city.style
    log = SensorLog(log_dir)
    ts = int(log.lidar_timestamps()[1])
    fig = plt.figure(figsize=(16, 5.2))
    grid = fig.add_gridspec(1, 4, width_ratios=[1.25, 1, 0.75, 1])
    ax = fig.add_subplot(grid[0])
    for area in city.cmap.drivable_areas.values():
        ax.fill(area[:, 0], area[:, 1], color="0.85", lw=0)
    z = np.concatenate([ln.left[:, 2] for ln in city.cmap.lanes.values()])
    norm = matplotlib.colors.Normalize(z.min(), z.max())
    for lane in city.cmap.lanes.values():
        c = 0.5 * (lane.left[[0, -1]] + lane.right[[0, -1]]) if len(lane.left) != len(lane.right) else None
        pts = 0.5 * (lane.left + lane.right) if c is None else c
        ax.plot(pts[:, 0], pts[:, 1], color=plt.cm.viridis(norm(pts[:, 2].mean())), lw=0.6)
    for e1, e2 in city.cmap.crossings.values():
        ax.plot(*np.concatenate([e1, e2[::-1], e1[:1]])[:, :2].T, color="k", lw=0.5)
    xy = log.poses.translation
    ax.plot(xy[:, 0], xy[:, 1], "r-", lw=2)
    ax.set_aspect("equal")
    ax.set_title(f"{city.code}: lanes coloured by height {z.min():.0f}-{z.max():.0f} m; red = this drive", fontsize=8)
    ax.tick_params(labelsize=6)
    for k, cam in enumerate(("ring_front_left", "ring_front_center", "ring_front_right")):
        a = fig.add_subplot(grid[k + 1])
        a.imshow(_image(log, cam, ts))
        a.set_title(cam, fontsize=8)
        a.axis("off")
    fig.suptitle(
        f"{city.code} - {st.archetype}: {st.layout} layout, block {st.block_m:.0f} m, "
        f"lane width {st.lane_width_m:.2f} m, "
        f"up to {st.arterial_lanes} lane(s)/direction{', median + turn pockets' if st.turn_pockets else ''}, "
        f"centre {st.centre_mark}, edge {st.edge_mark}, crosswalks {st.crosswalk_style}, max grade "
        f"{100 * st.max_grade:.1f} %",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=DOCS)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        small = make_config("default", seed=args.seed, logs_per_city=1, keyframes_per_log=6)
        root = generate_world(small, Path(tmp) / "default-res")
        doc = json.loads((root / "world.json").read_text())
        by_city = {m["city_index"]: log_id for log_id, m in doc["logs"].items()}
        contact_sheet(root / "logs" / by_city[0], args.out / "contact_sheet.png")
        big = make_config("default", seed=args.seed, logs_per_city=1, keyframes_per_log=3, camera={"scale": 0.2})
        root = generate_world(big, Path(tmp) / "large-res")
        doc = json.loads((root / "world.json").read_text())
        for log_id, m in doc["logs"].items():
            city_picture(big, m["city_index"], root / "logs" / log_id, args.out / f"city_{m['city']}.png")
    print(f"figures written to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
