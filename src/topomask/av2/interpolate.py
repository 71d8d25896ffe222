"""Arc-length resampling of polylines and the AV2 lane midline.

Re-implements the behaviour of ``av2.geometry.interpolate.interp_arc`` and ``compute_midpoint_line``
(argoverse/av2-api) without depending on ``av2``. Differences, both on degenerate input only:
zero-length steps are dropped in 2D *and* 3D (av2 divides by zero in 3D), and a one-point boundary
(a cul-de-sac) yields a 3D midline (av2 drops z there).
"""

from __future__ import annotations

import numpy as np

NUM_CENTERLINE_INTERP_PTS = 10
"""Points per AV2 lane-segment centerline (``av2.map.map_api`` uses 10)."""


def _drop_repeated_points(points: np.ndarray) -> np.ndarray:
    """Remove the end points of zero-length steps from an (N, D) polyline (the first point is always kept).

    A step is zero-length when its two points are equal, compared coordinate by coordinate: its norm is no test,
    since it underflows to 0 for steps below about 1e-154 and would drop a distinct last point.
    """
    if len(points) < 2:
        return points
    keep = np.ones(len(points), dtype=bool)
    keep[1:] = np.any(np.diff(points, axis=0) != 0, axis=1)
    return points[keep]


def polyline_lengths(points: np.ndarray) -> np.ndarray:
    """Cumulative arc length (N,) in the units of ``points`` (N, D), starting at 0."""
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def interp_arc(t: int, points: np.ndarray) -> np.ndarray:
    """Resample a polyline to ``t`` points equally spaced in chordal arc length.

    The polyline is treated as piecewise linear; the first and last output points equal the first and
    last input points.

    Args:
        t: number of output points (>= 1; ``t == 1`` returns the start point).
        points: (N, 2) or (N, 3) polyline, N >= 1, any units.

    Returns:
        (t, D) float64 array.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3) or len(pts) == 0:
        raise ValueError(f"interp_arc needs an (N, 2) or (N, 3) polyline with N >= 1, got shape {pts.shape}")
    pts = _drop_repeated_points(pts)
    if len(pts) == 1:
        return np.repeat(pts, t, axis=0)
    cum = polyline_lengths(pts)
    targets = np.linspace(0.0, cum[-1], t)
    seg = np.clip(np.searchsorted(cum, targets, side="right") - 1, 0, len(pts) - 2)
    step = cum[seg + 1] - cum[seg]
    frac = np.divide(targets - cum[seg], step, out=np.zeros_like(targets), where=step > 0)
    out = pts[seg] + (pts[seg + 1] - pts[seg]) * frac[:, None]
    out[0], out[-1] = pts[0], pts[-1]
    return out


def compute_midpoint_line(
    left_boundary: np.ndarray, right_boundary: np.ndarray, num_interp_pts: int = NUM_CENTERLINE_INTERP_PTS
) -> tuple[np.ndarray, float]:
    """The lane centerline as the mean of the two boundaries resampled to ``num_interp_pts`` points each.

    Follows ``av2.geometry.interpolate.compute_midpoint_line``: when one boundary is a single point
    (a cul-de-sac), the midline pivots around it and has as many points as the other boundary.

    Args:
        left_boundary: (M, D) left boundary, D in {2, 3}, metres.
        right_boundary: (N, D) right boundary, same D, same direction of travel.
        num_interp_pts: points in the returned midline (typical case).

    Returns:
        ``(centerline (K, D) float64, mean lane width in metres)``.
    """
    left = np.asarray(left_boundary, dtype=np.float64)
    right = np.asarray(right_boundary, dtype=np.float64)
    if left.ndim != 2 or right.ndim != 2 or left.shape[1] not in (2, 3) or left.shape[1] != right.shape[1]:
        raise ValueError(f"boundaries must be (M, D) and (N, D) with the same D in {{2, 3}}, got {left.shape}, "
                         f"{right.shape}")
    if len(left) == 1 or len(right) == 1:
        single, arc = (left, right) if len(left) == 1 else (right, left)
        left_even, right_even = np.repeat(single, len(arc), axis=0), arc
    else:
        left_even = interp_arc(num_interp_pts, left)
        right_even = interp_arc(num_interp_pts, right)
    centerline = (left_even + right_even) / 2.0
    width = float(np.mean(np.linalg.norm(left_even - right_even, axis=1)))
    return centerline, width
