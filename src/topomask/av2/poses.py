"""Ego poses of an AV2 log: ``city_SE3_egovehicle.feather`` (ego -> city, nanosecond timestamps)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from topomask.av2.errors import Av2FormatError
from topomask.av2.geometry import SE3, quat_to_rotation
from topomask.av2.tables import read_columns

POSES_FILE = "city_SE3_egovehicle.feather"
POSE_COLUMNS = ("timestamp_ns", "qw", "qx", "qy", "qz", "tx_m", "ty_m", "tz_m")


@dataclass(frozen=True)
class PoseTable:
    """All ego poses of a log, sorted by time.

    Attributes:
        timestamps_ns: (T,) int64, strictly increasing.
        rotation: (T, 3, 3) float64, ego -> city.
        translation: (T, 3) float64, ego position in the city frame, metres.
    """

    timestamps_ns: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray

    def __len__(self) -> int:
        return len(self.timestamps_ns)

    def nearest_index(self, timestamps_ns: np.ndarray | int) -> np.ndarray:
        """Index of the pose nearest in time to each query (vectorised; ties go to the earlier pose)."""
        query = np.asarray(timestamps_ns, dtype=np.int64)
        if len(self) == 1:
            return np.zeros(query.shape, dtype=np.int64)
        right = np.clip(np.searchsorted(self.timestamps_ns, query), 1, len(self) - 1)
        left = right - 1
        pick_right = np.abs(self.timestamps_ns[right] - query) < np.abs(query - self.timestamps_ns[left])
        return np.where(pick_right, right, left)

    def at(self, timestamp_ns: int) -> SE3:
        """``city_SE3_ego`` at ``timestamp_ns``: the exact pose if recorded, else the nearest in time."""
        i = int(self.nearest_index(timestamp_ns))
        return SE3(self.rotation[i], self.translation[i])


def read_poses(log_dir: str | os.PathLike[str]) -> PoseTable:
    """Read ``<log_dir>/city_SE3_egovehicle.feather`` into a time-sorted :class:`PoseTable`.

    Raises:
        Av2FormatError: file missing, a column missing, no rows, non-finite values or repeated timestamps.
    """
    log_dir = Path(log_dir)
    path = log_dir / POSES_FILE
    cols = read_columns(path, POSE_COLUMNS, log_id=log_dir.name)
    ts = cols["timestamp_ns"].astype(np.int64)
    quat = np.stack([cols[c] for c in ("qw", "qx", "qy", "qz")], axis=1).astype(np.float64)
    trans = np.stack([cols[c] for c in ("tx_m", "ty_m", "tz_m")], axis=1).astype(np.float64)
    if not (np.all(np.isfinite(quat)) and np.all(np.isfinite(trans))) or np.any(np.linalg.norm(quat, axis=1) == 0):
        raise Av2FormatError("non-finite pose or zero quaternion (expected unit qw..qz and finite tx_m..tz_m)",
                             path=path, log_id=log_dir.name)
    order = np.argsort(ts, kind="stable")
    ts, quat, trans = ts[order], quat[order], trans[order]
    if np.any(np.diff(ts) == 0):
        raise Av2FormatError("repeated timestamp_ns (expected one pose per timestamp)", path=path,
                             log_id=log_dir.name)
    return PoseTable(ts, quat_to_rotation(quat), trans)
