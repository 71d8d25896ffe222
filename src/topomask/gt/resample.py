"""Batched arc-length resampling: many polylines to the same point count in one vectorised pass."""

from __future__ import annotations

import numpy as np


def resample_polylines(lines: list[np.ndarray], num_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Resample each (N_k, 3) polyline to ``num_points`` points equally spaced in arc length.

    Equivalent to ``topomask.av2.interp_arc(num_points, line)`` for each line (zero-length steps are
    skipped), but one numpy pass for all lines.

    Args:
        lines: polylines with N_k >= 2 points each, any units (here metres, ego frame).
        num_points: points per output line (>= 2).

    Returns:
        ``(resampled (len(lines), num_points, 3) float64, arc lengths (len(lines),))``.
    """
    if not lines:
        return np.zeros((0, num_points, 3)), np.zeros(0)
    pts = np.concatenate(lines)
    sizes = np.array([len(ln) for ln in lines])
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    steps[starts[1:] - 1] = 0.0  # no step across line boundaries
    cum = np.concatenate([[0.0], np.cumsum(steps)])
    base = cum[starts]
    lengths = cum[starts + sizes - 1] - base
    frac = np.linspace(0.0, 1.0, num_points)
    targets = base[:, None] + lengths[:, None] * frac[None, :]
    # The step containing each target: the last vertex with cum <= target inside its own line.
    seg = np.searchsorted(cum, targets, side="right") - 1
    seg = np.clip(seg, starts[:, None], (starts + sizes - 2)[:, None])
    denom = cum[seg + 1] - cum[seg]
    t = np.divide(targets - cum[seg], denom, out=np.zeros_like(targets), where=denom > 0)
    out = pts[seg] + (pts[seg + 1] - pts[seg]) * t[..., None]
    out[:, 0] = pts[starts]
    out[:, -1] = pts[starts + sizes - 1]
    return out, lengths
