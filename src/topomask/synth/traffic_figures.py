"""Regenerate the traffic-element figures in ``docs/traffic-elements/``: ``python -m topomask.synth.traffic_figures``.

A tiny world with ``traffic_elements`` on and its r50 GT are built in a temporary folder; everything
drawn is read back from the written files (GT frames, front-camera images, the logs' side files):

- ``front_boxes.png``: the GT traffic-element boxes on the front camera of keyframes that carry them
  (images enlarged 4 x, nearest neighbour), labelled with their OpenLane-V2 attribute;
- ``bev_association.png``: the same keyframes in BEV (ego frame): GT centerlines, the lanes each element
  controls (``topology_lcte``) highlighted, and a line from each element to the end of every lane it controls.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from typing import Any

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ..av2 import SE3
from ..gt import build_dataset, read_collection
from .config import make_config
from .traffic import ATTRIBUTE_NAMES
from .traffic_boxes import SIDE_FILE
from .world import generate_world

DOCS = Path(__file__).resolve().parents[3] / "docs" / "traffic-elements"
ENLARGE = 4
CATEGORY_COLOURS = {1: "#ff3b30", 2: "#00c7ff"}


def _frames_with_links(gt_dir: Path, count: int) -> list[dict[str, Any]]:
    """Up to ``count`` GT frames with traffic elements, those whose elements control lanes first, one per log."""
    frames = [f for p in sorted(gt_dir.glob("data_dict_*_*.pkl")) for f in read_collection(p).values()
              if f["annotation"]["traffic_element"]]
    frames.sort(key=lambda f: (-int(f["annotation"]["topology_lcte"].sum() > 0),
                               -len(f["annotation"]["traffic_element"]), f["timestamp"]))
    chosen, logs = [], set()
    for f in frames:
        if f["meta_data"]["source_id"] not in logs:
            chosen.append(f)
            logs.add(f["meta_data"]["source_id"])
    return chosen[:count]


def front_boxes(frames: list[dict[str, Any]], data_root: Path, out: Path) -> None:
    fig, axes = plt.subplots(1, len(frames), figsize=(3.2 * len(frames), 4.6), squeeze=False)
    for ax, f in zip(axes[0], frames):
        img = cv2.imread(str(data_root / f["sensor"]["ring_front_center"]["image_path"]))[..., ::-1]
        ax.imshow(cv2.resize(img, None, fx=ENLARGE, fy=ENLARGE, interpolation=cv2.INTER_NEAREST))
        for t in f["annotation"]["traffic_element"]:
            (x1, y1), (x2, y2) = t["points"] * ENLARGE
            colour = CATEGORY_COLOURS[t["category"]]
            ax.add_patch(plt.Rectangle((x1, y1), x2 - x1, y2 - y1, fill=False, ec=colour, lw=1.5))
            ax.text(x1, y1 - 4, ATTRIBUTE_NAMES[t["attribute"]], color=colour, fontsize=7, va="bottom")
        ax.set_title(f"{f['meta_data']['source_id'][:8]} @ {f['timestamp']}", fontsize=7)
        ax.axis("off")
    fig.suptitle("GT traffic elements on ring_front_center (97 x 128 px, shown 4 x); red = light, cyan = sign",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def bev_association(frames: list[dict[str, Any]], logs_dir: Path, out: Path) -> None:
    fig, axes = plt.subplots(1, len(frames), figsize=(3.2 * len(frames), 5.6), squeeze=False)
    for ax, f in zip(axes[0], frames):
        ann = f["annotation"]
        side = json.loads((logs_dir / f["meta_data"]["source_id"] / SIDE_FILE).read_text())
        position = {e["id"]: np.asarray(e["position_m"]) for e in side["elements"]}
        entries = side["frames"][str(f["timestamp"])]
        ego_SE3_city = SE3(f["pose"]["rotation"], f["pose"]["translation"]).inverse()
        lcte = ann["topology_lcte"]
        for i, lane in enumerate(ann["lane_centerline"]):
            p = lane["points"]
            linked = lcte[i].any()
            ax.plot(-p[:, 1], p[:, 0], color="#ff9500" if linked else "0.6", lw=2.2 if linked else 1.0)
        for t, (item, entry) in enumerate(zip(ann["traffic_element"], entries)):
            q = ego_SE3_city.transform_points(position[entry["id"]][None])[0]
            colour = CATEGORY_COLOURS[item["category"]]
            ax.plot(-q[1], q[0], "s", color=colour, ms=6)
            ax.text(-q[1] + 1.5, q[0], ATTRIBUTE_NAMES[item["attribute"]], color=colour, fontsize=7)
            for i in np.flatnonzero(lcte[:, t]):
                end = ann["lane_centerline"][i]["points"][-1]
                ax.plot([-q[1], -end[1]], [q[0], end[0]], color=colour, lw=0.8, ls="--")
        ax.plot([0], [0], "k^", ms=7)
        ax.set_xlim(-25, 25)
        ax.set_ylim(-50, 85)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6)
        ax.set_title(f"{f['meta_data']['source_id'][:8]} @ {f['timestamp']}", fontsize=7)
    fig.suptitle("BEV, ego frame (x up = forward, r50 box): GT centerlines, controlled lanes orange, "
                 "element -> lane end dashed", fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=DOCS)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--frames", type=int, default=4)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        cfg = make_config("tiny", seed=args.seed, traffic_elements=True)
        root = generate_world(cfg, Path(tmp) / "world", progress=False)
        result = build_dataset(root, Path(tmp) / "gt", "r50", workers=1, progress=False)
        frames = _frames_with_links(result.out_dir, args.frames)
        front_boxes(frames, result.data_root, args.out / "front_boxes.png")
        bev_association(frames, root / "logs", args.out / "bev_association.png")
    print(f"figures written to {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
