"""Normalisation of heights and Bezier control points against the BEV grid (all exactly invertible).

* Height: ``h = (z - z_min) / (z_max - z_min)``, so the voxel range ``[z_min, z_max]`` of the
  grid (``[-10, 10]`` m in the paper) maps to ``[0, 1]`` and the ego ground plane ``z = 0`` to 0.5.
  It is affine and unclipped: a height outside the voxel range maps outside ``[0, 1]`` and comes back
  unchanged. This is the target of the height head (paper Eq. TargetHeight, "normalized height").
* Every function takes numpy arrays (returned as float64) or torch tensors (dtype and device kept),
  so the training code can apply them to network outputs directly.
* Bezier control points (TopoMLP's convention, normalised by the perception range):
  ``x_n = (x - x_min) / (x_max - x_min)``, ``y_n = (y - y_min) / (y_max - y_min)`` and ``z_n`` as the
  height above. Control points of a curve inside the grid may still lie outside ``[0, 1]``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from topomask.raster.grid import BevGrid


def _is_tensor(x: Any) -> bool:
    return type(x).__module__.startswith("torch")


def _as_float(x: Any) -> Any:
    """A torch tensor stays a tensor (dtype and device kept); anything else becomes a float64 array."""
    return x if _is_tensor(x) else np.asarray(x, dtype=np.float64)


def _like(values: np.ndarray, x: Any) -> Any:
    """``values`` as a constant of the same kind (and for a tensor the same dtype and device) as ``x``."""
    if _is_tensor(x):
        import torch

        return torch.as_tensor(values, dtype=x.dtype, device=x.device)
    return values


def normalize_height(z: np.ndarray, grid: BevGrid) -> np.ndarray:
    """Ego-frame height in metres ``(...)`` -> normalised height ``(...)`` (0 at ``z_min``, 1 at ``z_max``)."""
    return (_as_float(z) - grid.z_min) / (grid.z_max - grid.z_min)


def denormalize_height(h: np.ndarray, grid: BevGrid) -> np.ndarray:
    """Normalised height ``(...)`` -> ego-frame height in metres ``(...)``; the inverse of :func:`normalize_height`."""
    return _as_float(h) * (grid.z_max - grid.z_min) + grid.z_min


def _bezier_bounds(grid: BevGrid) -> tuple[np.ndarray, np.ndarray]:
    lo = np.array([grid.x_min, grid.y_min, grid.z_min])
    span = np.array([grid.x_max - grid.x_min, grid.y_max - grid.y_min, grid.z_max - grid.z_min])
    return lo, span


def normalize_bezier(ctrl: np.ndarray, grid: BevGrid) -> np.ndarray:
    """Control points ``(..., 3)`` in ego metres -> normalised ``(..., 3)`` (grid extent -> ``[0, 1]``)."""
    ctrl = _as_float(ctrl)
    if ctrl.shape[-1] != 3:
        raise ValueError(f"normalize_bezier: ctrl must have shape (..., 3), got {tuple(ctrl.shape)}")
    lo, span = _bezier_bounds(grid)
    return (ctrl - _like(lo, ctrl)) / _like(span, ctrl)


def denormalize_bezier(ctrl_norm: np.ndarray, grid: BevGrid) -> np.ndarray:
    """Normalised control points ``(..., 3)`` -> ego metres ``(..., 3)``; the inverse of :func:`normalize_bezier`."""
    ctrl_norm = _as_float(ctrl_norm)
    if ctrl_norm.shape[-1] != 3:
        raise ValueError(f"denormalize_bezier: ctrl_norm must have shape (..., 3), got {tuple(ctrl_norm.shape)}")
    lo, span = _bezier_bounds(grid)
    return ctrl_norm * _like(span, ctrl_norm) + _like(lo, ctrl_norm)
