"""One AV2 sensor log on disk: map, poses, calibration and the sensor file index.

Layout (argoverse/av2-api ``src/av2/datasets/sensor/sensor_dataloader.py``)::

    <log_id>/city_SE3_egovehicle.feather
    <log_id>/calibration/{egovehicle_SE3_sensor,intrinsics}.feather
    <log_id>/map/log_map_archive_<log_id>____<CITY>_city_<n>.json
    <log_id>/sensors/lidar/<timestamp_ns>.feather
    <log_id>/sensors/cameras/<camera>/<timestamp_ns>.jpg
"""

from __future__ import annotations

import os
from functools import cached_property
from pathlib import Path

import numpy as np

from topomask.av2.calibration import SensorCalibration, read_calibration
from topomask.av2.map import ArgoverseMap, city_from_map_name, find_map_file, read_map
from topomask.av2.poses import PoseTable, read_poses

RING_CAMERAS: tuple[str, ...] = (
    "ring_rear_left",
    "ring_side_left",
    "ring_front_left",
    "ring_front_center",
    "ring_front_right",
    "ring_side_right",
    "ring_rear_right",
)
"""The seven AV2 ring cameras in AV2 order (``av2.datasets.sensor.constants.RingCameras``)."""


def _timestamps_in(folder: Path, suffix: str) -> np.ndarray:
    """Sorted int64 nanosecond timestamps of the ``<ts><suffix>`` files in ``folder`` (empty if absent)."""
    if not folder.is_dir():
        return np.zeros(0, dtype=np.int64)
    stamps = [int(p.name[: -len(suffix)]) for p in folder.iterdir() if p.name.endswith(suffix)
              and p.name[: -len(suffix)].isdigit()]
    return np.array(sorted(stamps), dtype=np.int64)


class SensorLog:
    """Lazy access to one AV2 sensor log folder; each part is read on first use and cached.

    Attributes:
        log_dir: the log folder; ``log_id`` is its name.
    """

    def __init__(self, log_dir: str | os.PathLike[str]) -> None:
        self.log_dir = Path(log_dir)
        self.log_id = self.log_dir.name

    def __repr__(self) -> str:
        return f"SensorLog({str(self.log_dir)!r})"

    @cached_property
    def city_name(self) -> str:
        """AV2 city code from the map file name (does not parse the map)."""
        return city_from_map_name(find_map_file(self.log_dir))

    @cached_property
    def map(self) -> ArgoverseMap:
        return read_map(self.log_dir)

    @cached_property
    def poses(self) -> PoseTable:
        return read_poses(self.log_dir)

    @cached_property
    def calibration(self) -> dict[str, SensorCalibration]:
        return read_calibration(self.log_dir)

    def lidar_timestamps(self) -> np.ndarray:
        """(S,) int64 timestamps of the LiDAR sweeps present on disk, sorted."""
        return _timestamps_in(self.log_dir / "sensors" / "lidar", ".feather")

    def lidar_path(self, timestamp_ns: int) -> Path:
        """Path of the sweep at ``timestamp_ns`` (whether or not it exists)."""
        return self.log_dir / "sensors" / "lidar" / f"{int(timestamp_ns)}.feather"

    def camera_timestamps(self, camera: str) -> np.ndarray:
        """(F,) int64 timestamps of the images of ``camera`` present on disk, sorted."""
        return _timestamps_in(self.log_dir / "sensors" / "cameras" / camera, ".jpg")

    def camera_path(self, camera: str, timestamp_ns: int) -> Path:
        """Path of the image of ``camera`` at ``timestamp_ns`` (whether or not it exists)."""
        return self.log_dir / "sensors" / "cameras" / camera / f"{int(timestamp_ns)}.jpg"


def is_log_dir(path: Path) -> bool:
    """A folder looks like an AV2 log if it has a pose table or a ``map/`` folder."""
    return (path / "city_SE3_egovehicle.feather").is_file() or (path / "map").is_dir()


def find_logs(root: str | os.PathLike[str]) -> list[Path]:
    """All AV2 log folders at or below ``root``, sorted by log id (then path); a log's own subfolders are not searched.

    Raises:
        FileNotFoundError: ``root`` is not a folder.
    """
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: not a folder (expected a folder of AV2 logs)")
    found: list[Path] = []
    stack = [root]
    while stack:
        folder = stack.pop()
        if is_log_dir(folder):
            found.append(folder)
            continue
        stack.extend(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith("."))
    return sorted(found, key=lambda p: (p.name, str(p)))
