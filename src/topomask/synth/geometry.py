"""Small 2D/3D polyline helpers (city frame, metres)."""

from __future__ import annotations

import numpy as np


def arc_length(points: np.ndarray) -> np.ndarray:
    """Cumulative arc length (P,) of a (P, D) polyline, starting at 0."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def resample(points: np.ndarray, n: int) -> np.ndarray:
    """``n`` points equally spaced in arc length along a (P, D) polyline."""
    s = arc_length(points)
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, points[:, d]) for d in range(points.shape[1])], axis=1)


def resample_spacing(points: np.ndarray, spacing: float) -> np.ndarray:
    """Resample to points at most ``spacing`` apart (>= 2 points, ends kept)."""
    length = arc_length(points)[-1]
    return resample(points, max(2, int(np.ceil(length / spacing)) + 1))


def tangents(points: np.ndarray) -> np.ndarray:
    """Unit tangents (P, 2) of a 2D polyline (central differences)."""
    d = np.gradient(points[:, :2], axis=0)
    return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)


def left_normals(points: np.ndarray) -> np.ndarray:
    """Unit left normals (P, 2) of a 2D polyline (tangent rotated by +90 degrees)."""
    t = tangents(points)
    return np.stack([-t[:, 1], t[:, 0]], axis=1)


def cubic_bezier(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, p3: np.ndarray, n: int) -> np.ndarray:
    """``n`` points (n, D) of the cubic Bezier p0..p3, uniform in the parameter."""
    t = np.linspace(0.0, 1.0, n)[:, None]
    u = 1.0 - t
    return u**3 * p0 + 3 * u**2 * t * p1 + 3 * u * t**2 * p2 + t**3 * p3


def quadratic_bezier(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, n: int) -> np.ndarray:
    """``n`` points (n, D) of the quadratic Bezier p0..p2, uniform in the parameter."""
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) ** 2 * p0 + 2 * (1 - t) * t * p1 + t**2 * p2


def point_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd test: bool (P,) whether each of ``points`` (P, 2) lies inside ``polygon`` (V, 2)."""
    x, y = points[:, 0][:, None], points[:, 1][:, None]
    x0, y0 = polygon[:, 0][None], polygon[:, 1][None]
    x1, y1 = np.roll(polygon[:, 0], -1)[None], np.roll(polygon[:, 1], -1)[None]
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return np.sum(crosses & (x < xint), axis=1) % 2 == 1


def centerline(left: np.ndarray, right: np.ndarray, n: int = 10) -> np.ndarray:
    """AV2's midline: both boundaries resampled to ``n`` points by arc length and averaged (n, 3)."""
    return 0.5 * (resample(left, n) + resample(right, n))
