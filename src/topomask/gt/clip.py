"""Clipping polylines to the ego range box, keeping separate pieces when a line leaves and re-enters."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ClippedPiece:
    """One inside run of a clipped polyline.

    Attributes:
        points: (K, D) float64, ego frame, metres; K >= 2. Entry and exit points lie on the box edge.
        starts_at_start: the piece begins at the polyline's first point (it did not enter through the box edge).
        ends_at_end: the piece ends at the polyline's last point (it did not leave through the box edge).
    """

    points: np.ndarray
    starts_at_start: bool
    ends_at_end: bool


def _edge_point(inside: np.ndarray, outside: np.ndarray, half_x: float, half_y: float) -> np.ndarray:
    """Where the segment from an inside point (D,) to an outside point (D,) crosses the box edge."""
    delta = outside - inside
    t = 1.0
    for axis, half in ((0, half_x), (1, half_y)):
        if outside[axis] > half:
            t = min(t, (half - inside[axis]) / delta[axis])
        elif outside[axis] < -half:
            t = min(t, (-half - inside[axis]) / delta[axis])
    point = inside + max(t, 0.0) * delta
    point[0] = np.clip(point[0], -half_x, half_x)
    point[1] = np.clip(point[1], -half_y, half_y)
    return point


def clip_polyline(points: np.ndarray, half_x: float, half_y: float) -> list[ClippedPiece]:
    """Split an (N, D) polyline (D >= 2, x and y first) into its pieces inside ``|x| <= half_x, |y| <= half_y``.

    Each maximal run of inside vertices becomes one piece, extended to the exact box-edge crossing on
    both sides (z is interpolated linearly with x and y). A segment whose two vertices are both outside
    is not tested against the box: callers pass densely sampled lines (0.5 m steps), so what this misses
    is a corner cut shorter than one step.

    Returns:
        the pieces in order along the line (empty if no vertex is inside).
    """
    pts = np.asarray(points, dtype=np.float64)
    inside = (np.abs(pts[:, 0]) <= half_x) & (np.abs(pts[:, 1]) <= half_y)
    if not inside.any():
        return []
    n = len(pts)
    flips = np.flatnonzero(np.diff(inside.astype(np.int8)))
    starts = [0] if inside[0] else []
    ends = []
    for f in flips:
        if inside[f]:
            ends.append(f)
        else:
            starts.append(f + 1)
    if inside[-1]:
        ends.append(n - 1)
    pieces = []
    for s, e in zip(starts, ends):
        run = [pts[s : e + 1]]
        if s > 0:
            run.insert(0, _edge_point(pts[s], pts[s - 1], half_x, half_y)[None])
        if e < n - 1:
            run.append(_edge_point(pts[e], pts[e + 1], half_x, half_y)[None])
        piece = np.concatenate(run)
        if len(piece) >= 2:
            pieces.append(ClippedPiece(piece, starts_at_start=s == 0, ends_at_end=e == n - 1))
    return pieces
