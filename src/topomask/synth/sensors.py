"""The sensor rig: seven AV2-like ring cameras and one spinning LiDAR, with AV2 frame conventions.

Ego frame: x forward, y left, z up, origin at the rear axle 0.33 m above the ground (AV2's
``city_SE3_egovehicle`` z sits ~0.32 m above its ground-height raster). Camera frame: x right,
y down, z forward. Extrinsics are sensor->ego. The ring geometry follows AV2's published rig in
round numbers (optical axes at 0, +-45, +-99, +-153 degrees yaw; side and front-corner cameras
pitched 3 degrees down; ``ring_front_center`` portrait 1550 x 2048 with f = 1776 px, the others
2048 x 1550 with f = 1687 px at full scale), perturbed per log by a fraction of a degree and a few
millimetres, as real per-vehicle calibrations differ. Images are rendered with a pinhole model
and written with zero distortion coefficients (k1 = k2 = k3 = 0), which is then exactly true.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..av2 import RING_CAMERAS

#: Row order of the real calibration files (alphabetical).
CAMERA_ORDER = tuple(sorted(RING_CAMERAS))
LIDAR_NAME = "up_lidar"
EGO_HEIGHT_M = 0.33

# name: (yaw deg, pitch deg, x, y, z, portrait)
_RIG = {
    "ring_front_center": (0.0, 0.0, 1.63, 0.0, 1.40, True),
    "ring_front_left": (45.0, -3.0, 1.55, 0.20, 1.39, False),
    "ring_front_right": (-45.0, -3.0, 1.55, -0.20, 1.40, False),
    "ring_rear_left": (153.0, 0.0, 1.09, 0.13, 1.42, False),
    "ring_rear_right": (-153.0, 0.0, 1.10, -0.13, 1.42, False),
    "ring_side_left": (99.0, -3.0, 1.31, 0.28, 1.41, False),
    "ring_side_right": (-99.0, -3.0, 1.31, -0.28, 1.40, False),
}
_LIDAR_T = (1.35, 0.0, 1.64)


@dataclass(frozen=True)
class Camera:
    """``R`` (3, 3) and ``t`` (3,) camera->ego; pinhole ``fx, fy, cx, cy`` and size in pixels."""

    name: str
    R: np.ndarray
    t: np.ndarray
    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int


@dataclass(frozen=True)
class Lidar:
    """``R``, ``t`` sensor->ego; ``elevations`` (B,) rad ascending (laser_number = index)."""

    R: np.ndarray
    t: np.ndarray
    elevations: np.ndarray
    azimuth_steps: int
    max_range_m: float


def camera_rotation(yaw_deg: float, pitch_deg: float, roll_deg: float = 0.0) -> np.ndarray:
    """Camera->ego rotation for an optical axis at ``yaw`` (left positive) and ``pitch`` (up positive)."""
    yaw, pitch = np.radians(yaw_deg), np.radians(pitch_deg)
    z = np.array([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)])
    x = np.array([np.sin(yaw), -np.cos(yaw), 0.0])
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=1)
    if roll_deg:
        R = R @ Rotation.from_euler("z", roll_deg, degrees=True).as_matrix()
    return R


def make_rig(scale: float, rng: np.random.Generator) -> list[Camera]:
    """The seven ring cameras at ``scale`` x AV2 resolution, with this log's small calibration offsets."""
    cams = []
    for name in CAMERA_ORDER:
        yaw, pitch, x, y, z, portrait = _RIG[name]
        dyaw, dpitch, droll = rng.normal(0.0, 0.25, size=3)
        R = camera_rotation(yaw + dyaw, pitch + dpitch, droll)
        t = np.array([x, y, z]) + rng.normal(0.0, 0.004, size=3)
        w_full, h_full, f_full = (1550, 2048, 1776.0) if portrait else (2048, 1550, 1687.0)
        w, h = round(w_full * scale), round(h_full * scale)
        f = f_full * scale * (1.0 + rng.normal(0.0, 0.002))
        cams.append(Camera(name, R, t, f, f, w / 2 + rng.normal(0.0, 0.3), h / 2 + rng.normal(0.0, 0.3), w, h))
    return cams


def make_lidar(beams: int, azimuth_steps: int, max_range_m: float, min_el: float, max_el: float) -> Lidar:
    """A spinning LiDAR with beams denser near the horizon (like a VLP-32C / AV2's 32-beam units)."""
    u = np.linspace(-1.0, 1.0, beams)
    warped = np.sign(u) * np.abs(u) ** 1.6  # denser around the middle of the field of view
    mid = float(np.clip(-3.0, min_el + 1.0, max_el - 1.0))  # beams crowd just below the horizon
    span_lo, span_hi = mid - min_el, max_el - mid
    el = np.where(warped < 0, mid + warped * span_lo, mid + warped * span_hi)
    R = Rotation.from_euler("z", -0.3, degrees=True).as_matrix()
    return Lidar(R, np.array(_LIDAR_T), np.radians(np.sort(el)), azimuth_steps, max_range_m)


def quat_wxyz(R: np.ndarray) -> np.ndarray:
    """(qw, qx, qy, qz) of rotation ``R`` (3, 3) (AV2 order), with qw >= 0."""
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    q = np.array([w, x, y, z])
    return q if q[0] >= 0 else -q
