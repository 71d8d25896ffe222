"""Camera rigs for the BEV encoder: network-input intrinsics and camera -> ego extrinsics, validated.

A rig is built from an AV2 calibration (``topomask.av2.read_calibration``) or from an OpenLane-V2 frame's
``frame['sensor']``; both go through :class:`~topomask.model.bev.image_transform.ImagePreprocess`, so the
intrinsics match the pre-processed images. Missing or malformed calibration fails here, naming the log (or
frame) and the camera.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from topomask.model.bev.image_transform import ImagePreprocess


@dataclass(frozen=True)
class CameraRig:
    """``N`` cameras in encoder order.

    Attributes:
        names: camera names, ``(N,)``.
        intrinsics: ``(N, 3, 3)`` float64 network-input intrinsics (pixels; ``P @ K``).
        cam_to_ego: ``(N, 4, 4)`` float64 camera -> ego transforms (metres).
    """

    names: tuple[str, ...]
    intrinsics: np.ndarray
    cam_to_ego: np.ndarray

    def tensors(self, dtype: torch.dtype = torch.float32) -> tuple[Tensor, Tensor]:
        """``(intrinsics (N, 3, 3), cam_to_ego (N, 4, 4))`` as tensors."""
        return torch.as_tensor(self.intrinsics, dtype=dtype), torch.as_tensor(self.cam_to_ego, dtype=dtype)


def _check_extrinsic(matrix: np.ndarray, where: str) -> np.ndarray:
    matrix = np.asarray(matrix, dtype=np.float64)
    if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
        raise ValueError(f"{where}: camera->ego extrinsic must be a finite 4x4 matrix, got shape {matrix.shape}")
    rot = matrix[:3, :3]
    if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-4) or np.linalg.det(rot) < 0:
        raise ValueError(f"{where}: camera->ego rotation is not a proper rotation matrix")
    return matrix


def rig_from_calibration(
    calibration: Mapping[str, Any], cameras: Sequence[str], preprocess: ImagePreprocess, log_id: str
) -> CameraRig:
    """Rig from ``{name: SensorCalibration}`` (fields ``K``, ``ego_SE3_sensor``, ``width``, ``height``).

    Raises:
        ValueError: a camera of ``cameras`` is missing from the calibration or lacks intrinsics / image size.
    """
    intrinsics, extrinsics = [], []
    for name in cameras:
        where = f"log {log_id}, camera {name!r}"
        if name not in calibration:
            raise ValueError(f"{where}: no calibration for this camera (calibration has {sorted(calibration)})")
        calib = calibration[name]
        if getattr(calib, "K", None) is None or calib.width is None or calib.height is None:
            raise ValueError(f"{where}: calibration has no intrinsics / image size (is it a camera?)")
        intrinsics.append(preprocess.transform_intrinsics(calib.K, name, int(calib.width), int(calib.height)))
        extrinsics.append(_check_extrinsic(calib.ego_SE3_sensor.as_matrix(), where))
    return CameraRig(tuple(cameras), np.stack(intrinsics), np.stack(extrinsics))


def rig_from_frame(
    frame: Mapping[str, Any],
    cameras: Sequence[str],
    preprocess: ImagePreprocess,
    image_sizes: Mapping[str, tuple[int, int]],
) -> CameraRig:
    """Rig from an OpenLane-V2 frame (``frame['sensor'][camera]['intrinsic']['K']`` and
    ``['extrinsic']['rotation' | 'translation']``, camera -> ego), with ``image_sizes[camera] = (width, height)``
    of the source images.

    Raises:
        ValueError: naming the frame's log (``meta_data.source_id``) and the camera that is missing or malformed.
    """
    meta = frame.get("meta_data", {}) or {}
    frame_name = f"log {meta.get('source_id', '?')}, frame {frame.get('timestamp', '?')}"
    sensors = frame.get("sensor") or {}
    intrinsics, extrinsics = [], []
    for name in cameras:
        where = f"{frame_name}, camera {name!r}"
        if name not in sensors:
            raise ValueError(f"{where}: frame['sensor'] has no entry for this camera (has {sorted(sensors)})")
        entry = sensors[name]
        try:
            K = np.asarray(entry["intrinsic"]["K"], dtype=np.float64)
            rot = np.asarray(entry["extrinsic"]["rotation"], dtype=np.float64)
            trans = np.asarray(entry["extrinsic"]["translation"], dtype=np.float64).reshape(-1)
        except (KeyError, TypeError) as err:
            raise ValueError(f"{where}: missing calibration field {err} (expected intrinsic.K, "
                             "extrinsic.rotation and extrinsic.translation)") from None
        if name not in image_sizes:
            raise ValueError(f"{where}: no source image size given for this camera")
        if rot.shape != (3, 3) or trans.shape != (3,):
            raise ValueError(f"{where}: extrinsic rotation must be 3x3 and translation (3,), got "
                             f"{rot.shape} and {trans.shape}")
        matrix = np.eye(4)
        matrix[:3, :3], matrix[:3, 3] = rot, trans
        width, height = image_sizes[name]
        try:
            intrinsics.append(preprocess.transform_intrinsics(K, name, int(width), int(height)))
        except ValueError as err:
            raise ValueError(f"{frame_name}: {err}") from None
        extrinsics.append(_check_extrinsic(matrix, where))
    return CameraRig(tuple(cameras), np.stack(intrinsics), np.stack(extrinsics))
