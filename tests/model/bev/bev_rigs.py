"""Hand-built camera rigs for the BEV encoder tests (no dependency on the AV2 reader or the synthetic world)."""

from __future__ import annotations

import math

import numpy as np
import torch

#: camera axes (x right, y down, z forward) -> ego axes (x forward, y left, z up) for a camera facing +x.
CAM_AXES_TO_EGO_FORWARD = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def yaw_matrix(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def pitch_matrix(pitch: float) -> np.ndarray:
    """Rotation about the ego y axis; positive pitches the optical axis down."""
    c, s = math.cos(pitch), math.sin(pitch)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def camera_to_ego(yaw: float, position: tuple[float, float, float], pitch: float = 0.0) -> np.ndarray:
    """4x4 camera -> ego of a camera at ``position`` (ego metres) whose optical axis has heading ``yaw``."""
    matrix = np.eye(4)
    matrix[:3, :3] = yaw_matrix(yaw) @ pitch_matrix(pitch) @ CAM_AXES_TO_EGO_FORWARD
    matrix[:3, 3] = position
    return matrix


def pinhole(f: float, cx: float, cy: float) -> np.ndarray:
    return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])


def ring_rig(n: int, image_hw: tuple[int, int], f: float = 60.0) -> tuple[torch.Tensor, torch.Tensor]:
    """``n`` cameras evenly spread in yaw around a car: intrinsics ``(n, 3, 3)``, cam_to_ego ``(n, 4, 4)``."""
    height, width = image_hw
    K = np.stack([pinhole(f, width / 2, height / 2)] * n)
    E = np.stack([camera_to_ego(2 * math.pi * i / n, (1.2, 0.1 * i, 1.6), pitch=0.05) for i in range(n)])
    return torch.tensor(K, dtype=torch.float32), torch.tensor(E, dtype=torch.float32)
