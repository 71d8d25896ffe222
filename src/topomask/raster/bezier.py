"""Cubic Bezier curves: the Bezier head's targets and how its output is sampled.

The fit follows TopoMLP's ``bezier_Endpointfixed``
(``wudongming97/TopoMLP:projects/topomlp/datasets/pipelines/transforms.py``): the polyline is first
resampled to ``n_samples`` points equidistant in 3D arc length, point k gets the parameter
``t_k = k / (n_samples - 1)``, the end control points are fixed to the polyline's first and last
points, and the two inner control points solve the least-squares problem on the Bernstein matrix.
The Bernstein matrix is the same for every instance, so the whole frame is one 2 x 2 solve.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from topomask.raster.polyline import resample_arc_many

NUM_CONTROL_POINTS = 4


def bernstein_matrix(t: np.ndarray) -> np.ndarray:
    """Cubic Bernstein basis ``(n, 4)`` at parameters ``t`` ``(n,)`` in ``[0, 1]``."""
    t = np.asarray(t, dtype=np.float64)[:, None]
    k = np.arange(NUM_CONTROL_POINTS)
    binom = np.array([1.0, 3.0, 3.0, 1.0])
    return binom * t**k * (1.0 - t) ** (NUM_CONTROL_POINTS - 1 - k)


def fit_bezier(polylines: list[np.ndarray], n_samples: int = 100) -> np.ndarray:
    """End-point-fixed least-squares cubic Bezier of each polyline.

    Args:
        polylines: L arrays ``(K_l, 3)`` of ego-frame points in metres, ordered start to end.
        n_samples: points of the arc-length resampling the fit is made on (TopoMLP's interpolation).

    Returns:
        float64 ``(L, 4, 3)`` control points in ego metres; ``[:, 0]`` and ``[:, 3]`` are the
        polyline's first and last points.
    """
    if not polylines:
        return np.zeros((0, NUM_CONTROL_POINTS, 3))
    samples = resample_arc_many(polylines, n_samples)
    basis = bernstein_matrix(np.linspace(0.0, 1.0, n_samples))
    first, last = samples[:, 0], samples[:, -1]
    residual = samples - basis[None, :, :1] * first[:, None] - basis[None, :, 3:] * last[:, None]
    inner = basis[:, 1:3]
    inner_ctrl = np.einsum("ij,ljd->lid", np.linalg.inv(inner.T @ inner) @ inner.T, residual)
    return np.concatenate([first[:, None], inner_ctrl, last[:, None]], axis=1)


def bezier_sample(ctrl: Any, n: int) -> Any:
    """Sample cubic Bezier curves at ``n`` uniform parameters ``t = linspace(0, 1, n)`` (TopoMLP's output path).

    Args:
        ctrl: ``(..., 4, 3)`` control points (numpy array or torch tensor), any unit; the samples
            share it (denormalise first to get metres).
        n: number of samples (>= 2).

    Returns:
        ``(..., n, 3)`` points ordered from ``ctrl[..., 0, :]`` to ``ctrl[..., 3, :]``: a float64
        array for numpy input, a tensor of the input's dtype and device for torch input.
    """
    if n < 2:
        raise ValueError(f"bezier_sample: n must be >= 2, got {n}")
    if tuple(ctrl.shape[-2:]) != (NUM_CONTROL_POINTS, 3):
        raise ValueError(f"bezier_sample: ctrl must have shape (..., 4, 3), got {tuple(ctrl.shape)}")
    basis = bernstein_matrix(np.linspace(0.0, 1.0, n))
    if type(ctrl).__module__.startswith("torch"):
        import torch

        return torch.einsum("nk,...kd->...nd", torch.as_tensor(basis, dtype=ctrl.dtype, device=ctrl.device), ctrl)
    return np.einsum("nk,...kd->...nd", basis, np.asarray(ctrl, dtype=np.float64))
