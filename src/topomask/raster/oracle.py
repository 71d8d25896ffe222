"""Oracle round trip: GT polylines -> targets -> perfect predictions -> decoder -> evaluator.

The targets are fed back as the network's outputs would be if they were perfect: mask probability
1 inside the 4-px mask and 0 elsewhere, the exact offset and height fields, the true direction label.
Decoding them and scoring against the GT measures the discretisation error of the representation
alone, the oracle version of the paper's proposal and ablation tables.

Also here: :func:`hand_built_gt`, realistic hand-made OpenLane-V2 frames (straight, curved, lateral,
diagonal, turning and hilly lanes, 11 points each as in the val/test GT) for the round trip on
synthetic geometry.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from topomask.raster.decode import decode_with_options
from topomask.raster.decode_options import DecodeOptions
from topomask.raster.grid import BevGrid
from topomask.raster.polyline import resample_arc
from topomask.raster.targets import FrameTargets, build_targets

GT_POINTS = 11
"""Points per GT centerline in the OpenLane-V2 val / test pickles."""


@dataclass(frozen=True)
class OracleConfig:
    """One row of the oracle table: which predicted maps the decoder gets."""

    name: str
    proposal: str
    use_offsets: bool
    use_heights: bool


ORACLE_CONFIGS = (
    OracleConfig("baseline (no offset, no height)", "none", False, False),
    OracleConfig("single-point (offset + height)", "single", True, True),
    OracleConfig("multi-point (offset + height)", "multi", True, True),
    OracleConfig("multi-point, offset only", "multi", True, False),
    OracleConfig("multi-point, height only", "multi", False, True),
)
"""The paper's proposal table (baseline / single / multiple) and multi-proposal ablation (offset / height)."""


def perfect_predictions(targets: FrameTargets) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Targets as perfect network outputs: ``(mask_prob (L,H,W) float32, labels (L,), offsets, heights)``."""
    return targets.masks.astype(np.float32), targets.labels, targets.offsets, targets.heights


def chamfer(a: np.ndarray, b: np.ndarray) -> float:
    """Devkit Chamfer distance in metres between two point sets ``(K, 3)`` (3D, points only, no relaxation)."""
    d = np.linalg.norm(a[:, None] - b[None], axis=-1)
    return 0.5 * (d.min(axis=1).mean() + d.min(axis=0).mean())


def gt_lanes(frame: Mapping[str, Any]) -> list[np.ndarray]:
    """The centerline polylines ``(K, 3)`` float64 of an OpenLane-V2 frame."""
    return [np.asarray(lane["points"], dtype=np.float64) for lane in frame["annotation"]["lane_centerline"]]


def oracle_submission(gt: Mapping[Any, Mapping[str, Any]], grid: BevGrid, config: OracleConfig,
                      options: DecodeOptions) -> tuple[dict[Any, Any], np.ndarray]:
    """Decode every GT frame's perfect predictions.

    Returns:
        ``(results, chamfers)``: the submission ``results`` dict for :func:`topomask.metrics.evaluate`
        (confidence 1, the GT lane-lane topology as the predicted topology) and the Chamfer distance
        in metres of every GT lane to its own decoded lane (``inf`` where the decoder gave nothing).
    """
    options = replace(options, proposal=config.proposal)
    results: dict[Any, Any] = {}
    chamfers: list[float] = []
    for token, frame in gt.items():
        lanes = gt_lanes(frame)
        prob, labels, offsets, heights = perfect_predictions(build_targets(lanes, grid))
        points, valid = decode_with_options(prob, labels, offsets if config.use_offsets else None,
                                            heights if config.use_heights else None, grid, options)
        preds = []
        for i, lane in enumerate(lanes):
            chamfers.append(chamfer(points[i].astype(np.float64), lane) if valid[i] else np.inf)
            if valid[i]:
                preds.append({"id": i, "points": points[i], "confidence": 1.0})
        keep = np.flatnonzero(valid)
        topo = np.asarray(frame["annotation"]["topology_lclc"], dtype=np.float32)[np.ix_(keep, keep)]
        results[token] = {"predictions": {"lane_centerline": preds, "traffic_element": [],
                                          "topology_lclc": topo, "topology_lcte": np.zeros((len(preds), 0))}}
    return results, np.array(chamfers)


def _frame(lanes: list[np.ndarray], topology: np.ndarray | None = None) -> dict[str, Any]:
    n = len(lanes)
    return {"annotation": {
        "lane_centerline": [{"id": i, "points": resample_arc(p, GT_POINTS).astype(np.float32),
                             "is_intersection_or_connector": False} for i, p in enumerate(lanes)],
        "traffic_element": [],
        "topology_lclc": np.zeros((n, n), dtype=np.int8) if topology is None else topology.astype(np.int8),
        "topology_lcte": np.zeros((n, 0), dtype=np.int8)}}


def _clip_box(points: np.ndarray, half_x: float = 50.0, half_y: float = 25.0) -> np.ndarray:
    """Keep the points inside the GT box (dense input, so dropping points is a fine clip)."""
    inside = (np.abs(points[:, 0]) <= half_x) & (np.abs(points[:, 1]) <= half_y)
    return points[inside]


def hand_built_gt() -> dict[tuple[str, str, str], dict[str, Any]]:
    """Hand-built realistic frames in the OpenLane-V2 GT format (ego frame, +-50 m x +-25 m, 11 points a lane).

    Frames: a straight 4-lane road with oncoming lanes; a curved road (radius ~300 m) with a lane
    change; a crossroads with lateral lanes and a right turn; diagonal ramps (30 and 60 degrees);
    and a hilly road (crest, grade, and a banked curve). Each frame's lanes are dense analytic curves
    clipped to the GT box and resampled to 11 points.
    """
    s = np.linspace(-60.0, 60.0, 1201)
    frames: list[list[np.ndarray]] = []
    frames.append([np.stack([s, np.full_like(s, y), np.zeros_like(s)], 1) for y in (-1.75, 1.75)]
                  + [np.stack([s[::-1], np.full_like(s, y), np.zeros_like(s)], 1) for y in (5.25, 8.75)])
    frames.append([np.stack([s, y + s**2 / 600.0, 0.01 * s], 1) for y in (-8.0, -4.5, -1.0)]
                  + [np.stack([s, -1.0 + 3.5 / (1 + np.exp(-s / 6.0)), np.zeros_like(s)], 1)])
    turn = np.linspace(0.0, np.pi / 2, 200)
    frames.append([np.stack([np.full_like(s, 12.0), s, np.zeros_like(s)], 1),
                   np.stack([np.full_like(s, 15.5), s[::-1], np.zeros_like(s)], 1),
                   np.stack([s, np.full_like(s, -1.75), np.zeros_like(s)], 1),
                   np.stack([5.0 + 12.0 * np.sin(turn), -1.75 - 12.0 * (1 - np.cos(turn)), np.zeros_like(turn)], 1)])
    frames.append([np.stack([s * np.cos(a), s * np.sin(a) + off, 0.02 * s], 1)
                   for a, off in ((np.pi / 6, 0.0), (np.pi / 3, 3.0), (-np.pi / 6, -6.0))])
    frames.append([np.stack([s, np.full_like(s, -1.75), 3.0 * np.exp(-(s / 25.0) ** 2)], 1),
                   np.stack([s, np.full_like(s, 1.75), 0.06 * s], 1),
                   np.stack([s, 4.0 + s**2 / 400.0, 0.5 + 1.5 * np.sin(s / 30.0)], 1)])
    out = {}
    for i, lanes in enumerate(frames):
        out[("oracle", "hand-built", str(i))] = _frame([_clip_box(p) for p in lanes])
    return out


def oracle_table(gt: Mapping[Any, Mapping[str, Any]], grid: BevGrid, options: DecodeOptions | None = None,
                 configs: tuple[OracleConfig, ...] = ORACLE_CONFIGS) -> list[dict[str, Any]]:
    """One row per config: mean / max Chamfer (cm), DET_l, DET_l_ch (fractions) of the oracle round trip."""
    from topomask.metrics import evaluate

    options = options or DecodeOptions()
    rows = []
    for config in configs:
        results, chamfers = oracle_submission(gt, grid, config, options)
        metrics = evaluate(dict(gt), results)
        rows.append({"config": config.name, "variant": options.variant, "lanes": len(chamfers),
                     "chamfer_mean_cm": 100.0 * float(np.mean(chamfers)),
                     "chamfer_max_cm": 100.0 * float(np.max(chamfers)),
                     "DET_l": float(metrics["DET_l"]), "DET_l_ch": float(metrics["DET_l_ch"])})
    return rows


def real_av2_gt(data_root: str | Path, frames_per_log: int = 4,
                half_range: str = "r50") -> dict[tuple[str, str, str], dict[str, Any]]:
    """OpenLane-V2 GT frames (11 points a line) built by ``topomask.gt`` from the real AV2 logs under ``data_root``.

    ``frames_per_log`` pose timestamps evenly spread over each log are annotated; the frame's
    ``lane_divider`` list is kept too. Raises ``ImportError`` if ``topomask.gt`` is not installed.
    """
    from topomask.av2 import find_logs, read_map, read_poses
    from topomask.gt.annotate import EVAL_POINT_INTERVAL, LogAnnotator
    from topomask.gt.formats import subsample_lines
    from topomask.gt.ranges import get_range

    out: dict[tuple[str, str, str], dict[str, Any]] = {}
    for log in find_logs(Path(data_root)):
        poses = read_poses(log)
        annotator = LogAnnotator(read_map(log), get_range(half_range))
        picks = np.linspace(0, len(poses.timestamps_ns) - 1, frames_per_log).astype(int)
        for ts in poses.timestamps_ns[np.unique(picks)]:
            frame = {"annotation": annotator.annotate(poses.at(int(ts)))}
            out[("av2", log.name, str(int(ts)))] = subsample_lines(frame, EVAL_POINT_INTERVAL)
    return out


def dividers_as_lanes(gt: Mapping[Any, Mapping[str, Any]]) -> dict[Any, dict[str, Any]]:
    """The same frames with their ``lane_divider`` lines as the evaluated lines (no topology)."""
    out = {}
    for token, frame in gt.items():
        lines = frame["annotation"].get("lane_divider", [])
        n = len(lines)
        out[token] = {"annotation": {
            "lane_centerline": [{**line, "id": i} for i, line in enumerate(lines)], "traffic_element": [],
            "topology_lclc": np.zeros((n, n), dtype=np.int8), "topology_lcte": np.zeros((n, 0), dtype=np.int8)}}
    return out
