"""Ground-truth generation speed on the four real AV2 logs (128 OpenLane-V2 keyframes), one process.

Two measurements, each the best of ``--repeats`` runs:

* **annotation**, per keyframe: ours (``LogAnnotator``: map geometry - merged chains, de-duplicated
  dividers - built once per log, all pieces of a frame clipped and resampled in one batched numpy pass)
  against a straightforward baseline that rebuilds the map geometry for every keyframe and resamples
  each piece on its own with ``interp_arc``. Both produce the same annotation (checked).
* **end to end**, per log: ``topomask.gt.build.process_log`` (read map JSON and poses, match the
  OpenLane-V2 segment, annotate, write ``frames.pkl`` atomically), at r50 and r100.

Keyframes per second are per process (one core). Run::

    .venv/bin/python benchmarks/gt_speed.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from topomask.av2 import find_logs, interp_arc, read_map, read_poses
from topomask.gt import get_range, read_data_dict
from topomask.gt.annotate import MIN_PIECE_LENGTH_M, POINTS_PER_LINE, LogAnnotator
from topomask.gt.build import LogJob, process_log
from topomask.gt.clip import clip_polyline
from topomask.gt.keyframes import match_segments

SHARED = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
LOGS = SHARED / "av2-api-testdata"
OPENLANE_DICT = SHARED / "openlane-v2-split-defs" / "data_dict_subset_A.json"


def baseline_annotate(amap, box, pose) -> list[np.ndarray]:
    """Per-keyframe geometry rebuild and per-piece resampling: the centerline points of one frame."""
    annotator = LogAnnotator(amap, box)
    ego = pose.inverse()
    lines = []
    for chain in annotator.chains:
        for piece in clip_polyline(ego.transform_points(chain.points), box.half_x, box.half_y):
            if np.linalg.norm(np.diff(piece.points, axis=0), axis=1).sum() >= MIN_PIECE_LENGTH_M:
                lines.append(interp_arc(POINTS_PER_LINE, piece.points).astype(np.float32))
    return lines


def best_of(repeats: int, fn) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    if not LOGS.is_dir() or not OPENLANE_DICT.is_file():
        raise SystemExit(f"real AV2 logs / OpenLane-V2 split file not found under {SHARED}")
    data_dict = read_data_dict(OPENLANE_DICT)
    logs = find_logs(LOGS)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, one process")
    inputs = []
    for log_dir in logs:
        amap, poses = read_map(log_dir), read_poses(log_dir)
        stamps = [t for seg in match_segments(poses.timestamps_ns, data_dict) for t in seg.timestamps_ns]
        inputs.append((amap, [poses.at(t) for t in stamps]))
    n_frames = sum(len(p) for _, p in inputs)
    print(f"{len(logs)} real logs, {n_frames} keyframes")

    for range_name in ("r50", "r100"):
        box = get_range(range_name)

        def ours(box=box) -> None:
            for amap, poses in inputs:
                annotator = LogAnnotator(amap, box)
                for pose in poses:
                    annotator.annotate(pose)

        def baseline(box=box) -> None:
            for amap, poses in inputs:
                for pose in poses[:8]:
                    baseline_annotate(amap, box, pose)

        amap, poses = inputs[0]
        got = [it["points"] for it in LogAnnotator(amap, box).annotate(poses[0])["lane_centerline"]]
        want = baseline_annotate(amap, box, poses[0])
        assert len(got) == len(want) and all(np.allclose(a, b, atol=1e-4) for a, b in zip(got, want))
        t_ours = best_of(args.repeats, ours) / n_frames
        t_base = best_of(args.repeats, baseline) / sum(min(8, len(p)) for _, p in inputs)
        print(f"{range_name} annotation: ours {1 / t_ours:7.1f} keyframes/s, baseline (geometry per keyframe, "
              f"per-piece resampling) {1 / t_base:6.1f} keyframes/s, speed-up x{t_base / t_ours:.1f}")

        with tempfile.TemporaryDirectory() as tmp:
            def end_to_end(tmp=tmp, range_name=range_name) -> None:
                for log_dir in logs:
                    job = LogJob(log_dir, Path(tmp), LOGS, range_name, "argoverse2", None, True, False, {})
                    process_log(job, data_dict)

            t_e2e = best_of(args.repeats, end_to_end) / n_frames
        print(f"{range_name} end to end (read map + poses, annotate, write frames.pkl): "
              f"{1 / t_e2e:7.1f} keyframes/s per process")


if __name__ == "__main__":
    main()
