"""Collecting an OpenLane-V2 info tree into pickles: topomask.gt.release against the official devkit, one run.

    python benchmarks/evaluate_speed.py --setup-devkit      # once: the devkit side venv
    python benchmarks/collect_speed.py [--frames 96] [--lanes 45]

Writes a release of ``--frames`` info JSONs (``topomask.gt.release.write_release_tree``: ``--lanes`` centerlines of
201 points each, 2/3 of the frames in train, the rest in val; every camera image a link to one small JPEG), then
collects it twice: with the unmodified devkit's ``collect()`` (what its ``preprocess.py`` runs; in its side venv,
through benchmarks/_devkit_runner.py) and with ``topomask.gt.release.collect_info_tree`` (what ``data=openlane_v2``
runs on a release without pickles). Prints both wall times, their ratio, whether the two give the same lanes, the
bytes per info JSON and per collected frame, and both scaled to the full Subset-A release (32,099 frames).
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from topomask.gt.release import collect_info_tree, detect_layout, write_release_tree

REPO = Path(__file__).resolve().parents[1]
DEFAULT_VENV = REPO / ".cache" / "devkit-venv"
FULL_RELEASE_FRAMES = 32_099
CAMERAS = ("ring_front_center", "ring_front_left", "ring_front_right", "ring_rear_left", "ring_rear_right",
           "ring_side_left", "ring_side_right")


def make_frames(n_frames: int, lanes: int, image: str, seed: int = 0) -> list[tuple[str, dict]]:
    """``(part, frame)`` pairs in pickle conventions: ``lanes`` random smooth 201-point centerlines per frame."""
    rng = np.random.default_rng(seed)
    frames = []
    for i in range(n_frames):
        part = "train" if i % 3 else "val"
        segment = f"{(0 if part == 'train' else 10000) + i // 32:05d}"
        ts = 315970000000000000 + 500_000_000 * i
        s = np.linspace(0.0, 1.0, 201)[:, None]
        starts = rng.uniform([-50, -25, -1], [50, 25, 1], (lanes, 3))
        ends = rng.uniform([-50, -25, -1], [50, 25, 1], (lanes, 3))
        points = (starts[:, None] * (1 - s) + ends[:, None] * s).astype(np.float32)
        sensor = {cam: {"image_path": image, "extrinsic": {"rotation": np.eye(3), "translation": np.zeros(3)},
                        "intrinsic": {"K": np.eye(3), "distortion": np.zeros(3)}} for cam in CAMERAS}
        frames.append((part, {
            "version": "v2.0", "segment_id": segment, "timestamp": ts,
            "meta_data": {"source": "argoverse2", "source_id": f"log-{segment}"}, "sensor": sensor,
            "pose": {"rotation": np.eye(3), "translation": rng.uniform(0, 1000, 3)},
            "annotation": {"lane_centerline": [{"id": k, "points": points[k], "is_intersection_or_connector": False}
                                               for k in range(lanes)],
                           "traffic_element": [],
                           "topology_lclc": (rng.random((lanes, lanes)) < 0.03).astype(np.int8),
                           "topology_lcte": np.zeros((lanes, 0), np.int8)}}))
    return frames


def devkit_collect(python: Path, root: Path, out: Path) -> float:
    """Seconds the devkit's collect of both parts takes (its process start and import included)."""
    start = time.perf_counter()
    run = subprocess.run([str(python), str(REPO / "benchmarks" / "_devkit_runner.py"), "collect", str(root),
                          str(root / "data_dict_subset_A.json"), str(out)], capture_output=True, text=True)
    if run.returncode != 0:
        sys.exit(f"the devkit's collect failed:\n{run.stderr[-3000:]}")
    return time.perf_counter() - start


def same_lanes(ours: dict, theirs: dict) -> bool:
    """Whether two collections hold the same frames with the same lane points."""
    if ours.keys() != theirs.keys():
        return False
    return all(np.array_equal(a["points"], b["points"])
               for key in ours
               for a, b in zip(ours[key]["annotation"]["lane_centerline"], theirs[key]["annotation"]["lane_centerline"],
                               strict=True))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=96)
    parser.add_argument("--lanes", type=int, default=45, help="centerlines per frame (Subset-A-like: about 45)")
    parser.add_argument("--devkit-venv", type=Path, default=Path(os.environ.get("TOPOMASK_DEVKIT_VENV", DEFAULT_VENV)))
    args = parser.parse_args()
    python = args.devkit_venv / "bin" / "python"
    if not python.is_file():
        sys.exit(f"no devkit venv at {args.devkit_venv}: run benchmarks/evaluate_speed.py --setup-devkit first")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        cv2.imwrite(str(work / "image.jpg"), np.zeros((8, 8, 3), np.uint8))
        root = write_release_tree(work / "release", make_frames(args.frames, args.lanes, "image.jpg"), work)
        info_bytes = sum(p.stat().st_size for p in root.glob("*/*/info/*.json"))
        theirs_s = devkit_collect(python, root, work / "devkit")
        start = time.perf_counter()
        ours = collect_info_tree(detect_layout(root), ("train", "val"), work / "ours", "benchmark", progress=False)
        ours_s = time.perf_counter() - start
        pickle_bytes = sum(p.stat().st_size for p in ours.values())
        agree = all(same_lanes(pickle.loads(ours[part].read_bytes()),
                               pickle.loads((work / "devkit" / f"data_dict_subset_A_{part}.pkl").read_bytes()))
                    for part in ("train", "val"))
    scale = FULL_RELEASE_FRAMES / args.frames
    print(json.dumps({"frames": args.frames, "lanes_per_frame": args.lanes}))
    print(f"devkit collect():           {theirs_s:6.2f} s  ({1000 * theirs_s / args.frames:.1f} ms/frame, "
          "process start and import included)")
    print(f"topomask collect_info_tree: {ours_s:6.2f} s  ({1000 * ours_s / args.frames:.1f} ms/frame)")
    print(f"ratio devkit / topomask: x{theirs_s / ours_s:.2f}; same frames and lane points: {agree}")
    print(f"info JSON {info_bytes / args.frames / 1e3:.0f} kB/frame, collected {pickle_bytes / args.frames / 1e3:.0f} "
          f"kB/frame; at {FULL_RELEASE_FRAMES:,} frames: info {info_bytes * scale / 1e9:.1f} GB, pickles "
          f"{pickle_bytes * scale / 1e9:.1f} GB, topomask collect {ours_s * scale / 60:.0f} min, devkit "
          f"{theirs_s * scale / 60:.0f} min (one core)")


if __name__ == "__main__":
    main()
