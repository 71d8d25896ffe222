"""Pairwise lane and traffic-element distances, as the OpenLane-V2 devkit defines them.

Rules: ``docs/reference/openlane-v2-metrics.md``, "Distances" (devkit ``centerline/evaluation/distance.py``).

* Chamfer: ``0.5 * (mean_p min_g |p - g| + mean_g min_p |g - p|)``, 3-D Euclidean between points;
  a GT polyline whose first and last points are equal loses its last point first.
* Fréchet: the discrete Fréchet distance (Eiter-Mannila coupling recurrence) between the two point
  sequences in their given order.
* Ego relaxation: every entry of GT row ``i`` is multiplied by ``max(0.5, 1 - 0.005 * d_i)``, with
  ``d_i`` the smallest 3-D norm of GT ``i``'s points, computed in the GT points' own dtype as
  ``scipy.spatial.distance.euclidean`` does.
* The devkit fills the matrix with 1024 and computes Fréchet only where the relaxed Chamfer is
  < 3 m; the same prefilter is applied here (it never changes a match at thresholds <= 3 m, and
  it makes Fréchet the rare case). The Chamfer matrix of ``DET_l_ch`` (TopoBDA's definition) uses
  the same 3 m mask, as the authors' ``evaluate_v11`` does.
* IoU distance: ``1 - IoU`` of axis-aligned boxes ``[[x1, y1], [x2, y2]]`` in pixels, no +1 convention.
  Where GT and predictions differ in dtype, each step runs in the dtype the devkit's NumPy scalars have.

Point-to-point distances are float64, as ``scipy.spatial.distance.cdist`` computes them, and the
means use NumPy's pairwise summation order, so values agree with the devkit's bit for bit in practice.
"""

from __future__ import annotations

import numba
import numpy as np

UNMATCHED_DISTANCE = 1024.0
"""Fill value of pairs that are never computed (the devkit's)."""

CHAMFER_PREFILTER_M = 3.0
"""Relaxed Chamfer bound under which Fréchet is computed (the largest Fréchet threshold)."""


@numba.njit(cache=True, inline="always")
def _pairwise_sum(values: np.ndarray, n: int) -> float:
    """NumPy's ``pairwise_sum`` for ``n <= 128`` (eight-way unrolled, then a sequential tail)."""
    if n < 8:
        total = 0.0
        for k in range(n):
            total += values[k]
        return total
    r0 = values[0]
    r1 = values[1]
    r2 = values[2]
    r3 = values[3]
    r4 = values[4]
    r5 = values[5]
    r6 = values[6]
    r7 = values[7]
    k = 8
    while k < n - (n % 8):
        r0 += values[k]
        r1 += values[k + 1]
        r2 += values[k + 2]
        r3 += values[k + 3]
        r4 += values[k + 4]
        r5 += values[k + 5]
        r6 += values[k + 6]
        r7 += values[k + 7]
        k += 8
    total = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while k < n:
        total += values[k]
        k += 1
    return total


@numba.njit(cache=True)
def _mean(values: np.ndarray, n: int) -> float:
    if n <= 128:
        return _pairwise_sum(values, n) / n
    total = 0.0
    for k in range(n):
        total += values[k]
    return total / n


@numba.njit(cache=True)
def _boxes(points: np.ndarray, lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounding boxes (N, 3) low and high corners of padded (N, K, 3) polylines."""
    lo = np.empty((points.shape[0], 3))
    hi = np.empty((points.shape[0], 3))
    for i in range(points.shape[0]):
        for d in range(3):
            lo[i, d] = points[i, 0, d]
            hi[i, d] = points[i, 0, d]
            for a in range(1, lengths[i]):
                lo[i, d] = min(lo[i, d], points[i, a, d])
                hi[i, d] = max(hi[i, d], points[i, a, d])
    return lo, hi


@numba.njit(cache=True)
def _lane_matrices(
    gt: np.ndarray,
    gt_len: np.ndarray,
    gt_chamfer_len: np.ndarray,
    relax: np.ndarray,
    pred: np.ndarray,
    pred_len: np.ndarray,
    chamfer_out: np.ndarray,
    frechet_out: np.ndarray,
) -> None:
    kg = gt.shape[1]
    kp = pred.shape[1]
    dist = np.empty((kg, kp))
    row_min = np.empty(kp)
    col_min = np.empty(kg)
    ca = np.empty((kg, kp))
    gt_lo, gt_hi = _boxes(gt, gt_len)
    pred_lo, pred_hi = _boxes(pred, pred_len)
    for i in range(gt.shape[0]):
        ng = gt_len[i]
        nc = gt_chamfer_len[i]
        for j in range(pred.shape[0]):
            npd = pred_len[j]
            # Every point-to-curve minimum is at least the gap between the two bounding boxes, so
            # Chamfer >= gap: pairs whose relaxed gap clears the 3 m prefilter (with a margin far
            # above rounding) are decided without touching their points.
            gap2 = 0.0
            for d in range(3):
                g = max(gt_lo[i, d] - pred_hi[j, d], pred_lo[j, d] - gt_hi[i, d], 0.0)
                gap2 += g * g
            if np.sqrt(gap2) * relax[i] > CHAMFER_PREFILTER_M + 1e-6:
                chamfer_out[i, j] = UNMATCHED_DISTANCE
                frechet_out[i, j] = UNMATCHED_DISTANCE
                continue
            for a in range(ng):
                for b in range(npd):
                    dx = pred[j, b, 0] - gt[i, a, 0]
                    dy = pred[j, b, 1] - gt[i, a, 1]
                    dz = pred[j, b, 2] - gt[i, a, 2]
                    dist[a, b] = np.sqrt(dx * dx + dy * dy + dz * dz)
            for b in range(npd):
                m = np.inf
                for a in range(nc):
                    if dist[a, b] < m:
                        m = dist[a, b]
                row_min[b] = m
            for a in range(nc):
                m = np.inf
                for b in range(npd):
                    if dist[a, b] < m:
                        m = dist[a, b]
                col_min[a] = m
            chamfer = (_mean(row_min, npd) + _mean(col_min, nc)) / 2 * relax[i]
            if chamfer < CHAMFER_PREFILTER_M:
                chamfer_out[i, j] = chamfer
                # discrete Fréchet (similaritymeasures.frechet_dist recurrence), pred x gt order
                for b in range(npd):
                    for a in range(ng):
                        d = dist[a, b]
                        if a == 0 and b == 0:
                            ca[a, b] = d
                        elif b == 0:
                            ca[a, b] = max(ca[a - 1, b], d)
                        elif a == 0:
                            ca[a, b] = max(ca[a, b - 1], d)
                        else:
                            ca[a, b] = max(min(ca[a - 1, b], ca[a, b - 1], ca[a - 1, b - 1]), d)
                frechet_out[i, j] = ca[ng - 1, npd - 1] * relax[i]
            else:
                chamfer_out[i, j] = UNMATCHED_DISTANCE
                frechet_out[i, j] = UNMATCHED_DISTANCE


def _stack(polylines: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Stack (K_i, 3) polylines into an (N, K_max, 3) array, zero-padded, in their common dtype,
    plus their lengths (N,)."""
    lengths = np.fromiter((len(p) for p in polylines), dtype=np.int64, count=len(polylines))
    if lengths.min() == lengths.max():
        return np.stack(polylines), lengths
    out = np.zeros((len(polylines), int(lengths.max()), 3), dtype=np.result_type(*polylines))
    for k, p in enumerate(polylines):
        out[k, : len(p)] = p
    return out, lengths


def relaxation_factors(gt_polylines: list[np.ndarray]) -> np.ndarray:
    """``max(0.5, 1 - 0.005 * d_i)`` per GT lane, ``d_i`` its smallest point norm (metres), shape (G,)."""
    if not gt_polylines:
        return np.zeros(0)
    points, lengths = _stack(gt_polylines)
    return _relaxation(points, lengths)


def _relaxation(points: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    norms = np.sqrt(np.einsum("nki,nki->nk", points, points))
    norms[np.arange(points.shape[1])[None, :] >= lengths[:, None]] = np.inf
    return np.maximum(0.5, 1.0 - 5e-3 * norms.min(axis=1).astype(np.float64))


def lane_distance_matrices(
    gt_polylines: list[np.ndarray], pred_polylines: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Relaxed Chamfer and relaxed Fréchet matrices between GT and predicted lanes.

    Args:
        gt_polylines: G arrays of shape (K_i, 3), ego frame, metres.
        pred_polylines: P arrays of shape (K_j, 3), ego frame, metres.

    Returns:
        ``(chamfer, frechet)``, each float64 of shape (G, P); pairs whose relaxed Chamfer is
        >= 3 m hold ``UNMATCHED_DISTANCE`` in both.
    """
    n_gt, n_pred = len(gt_polylines), len(pred_polylines)
    chamfer = np.full((n_gt, n_pred), UNMATCHED_DISTANCE)
    frechet = np.full((n_gt, n_pred), UNMATCHED_DISTANCE)
    if n_gt == 0 or n_pred == 0:
        return chamfer, frechet
    gt, gt_len = _stack(gt_polylines)
    last = gt[np.arange(n_gt), gt_len - 1]
    gt_chamfer_len = gt_len - np.all(gt[:, 0] == last, axis=1)
    pred, pred_len = _stack(pred_polylines)
    _lane_matrices(gt.astype(np.float64), gt_len, gt_chamfer_len, _relaxation(gt, gt_len),
                   pred.astype(np.float64), pred_len, chamfer, frechet)
    return chamfer, frechet


def iou_distance_matrix(gt_boxes: np.ndarray, pred_boxes: np.ndarray) -> np.ndarray:
    """``1 - IoU`` between boxes ``(G, 2, 2)`` and ``(P, 2, 2)`` ``[[x1, y1], [x2, y2]]`` in pixels.

    Arithmetic is in the boxes' dtype up to the ratio, as the devkit's scalar code does; a zero union
    gives NaN (the devkit does not guard it either), which never matches. Where the two sides have
    different dtypes (e.g. float64 predictions against the float32 GT) see :func:`_mixed_iou_distance`.
    """
    g = np.asarray(gt_boxes)[:, None]
    p = np.asarray(pred_boxes)[None, :]
    if g.size == 0 or p.size == 0:
        return np.full((len(gt_boxes), len(pred_boxes)), UNMATCHED_DISTANCE)
    if g.dtype != p.dtype:
        return _mixed_iou_distance(g, p)
    width = np.maximum(np.minimum(p[..., 1, 0], g[..., 1, 0]) - np.maximum(p[..., 0, 0], g[..., 0, 0]), 0)
    height = np.maximum(np.minimum(p[..., 1, 1], g[..., 1, 1]) - np.maximum(p[..., 0, 1], g[..., 0, 1]), 0)
    inter = width * height
    area_p = (p[..., 1, 0] - p[..., 0, 0]) * (p[..., 1, 1] - p[..., 0, 1])
    area_g = (g[..., 1, 0] - g[..., 0, 0]) * (g[..., 1, 1] - g[..., 0, 1])
    union = area_p + area_g - inter
    with np.errstate(divide="ignore", invalid="ignore"):
        return 1.0 - (inter / union).astype(np.float64)


class _Typed:
    """Values held exactly in float64 with, per entry, the dtype the devkit's scalar holds them in: a code
    into ``dtypes`` (0 the predictions', 1 the GT's, 2 their promotion)."""

    def __init__(self, value: np.ndarray, code: np.ndarray, dtypes: tuple[np.dtype, ...]) -> None:
        self.value, self.code, self.dtypes = value, code, dtypes

    def apply(self, op: np.ufunc, other: _Typed) -> _Typed:
        """``op(self, other)`` computed, per entry, in the promotion of the two entries' dtypes (equal codes
        keep theirs, different ones give code 2), as NumPy 1.23 promotes two scalars."""
        code = np.where(self.code == other.code, self.code, 2)
        value = np.zeros(np.broadcast_shapes(self.value.shape, other.value.shape))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for c, dtype in enumerate(self.dtypes):
                where = code == c
                if where.any():
                    a = np.broadcast_to(self.value, where.shape)[where].astype(dtype)
                    b = np.broadcast_to(other.value, where.shape)[where].astype(dtype)
                    value[where] = op(a, b).astype(np.float64)
        return _Typed(value, code, self.dtypes)


def _mixed_iou_distance(g: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The devkit's ``iou_distance`` where GT ``g`` (G, 1, 2, 2) and predictions ``p`` (1, P, 2, 2) differ in dtype.

    The devkit works on NumPy scalars: ``max(pred, gt)`` / ``min(pred, gt)`` return one of the two
    scalars (the prediction's on a tie) with its own dtype, and each later operation runs in the promotion
    of its two operands' dtypes (``max(d, 0)`` gives the int 0 for a negative extent, so the intersection is
    then exactly 0). A corner difference of two GT coordinates is thus rounded to the GT's float32, where a
    whole-array promotion would compute it in float64: the IoU distances differ in the last bits, enough to
    decide a match at distance 0.75 (measured: 45 of 200,000 float64 boxes within 1e-7 of it).
    """
    dtypes = (p.dtype, g.dtype, np.result_type(p.dtype, g.dtype))
    shape = np.broadcast_shapes(g.shape, p.shape)
    pv, gv = np.broadcast_to(p, shape).astype(np.float64), np.broadcast_to(g, shape).astype(np.float64)

    def typed(value: np.ndarray, code: int | np.ndarray) -> _Typed:
        return _Typed(value, np.broadcast_to(np.asarray(code), value.shape), dtypes)

    def pick(corner: tuple[int, int], larger: bool) -> _Typed:
        a, b = pv[..., corner[0], corner[1]], gv[..., corner[0], corner[1]]
        gt_wins = b > a if larger else b < a
        return typed(np.where(gt_wins, b, a), gt_wins.astype(np.int64))

    extents = []
    for axis in (0, 1):
        extent = pick((1, axis), larger=False).apply(np.subtract, pick((0, axis), larger=True))
        extents.append(_Typed(np.maximum(extent.value, 0.0), extent.code, dtypes))
    inter = extents[0].apply(np.multiply, extents[1])
    side = [(typed(v[..., 1, 0], c).apply(np.subtract, typed(v[..., 0, 0], c)))
            .apply(np.multiply, typed(v[..., 1, 1], c).apply(np.subtract, typed(v[..., 0, 1], c)))
            for v, c in ((pv, 0), (gv, 1))]
    union = side[0].apply(np.add, side[1]).apply(np.subtract, inter)
    with np.errstate(divide="ignore", invalid="ignore"):
        return 1.0 - inter.apply(np.divide, union).value
