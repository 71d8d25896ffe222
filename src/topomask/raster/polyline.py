"""Arc-length resampling of 3D polylines (the ``interp_arc`` step of the curve reconstruction).

The resampled points are equidistant along the piecewise-linear 3D polyline: point k lies at arc
length ``k / (n - 1) * total``, with the first and last input points kept exactly, as AV2's
``interp_arc`` does. A polyline of zero length (one point, or all points equal) resamples to n
copies of its first point, never to NaN.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def arc_resample_into(points: np.ndarray, n: int, out: np.ndarray) -> None:
    """Resample ``points`` ``(M, 3)`` (M >= 1, metres) to ``n`` equidistant points written into ``out`` ``(n, 3)``."""
    m = points.shape[0]
    cum = np.empty(m)
    cum[0] = 0.0
    for k in range(1, m):
        d0 = points[k, 0] - points[k - 1, 0]
        d1 = points[k, 1] - points[k - 1, 1]
        d2 = points[k, 2] - points[k - 1, 2]
        cum[k] = cum[k - 1] + np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    total = cum[m - 1]
    if not total > 1e-12:
        for k in range(n):
            for d in range(3):
                out[k, d] = points[0, d]
        return
    seg = 0
    for k in range(n):
        if k == n - 1:
            for d in range(3):
                out[k, d] = points[m - 1, d]
            continue
        s = total * k / (n - 1)
        while seg < m - 2 and cum[seg + 1] < s:
            seg += 1
        length = cum[seg + 1] - cum[seg]
        w = (s - cum[seg]) / length if length > 0.0 else 0.0
        w = min(max(w, 0.0), 1.0)
        for d in range(3):
            out[k, d] = points[seg, d] + w * (points[seg + 1, d] - points[seg, d])


@numba.njit(cache=True)
def _arc_resample_packed(points: np.ndarray, starts: np.ndarray, n: int) -> np.ndarray:
    out = np.empty((starts.shape[0] - 1, n, 3))
    for i in range(starts.shape[0] - 1):
        arc_resample_into(points[starts[i]:starts[i + 1]], n, out[i])
    return out


def resample_arc(points: np.ndarray, n: int) -> np.ndarray:
    """One polyline ``(K, 3)`` in metres -> ``(n, 3)`` float64 points equidistant in 3D arc length."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise ValueError(f"resample_arc: points must have shape (K>=1, 3), got {pts.shape}")
    if n < 2:
        raise ValueError(f"resample_arc: n must be >= 2, got {n}")
    out = np.empty((n, 3))
    arc_resample_into(pts, n, out)
    return out


def resample_arc_many(polylines: list[np.ndarray], n: int) -> np.ndarray:
    """L polylines ``(K_l, 3)`` of any lengths -> ``(L, n, 3)`` float64, each equidistant in 3D arc length."""
    if n < 2:
        raise ValueError(f"resample_arc_many: n must be >= 2, got {n}")
    if not polylines:
        return np.zeros((0, n, 3))
    lengths = np.array([len(p) for p in polylines])
    if (lengths < 1).any():
        raise ValueError(f"resample_arc_many: polyline {int(np.argmin(lengths))} has no points")
    starts = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    packed = np.ascontiguousarray(np.concatenate(polylines, axis=0), dtype=np.float64)
    return _arc_resample_packed(packed, starts, n)
