"""Detection matching and the 11-point interpolated AP of the OpenLane-V2 devkit (V1.1).

Rules: ``docs/reference/openlane-v2-metrics.md``, "Detection AP" (devkit ``_tpfp``, ``_AP``, ``_pr_curve``).

Matching is the VectorMapNet rule: each prediction looks only at its single nearest GT (first
minimum along the GT axis, as ``np.argmin``); predictions are visited by descending confidence and
take that GT if it is within the threshold (strict ``<``) and still free, otherwise they are false
positives. Rankings use :func:`topomask.metrics.argsort.argsort_descending`, which reproduces the
devkit's ``np.argsort(-x)`` under its NumPy 1.23 pin, ties included.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from topomask.metrics.argsort import argsort_descending

F32_EPS = np.float32(np.finfo(np.float32).eps)
RECALL_GRID = np.arange(0, 1 + 1e-3, 0.1).astype(np.float32)
"""The 11 recall levels. The devkit builds them in float64 (``np.arange(0, 1 + 1e-3, 0.1)``) but
compares them with float32 recalls array-against-scalar, which NumPy 1.23's value-based casting
evaluates in float32; so float32 recall 7/10 reaches level 0.7 there (under NumPy 2 it would not)."""


@numba.njit(cache=True)
def _greedy(nearest_gt: np.ndarray, nearest_distance: np.ndarray, order: np.ndarray, n_gt: int,
            threshold: float) -> np.ndarray:
    matched = np.full(nearest_gt.shape[0], -1, dtype=np.int64)
    covered = np.zeros(n_gt, dtype=np.bool_)
    for i in order:
        if nearest_distance[i] < threshold:
            g = nearest_gt[i]
            if not covered[g]:
                covered[g] = True
                matched[i] = g
    return matched


def match_frame(distance: np.ndarray, confidences: np.ndarray, threshold: float) -> np.ndarray:
    """Match one frame's predictions to its GT.

    Args:
        distance: (G, P) distances, GT rows, prediction columns.
        confidences: (P,) prediction confidences.
        threshold: strict distance threshold (metres, or IoU distance).

    Returns:
        int64 (P,): the matched GT index of each prediction, -1 for a false positive.
    """
    n_gt, n_pred = distance.shape
    if n_gt == 0 or n_pred == 0:
        return np.full(n_pred, -1, dtype=np.int64)
    nearest_distance = distance.min(axis=0)
    nearest_gt = distance.argmin(axis=0)
    return _greedy(nearest_gt, nearest_distance, argsort_descending(confidences), n_gt, float(threshold))


@dataclass
class RankedDetections:
    """What one threshold's AP needs from all frames, accumulated in GT-dict frame order."""

    true_positive: list[np.ndarray]
    confidence: list[np.ndarray]
    n_gt: int = 0

    @classmethod
    def empty(cls) -> RankedDetections:
        return cls([], [], 0)

    def add(self, matched: np.ndarray, confidences: np.ndarray, n_gt: int) -> None:
        """Add one frame: ``matched`` from :func:`match_frame`, its confidences and GT count."""
        self.true_positive.append(matched >= 0)
        self.confidence.append(np.asarray(confidences, dtype=np.float64))
        self.n_gt += n_gt

    def compact(self) -> None:
        """Concatenate the per-frame arrays into one (order kept)."""
        if len(self.true_positive) > 1:
            self.true_positive = [np.concatenate(self.true_positive)]
            self.confidence = [np.concatenate(self.confidence)]

    def extend(self, other: RankedDetections) -> None:
        """Append the frames of ``other`` after this one's."""
        self.true_positive.extend(other.true_positive)
        self.confidence.extend(other.confidence)
        self.n_gt += other.n_gt

    def ranking(self) -> np.ndarray:
        """The devkit's global ranking of the pooled predictions (``argsort(-confidence)``)."""
        confidences = np.concatenate(self.confidence) if self.confidence else np.zeros(0)
        return argsort_descending(confidences)

    def average_precision(self, ranking: np.ndarray | None = None) -> np.float32:
        """The devkit's ``_AP``: global ranking, float32 PR curve, 11-point interpolated AP.

        ``ranking``: :meth:`ranking` when already known (thresholds that pool the same predictions
        share it: the lane confidences are the same at every DET_l / DET_l_ch threshold).
        """
        tp_flags = np.concatenate(self.true_positive) if self.true_positive else np.zeros(0, bool)
        if tp_flags.size == 0 and self.n_gt == 0:
            return np.float32(1)
        tp_flags = tp_flags[self.ranking() if ranking is None else ranking]
        return eleven_point_ap(tp_flags, self.n_gt)


def eleven_point_ap(ranked_tp: np.ndarray, n_gt: int) -> np.float32:
    """11-point interpolated AP of a ranked TP/FP list, in float32 like the devkit.

    Args:
        ranked_tp: bool (N,), True where the k-th ranked prediction is a true positive.
        n_gt: number of GT instances (the recall denominator).
    """
    tp = np.cumsum(ranked_tp.astype(np.float32), dtype=np.float32)
    fp = np.cumsum((~ranked_tp).astype(np.float32), dtype=np.float32)
    recall = tp / np.maximum(np.float32(n_gt), F32_EPS)
    precision = tp / np.maximum(tp + fp, F32_EPS)
    ap = np.float32(0)
    if recall.size:
        suffix_max = np.maximum.accumulate(precision[::-1])[::-1]
        first = np.searchsorted(recall, RECALL_GRID, side="left")
        for k in first:
            if k < recall.size:
                ap += suffix_max[k]
    return np.float32(ap / np.float32(11))
