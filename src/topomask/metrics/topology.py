"""TOP_ll / TOP_lt: per-vertex link-prediction AP over matched vertices, in three modes.

Rules: ``docs/reference/openlane-v2-metrics.md``, "TOP_ll and TOP_lt" and "Topology modes" (devkit
``_mAP_topology_lclc``, ``_AP_directerd``, ``_AP_undirecterd``, ``_average_precision_per_vertex``).

For each frame and matching threshold an (L, M) score matrix S over the GT vertices is built:
where both ends are matched, S holds the predicted confidence between their predictions; elsewhere
``(1 - gt) * penalty``. Each row (and each column) is then ranked by descending S, keeping only
entries ``> rank_threshold``, and scored with the non-interpolated AP (precision in float32).

Modes (:data:`TOPOLOGY_MODES`):

* ``v1.1`` — as shipped: ranking threshold 0.5 (strict), penalty 0.5 + eps32.
* ``remapped`` — TopoMaskV2's score remapping ``P -> P + 1[P > 0.05]`` applied to the predicted
  matrices, then ``v1.1``.
* ``fixed`` — the TopoMaskV3 supplementary's proposal: ranking threshold 0.01, penalty 0.01 + eps32.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from topomask.metrics.argsort import _aquicksort

EPS32 = float(np.finfo(np.float32).eps)


@dataclass(frozen=True)
class TopologyMode:
    """How predicted topology scores are ranked.

    Attributes:
        name: mode name.
        rank_threshold: only scores strictly above it are ranked.
        penalty: the score given to GT-negative entries with an unmatched end.
        remap_above: if set, predicted scores ``P > remap_above`` become ``P + 1`` before ranking.
    """

    name: str
    rank_threshold: float
    penalty: float
    remap_above: float | None = None

    def transform(self, scores: np.ndarray) -> np.ndarray:
        """Predicted scores as the mode ranks them (float64)."""
        scores = np.asarray(scores, dtype=np.float64)
        if self.remap_above is None:
            return scores
        return scores + (scores > self.remap_above)


TOPOLOGY_MODES: dict[str, TopologyMode] = {
    "v1.1": TopologyMode("v1.1", 0.5, 0.5 + EPS32),
    "remapped": TopologyMode("remapped", 0.5, 0.5 + EPS32, remap_above=0.05),
    "fixed": TopologyMode("fixed", 0.01, 0.01 + EPS32),
}


def get_mode(name: str) -> TopologyMode:
    """Look up a topology mode by name; unknown names list the valid ones."""
    try:
        return TOPOLOGY_MODES[name]
    except KeyError:
        raise ValueError(f"unknown topology mode {name!r}; valid modes: {', '.join(TOPOLOGY_MODES)}") from None


@numba.njit(cache=True)
def _vertex_ap(scores: np.ndarray, truth: np.ndarray, threshold: float) -> float:
    """AP of one vertex: ``scores`` and ``truth`` are one row (or column) of S and of the GT."""
    n_true = 0
    for k in range(truth.shape[0]):
        if truth[k] != 0:
            n_true += 1
    n_ranked = 0
    for k in range(scores.shape[0]):
        if scores[k] > threshold:
            n_ranked += 1
    if n_true == 0 and n_ranked == 0:
        return 1.0
    if n_true == 0 or n_ranked == 0:
        return 0.0
    ranked_index = np.empty(n_ranked, dtype=np.int64)
    neg_conf = np.empty(n_ranked)
    m = 0
    for k in range(scores.shape[0]):
        if scores[k] > threshold:
            ranked_index[m] = k
            neg_conf[m] = -scores[k]
            m += 1
    order = _aquicksort(neg_conf)
    hits = np.float32(0)
    total = np.float32(0)
    for rank in range(n_ranked):
        if truth[ranked_index[order[rank]]] != 0:
            hits += np.float32(1)
            total += hits / np.float32(rank + 1)
    return float(total) / n_true


@numba.njit(cache=True)
def _matrix_vertex_aps(s: np.ndarray, truth: np.ndarray, threshold: float) -> np.ndarray:
    """Per-row APs then per-column APs of an (L, M) score matrix: shape (L + M,)."""
    n_rows, n_cols = s.shape
    out = np.empty(n_rows + n_cols)
    for r in range(n_rows):
        out[r] = _vertex_ap(s[r], truth[r], threshold)
    for c in range(n_cols):
        out[n_rows + c] = _vertex_ap(s[:, c].copy(), truth[:, c].copy(), threshold)
    return out


def score_matrix(gt_adjacency: np.ndarray, pred_scores: np.ndarray, row_match: np.ndarray,
                 col_match: np.ndarray, mode: TopologyMode) -> np.ndarray:
    """S over the GT vertices, shape of ``gt_adjacency`` (L, M), float64.

    Args:
        gt_adjacency: (L, M) GT 0/1 matrix.
        pred_scores: (P, Q) predicted confidences (already in the mode's ranking scale).
        row_match: (L,) prediction index matched to each GT row vertex, -1 if unmatched.
        col_match: (M,) prediction index matched to each GT column vertex, -1 if unmatched.
        mode: supplies the penalty.
    """
    s = (1.0 - gt_adjacency.astype(np.float64)) * mode.penalty
    rows = np.flatnonzero(row_match >= 0)
    cols = np.flatnonzero(col_match >= 0)
    if rows.size and cols.size:
        s[np.ix_(rows, cols)] = pred_scores[np.ix_(row_match[rows], col_match[cols])]
    return s


def vertex_aps(gt_adjacency: np.ndarray, pred_scores: np.ndarray, row_match: np.ndarray,
               col_match: np.ndarray, mode: TopologyMode) -> np.ndarray:
    """All per-vertex APs of one frame at one threshold: L outgoing/row APs then M incoming/column APs."""
    s = score_matrix(gt_adjacency, pred_scores, row_match, col_match, mode)
    return _matrix_vertex_aps(s, np.ascontiguousarray(gt_adjacency, dtype=np.int8), mode.rank_threshold)


def gt_to_prediction(matched_gt: np.ndarray, n_gt: int) -> np.ndarray:
    """Invert a prediction->GT match vector (P,) into GT->prediction (n_gt,), -1 where unmatched."""
    inverse = np.full(n_gt, -1, dtype=np.int64)
    matched = np.flatnonzero(matched_gt >= 0)
    inverse[matched_gt[matched]] = matched
    return inverse
