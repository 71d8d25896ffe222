"""Sensor calibration of an AV2 log: ``calibration/egovehicle_SE3_sensor.feather`` and ``intrinsics.feather``."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from topomask.av2.geometry import SE3
from topomask.av2.tables import read_columns

EXTRINSICS_FILE = "calibration/egovehicle_SE3_sensor.feather"
INTRINSICS_FILE = "calibration/intrinsics.feather"
EXTRINSIC_COLUMNS = ("sensor_name", "qw", "qx", "qy", "qz", "tx_m", "ty_m", "tz_m")
INTRINSIC_COLUMNS = ("sensor_name", "fx_px", "fy_px", "cx_px", "cy_px", "k1", "k2", "k3", "height_px", "width_px")


@dataclass(frozen=True)
class SensorCalibration:
    """Calibration of one sensor.

    Attributes:
        name: AV2 sensor name (e.g. ``ring_front_center``, ``up_lidar``).
        ego_SE3_sensor: sensor -> ego transform (metres).
        K: (3, 3) float64 pinhole intrinsics in pixels (cameras only, else ``None``).
        distortion: (3,) float64 radial coefficients ``(k1, k2, k3)`` (cameras only).
        width: image width in pixels (cameras only).
        height: image height in pixels (cameras only).
    """

    name: str
    ego_SE3_sensor: SE3
    K: np.ndarray | None = None
    distortion: np.ndarray | None = None
    width: int | None = None
    height: int | None = None

    @property
    def is_camera(self) -> bool:
        return self.K is not None


def read_calibration(log_dir: str | os.PathLike[str]) -> dict[str, SensorCalibration]:
    """All sensors of a log keyed by name; cameras carry intrinsics (``intrinsics.feather`` rows).

    Raises:
        Av2FormatError: a calibration file or column is missing.
    """
    log_dir = Path(log_dir)
    ext = read_columns(log_dir / EXTRINSICS_FILE, EXTRINSIC_COLUMNS, log_id=log_dir.name)
    intr = read_columns(log_dir / INTRINSICS_FILE, INTRINSIC_COLUMNS, log_id=log_dir.name)
    intr_row = {str(name): i for i, name in enumerate(intr["sensor_name"])}
    sensors = {}
    for i, raw_name in enumerate(ext["sensor_name"]):
        name = str(raw_name)
        quat = np.array([ext[c][i] for c in ("qw", "qx", "qy", "qz")], dtype=np.float64)
        trans = np.array([ext[c][i] for c in ("tx_m", "ty_m", "tz_m")], dtype=np.float64)
        pose = SE3.from_quaternion(quat, trans)
        j = intr_row.get(name)
        if j is None:
            sensors[name] = SensorCalibration(name, pose)
            continue
        K = np.array(
            [[intr["fx_px"][j], 0.0, intr["cx_px"][j]], [0.0, intr["fy_px"][j], intr["cy_px"][j]], [0.0, 0.0, 1.0]]
        )
        dist = np.array([intr[c][j] for c in ("k1", "k2", "k3")], dtype=np.float64)
        sensors[name] = SensorCalibration(name, pose, K, dist, int(intr["width_px"][j]), int(intr["height_px"][j]))
    return sensors
