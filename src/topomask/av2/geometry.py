"""Rigid transforms (SE3) and unit-quaternion conversions in the AV2 convention.

AV2 stores rotations as scalar-first unit quaternions ``(qw, qx, qy, qz)`` and names transforms
``target_SE3_source``: ``city_SE3_egovehicle`` maps ego-frame points into the city frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def quat_to_rotation(quat_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrices from scalar-first quaternions.

    Args:
        quat_wxyz: (..., 4) quaternions ``(qw, qx, qy, qz)``; normalised here, so any non-zero scale works.

    Returns:
        (..., 3, 3) float64 rotation matrices.
    """
    q = np.asarray(quat_wxyz, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    rot = np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )
    return rot.reshape(*q.shape[:-1], 3, 3)


def rotation_to_quat(rotation: np.ndarray) -> np.ndarray:
    """Scalar-first unit quaternions ``(qw, qx, qy, qz)`` with ``qw >= 0`` from (..., 3, 3) rotation matrices.

    Uses Shepperd's method (pick the largest of the four squared components) for numerical stability.
    """
    r = np.asarray(rotation, dtype=np.float64)
    batch = r.shape[:-2]
    r = r.reshape(-1, 3, 3)
    m00, m11, m22 = r[:, 0, 0], r[:, 1, 1], r[:, 2, 2]
    sq = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], axis=1)
    pick = np.argmax(sq, axis=1)
    quat = np.empty((r.shape[0], 4))
    for k in range(4):
        sel = pick == k
        if not np.any(sel):
            continue
        rk = r[sel]
        s = 2.0 * np.sqrt(np.maximum(sq[sel, k], 1e-300))
        d10, d01 = rk[:, 1, 0], rk[:, 0, 1]
        d20, d02 = rk[:, 2, 0], rk[:, 0, 2]
        d21, d12 = rk[:, 2, 1], rk[:, 1, 2]
        if k == 0:
            comp = [s / 4, (d21 - d12) / s, (d02 - d20) / s, (d10 - d01) / s]
        elif k == 1:
            comp = [(d21 - d12) / s, s / 4, (d01 + d10) / s, (d02 + d20) / s]
        elif k == 2:
            comp = [(d02 - d20) / s, (d01 + d10) / s, s / 4, (d12 + d21) / s]
        else:
            comp = [(d10 - d01) / s, (d02 + d20) / s, (d12 + d21) / s, s / 4]
        quat[sel] = np.stack(comp, axis=1)
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    quat[quat[:, 0] < 0] *= -1
    return quat.reshape(*batch, 4)


@dataclass(frozen=True)
class SE3:
    """A rigid transform ``p_target = rotation @ p_source + translation`` (metres).

    Attributes:
        rotation: (3, 3) float64 rotation matrix.
        translation: (3,) float64 translation in metres.
    """

    rotation: np.ndarray
    translation: np.ndarray

    def __post_init__(self) -> None:
        rot = np.asarray(self.rotation, dtype=np.float64)
        trans = np.asarray(self.translation, dtype=np.float64)
        if rot.shape != (3, 3) or trans.shape != (3,):
            raise ValueError(f"SE3 needs rotation (3, 3) and translation (3,), got {rot.shape} and {trans.shape}")
        object.__setattr__(self, "rotation", rot)
        object.__setattr__(self, "translation", trans)

    @classmethod
    def from_quaternion(cls, quat_wxyz: np.ndarray, translation: np.ndarray) -> SE3:
        """Build from a scalar-first quaternion (4,) and a translation (3,) in metres."""
        return cls(quat_to_rotation(quat_wxyz), translation)

    @classmethod
    def from_matrix(cls, matrix: np.ndarray) -> SE3:
        """Build from a (4, 4) homogeneous matrix."""
        m = np.asarray(matrix, dtype=np.float64)
        if m.shape != (4, 4):
            raise ValueError(f"SE3.from_matrix needs a (4, 4) matrix, got {m.shape}")
        return cls(m[:3, :3], m[:3, 3])

    @classmethod
    def identity(cls) -> SE3:
        """The identity transform."""
        return cls(np.eye(3), np.zeros(3))

    def transform_points(self, points: np.ndarray) -> np.ndarray:
        """Map (N, 3) source-frame points to the target frame; returns float64 (N, 3)."""
        pts = np.asarray(points, dtype=np.float64)
        return pts @ self.rotation.T + self.translation

    def inverse(self) -> SE3:
        """``source_SE3_target`` for this ``target_SE3_source``."""
        rot_t = self.rotation.T
        return SE3(rot_t, -rot_t @ self.translation)

    def compose(self, right: SE3) -> SE3:
        """``self ∘ right``: first apply ``right``, then ``self`` (``a_SE3_c = a_SE3_b.compose(b_SE3_c)``)."""
        return SE3(self.rotation @ right.rotation, self.rotation @ right.translation + self.translation)

    def as_matrix(self) -> np.ndarray:
        """(4, 4) float64 homogeneous matrix."""
        m = np.eye(4)
        m[:3, :3] = self.rotation
        m[:3, 3] = self.translation
        return m

    def quaternion(self) -> np.ndarray:
        """The rotation as a scalar-first unit quaternion (4,) with ``qw >= 0``."""
        return rotation_to_quat(self.rotation)
