"""AV2 LiDAR sweeps: ``sensors/lidar/<timestamp_ns>.feather`` (points already in the ego frame)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from topomask.av2.errors import Av2FormatError
from topomask.av2.tables import read_columns

LIDAR_COLUMNS = ("x", "y", "z", "intensity")


def read_lidar_sweep(path: str | os.PathLike[str]) -> np.ndarray:
    """Read one sweep as (N, 4) float32 ``[x, y, z, intensity]``: ego frame, metres; intensity 0..255.

    Raises:
        Av2FormatError: missing file or a missing ``x``/``y``/``z``/``intensity`` column, or non-finite xyz.
    """
    path = Path(path)
    log_id = path.parent.parent.parent.name if len(path.parts) >= 4 else None
    cols = read_columns(path, LIDAR_COLUMNS, log_id=log_id)
    points = np.stack([cols[c].astype(np.float32) for c in LIDAR_COLUMNS], axis=1)
    if not np.all(np.isfinite(points[:, :3])):
        raise Av2FormatError("non-finite x/y/z in sweep (expected finite ego-frame metres)", path=path, log_id=log_id)
    return points
