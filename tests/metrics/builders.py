"""Small builders for OpenLane-V2 GT and submission dicts used by the metric tests."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def straight_lane(y: float, x0: float = -40.0, x1: float = 40.0, z: float = 0.0, n: int = 11) -> np.ndarray:
    """A straight (n, 3) float32 lane along x at lateral offset ``y`` (metres, ego frame)."""
    x = np.linspace(x0, x1, n)
    return np.stack([x, np.full(n, y), np.full(n, z)], axis=1).astype(np.float32)


def gt_frame(lanes: Sequence[np.ndarray], lclc: np.ndarray | None = None) -> dict:
    """A GT frame dict ``{'annotation': ...}`` with no traffic elements."""
    n = len(lanes)
    return {
        "annotation": {
            "lane_centerline": [
                {"id": i, "points": np.asarray(p, np.float32), "is_intersection_or_connector": False}
                for i, p in enumerate(lanes)
            ],
            "traffic_element": [],
            "topology_lclc": np.zeros((n, n), np.int8) if lclc is None else np.asarray(lclc, np.int8),
            "topology_lcte": np.zeros((n, 0), np.int8),
        }
    }


def pred_frame(lanes: Sequence[np.ndarray], confidences: Sequence[float], lclc: np.ndarray | None = None) -> dict:
    """A prediction frame dict ``{'predictions': ...}`` with no traffic elements."""
    n = len(lanes)
    return {
        "predictions": {
            "lane_centerline": [
                {"id": i, "points": np.asarray(p, np.float32), "confidence": float(c)}
                for i, (p, c) in enumerate(zip(lanes, confidences))
            ],
            "traffic_element": [],
            "topology_lclc": np.zeros((n, n)) if lclc is None else np.asarray(lclc, np.float64),
            "topology_lcte": np.zeros((n, 0)),
        }
    }


def as_perfect_submission(gt: dict) -> dict:
    """The GT itself as a submission: every lane with confidence 1, GT topology as scores."""
    results = {}
    for token, frame in gt.items():
        ann = frame["annotation"]
        results[token] = pred_frame(
            [lane["points"] for lane in ann["lane_centerline"]],
            [1.0] * len(ann["lane_centerline"]),
            ann["topology_lclc"].astype(np.float64),
        )
    return {"method": "gt", "results": results}
