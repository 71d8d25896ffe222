"""Assembling OpenLane-V2 frames (sensors, pose, paths, annotation) for the keyframes of one AV2 log."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from topomask.av2 import RING_CAMERAS, SE3, SensorCalibration, SensorLog
from topomask.gt.formats import FRAME_VERSION


def _relative(path: Path, data_root: Path) -> str:
    try:
        return path.relative_to(data_root).as_posix()
    except ValueError:
        return path.as_posix()


def _nearest(stamps: np.ndarray, t: int) -> int | None:
    """The element of sorted ``stamps`` nearest to ``t`` (ties: the earlier), ``None`` if empty."""
    if len(stamps) == 0:
        return None
    i = int(np.searchsorted(stamps, t))
    candidates = [int(stamps[k]) for k in (i - 1, i) if 0 <= k < len(stamps)]
    return min(candidates, key=lambda s: (abs(s - t), s))


class FrameFactory:
    """Builds frames for one log; camera/LiDAR file indexes and calibration are read once.

    Args:
        log: the sensor log.
        data_root: paths in frames are relative to this folder (usually the ``--logs`` folder).
        source: ``meta_data.source`` (``argoverse2`` or ``topomask-synth``).
        calibration: the log's calibration; ``{}`` (no ``sensor`` entries) when the log has none.
    """

    def __init__(self, log: SensorLog, data_root: str | os.PathLike[str], source: str,
                 calibration: dict[str, SensorCalibration]) -> None:
        self.log = log
        self.data_root = Path(data_root).resolve()
        self.source = source
        self.cameras = [c for c in RING_CAMERAS if c in calibration and calibration[c].is_camera]
        self.calibration = calibration
        self.camera_stamps = {c: log.camera_timestamps(c) for c in self.cameras}
        self.lidar_stamps = log.lidar_timestamps()
        self.log_dir = log.log_dir.resolve()

    def sensor_entries(self, timestamp_ns: int) -> dict[str, Any]:
        """``sensor`` dict: per ring camera the nearest image on disk (or ``None``) and its calibration."""
        entries = {}
        for cam in self.cameras:
            calib = self.calibration[cam]
            stamp = _nearest(self.camera_stamps[cam], timestamp_ns)
            image = None if stamp is None else _relative(self.log_dir / "sensors" / "cameras" / cam / f"{stamp}.jpg",
                                                          self.data_root)
            entries[cam] = {
                "image_path": image,
                "extrinsic": {"rotation": calib.ego_SE3_sensor.rotation.copy(),
                              "translation": calib.ego_SE3_sensor.translation.copy()},
                "intrinsic": {"K": calib.K.copy(), "distortion": calib.distortion.copy()},
            }
        return entries

    def lidar_path(self, timestamp_ns: int) -> str | None:
        """Nearest LiDAR sweep on disk relative to the data root, ``None`` if the log has none."""
        stamp = _nearest(self.lidar_stamps, timestamp_ns)
        if stamp is None:
            return None
        return _relative(self.log_dir / "sensors" / "lidar" / f"{stamp}.feather", self.data_root)

    def frame(self, segment_id: str, timestamp_ns: int, city_SE3_ego: SE3, annotation: dict[str, Any]) -> dict:
        """One frame in pickle conventions (see :mod:`topomask.gt.formats`)."""
        return {
            "version": FRAME_VERSION,
            "segment_id": str(segment_id),
            "meta_data": {"source": self.source, "source_id": self.log.log_id, "city": self.log.city_name},
            "timestamp": int(timestamp_ns),
            "sensor": self.sensor_entries(timestamp_ns),
            "pose": {"rotation": city_SE3_ego.rotation.copy(), "translation": city_SE3_ego.translation.copy()},
            "lidar_path": self.lidar_path(timestamp_ns),
            "annotation": annotation,
        }
