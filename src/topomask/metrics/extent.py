"""Why a lane is missed: how many predicted pieces lie along each GT lane, and whether a prediction near a GT
lane fails the Fréchet thresholds by its path (lateral error) or by its extent (where it starts and ends).

DET_l counts a prediction only within 1-3 m relaxed Fréchet distance of a *whole* GT lane, so a lane covered by
several short pieces, or by one piece that stops short, scores nothing while a coverage measure (IoU_lane) is
high. This module measures both on OpenLane-V2 frames (``annotation`` / ``predictions`` dicts, ego frame,
metres), in the BEV plane (x, y), with the evaluator's own distances (:mod:`topomask.metrics.distances`).

Definitions (ours; the devkit has no such diagnosis):

* a prediction is a *piece* of the GT lane whose polyline its points lie nearest to on average, if that mean
  distance is under :data:`ALONG_M` (the largest Chamfer threshold); otherwise it lies along no GT lane;
* a GT lane's *coverage*: the share of 50 points evenly spaced along it within :data:`ALONG_M` of one of its
  pieces;
* the *ceiling* at threshold t: the share of GT lanes with some prediction within relaxed Fréchet t, i.e. the
  recall that DET_l's AP at t could reach with a perfect ranking;
* for each GT lane with a prediction within relaxed Chamfer 3 m, the nearest one (by Chamfer): its start and end
  errors (distance between first points and between last points) and lateral error (mean distance of its
  points to the GT polyline). A Fréchet distance is at least the larger end error.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any, Final

import numpy as np

from topomask.av2.interpolate import interp_arc, polyline_lengths
from topomask.metrics.distances import UNMATCHED_DISTANCE, lane_distance_matrices
from topomask.metrics.evaluator import FRECHET_THRESHOLDS

ALONG_M: Final[float] = 1.5
"""A prediction whose points lie within this mean distance (metres) of a GT lane is one of its pieces."""
COVERAGE_SAMPLES: Final[int] = 50


@dataclass(frozen=True)
class ExtentDiagnosis:
    """The pieces and extent errors of one set of predictions on its GT frames (distances in metres)."""

    frames: int
    gt_lanes: int
    predictions: int  # with confidence >= min_confidence
    min_confidence: float
    along_no_gt_lane: int  # predictions that are no GT lane's piece
    pieces_per_gt_lane: float  # mean
    share_without_piece: float
    share_one_piece: float
    share_three_or_more: float
    coverage: float  # mean over GT lanes
    ceiling: dict[str, float]  # Fréchet threshold (m, as text) -> share of GT lanes with a prediction within it
    nearest: dict[str, float]  # medians over GT lanes with a prediction within Chamfer 3 m

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def point_to_polyline(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Distances (M,) from ``points`` (M, 2) to the polyline (K, 2): the nearest point of any segment
    (projections clamped to the segment); a one-point polyline is that point."""
    points, polyline = np.asarray(points, np.float64), np.asarray(polyline, np.float64)
    if len(polyline) == 1:
        return np.linalg.norm(points - polyline[0], axis=1)
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    length2 = np.einsum("ki,ki->k", ab, ab)
    t = np.einsum("mki,ki->mk", points[:, None] - a[None], ab) / np.where(length2 > 0, length2, 1.0)
    nearest = a[None] + np.clip(t, 0.0, 1.0)[..., None] * ab[None]
    return np.linalg.norm(points[:, None] - nearest, axis=2).min(axis=1)


def _frame(gt: list[np.ndarray], pred: list[np.ndarray], rows: dict[str, list[float]]) -> None:
    """Add one frame's per-GT-lane and per-prediction facts to ``rows``."""
    gt2 = [g[:, :2] for g in gt]
    pieces = np.zeros(len(gt), dtype=np.int64)
    covered = [np.zeros(COVERAGE_SAMPLES, dtype=bool) for _ in gt]
    samples = [interp_arc(COVERAGE_SAMPLES, g) for g in gt2]
    for p in pred:
        if not gt:
            rows["off"].append(1.0)
            continue
        mean = np.array([point_to_polyline(p[:, :2], g).mean() for g in gt2])
        j = int(np.argmin(mean))
        if mean[j] >= ALONG_M:
            rows["off"].append(1.0)
            continue
        pieces[j] += 1
        covered[j] |= point_to_polyline(samples[j], p[:, :2]) < ALONG_M
    rows["pieces"] += pieces.tolist()
    rows["coverage"] += [float(c.mean()) for c in covered]
    chamfer, frechet = lane_distance_matrices(gt, pred)
    best_frechet = frechet.min(axis=1) if pred else np.full(len(gt), UNMATCHED_DISTANCE)
    for t in FRECHET_THRESHOLDS:
        rows[f"ceiling_{t}"] += (best_frechet < t).astype(float).tolist()
    for i, g in enumerate(gt):
        if not pred or chamfer[i].min() >= UNMATCHED_DISTANCE:
            continue
        p = pred[int(np.argmin(chamfer[i]))]
        rows["start_m"].append(float(np.linalg.norm(p[0, :2] - g[0, :2])))
        rows["end_m"].append(float(np.linalg.norm(p[-1, :2] - g[-1, :2])))
        rows["lateral_m"].append(float(point_to_polyline(p[:, :2], gt2[i]).mean()))
        rows["gt_length_m"].append(float(polyline_lengths(g[:, :2])[-1]))
        rows["pred_length_m"].append(float(polyline_lengths(p[:, :2])[-1]))


def diagnose(gt: Mapping[Any, Mapping[str, Any]], predictions: Mapping[Any, Mapping[str, Any]],
             min_confidence: float = 0.5) -> ExtentDiagnosis:
    """Diagnose the lane predictions of ``predictions`` (``{key: {"predictions": {"lane_centerline": [...]}}}``,
    a submission's ``results``) on the GT frames ``gt`` (``{key: {"annotation": {"lane_centerline": [...]}}}``),
    keeping the predictions with confidence at least ``min_confidence``.

    Raises:
        KeyError: a GT frame without predictions (the key is named).
    """
    rows: dict[str, list[float]] = {key: [] for key in (
        "pieces", "coverage", "off", "start_m", "end_m", "lateral_m", "gt_length_m", "pred_length_m",
        *(f"ceiling_{t}" for t in FRECHET_THRESHOLDS))}
    n_pred = 0
    for key, frame in gt.items():
        if key not in predictions:
            raise KeyError(f"GT frame {key!r} has no predictions")
        lanes = [np.asarray(lane["points"], np.float64) for lane in frame["annotation"]["lane_centerline"]]
        pred = [np.asarray(lane["points"], np.float64) for lane in predictions[key]["predictions"]["lane_centerline"]
                if float(lane["confidence"]) >= min_confidence]
        n_pred += len(pred)
        _frame(lanes, pred, rows)
    pieces = np.asarray(rows["pieces"])

    def share(mask: np.ndarray) -> float:
        return float(mask.mean()) if len(mask) else 0.0

    def median(name: str) -> float:
        return float(np.median(rows[name])) if rows[name] else float("nan")

    ends = np.maximum(rows["start_m"], rows["end_m"]) if rows["start_m"] else np.zeros(0)
    nearest = {name: median(name) for name in ("start_m", "end_m", "lateral_m", "gt_length_m", "pred_length_m")}
    nearest["share_ends_over_twice_lateral"] = share(ends > 2 * np.asarray(rows["lateral_m"]))
    nearest["lanes"] = float(len(rows["start_m"]))
    return ExtentDiagnosis(
        frames=len(gt), gt_lanes=len(pieces), predictions=n_pred, min_confidence=min_confidence,
        along_no_gt_lane=len(rows["off"]), pieces_per_gt_lane=float(pieces.mean()) if len(pieces) else 0.0,
        share_without_piece=share(pieces == 0), share_one_piece=share(pieces == 1),
        share_three_or_more=share(pieces >= 3), coverage=float(np.mean(rows["coverage"])) if rows["coverage"] else 0.0,
        ceiling={f"{t:g}": share(np.asarray(rows[f"ceiling_{t}"])) for t in FRECHET_THRESHOLDS}, nearest=nearest)
