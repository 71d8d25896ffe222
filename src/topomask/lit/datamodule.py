"""DataModule over OpenLane-V2-format frames (``topomask.gt`` output, real or synthetic).

A sample is one frame: its seven ring-camera images (pre-processed by the BEV encoder's
:class:`~topomask.model.bev.ImagePreprocess`, intrinsics carried along), optionally its LiDAR sweep,
and the raster training targets of its centerlines (or lane dividers) built by
:func:`topomask.raster.build_targets` on the model's BEV grid, with the lane-lane adjacency.

Paths in frames (``image_path``, ``lidar_path``) are relative to ``data_root``. Every file is checked
when a split is set up, so a missing image or sweep fails before training starts, naming the frame,
the sensor and the path.
"""

from __future__ import annotations

import os
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import lightning.pytorch as pl
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset
from torchvision.transforms import ColorJitter

from topomask.av2 import read_lidar_sweep
from topomask.gt.formats import read_collection
from topomask.model.bev import ImagePreprocess
from topomask.model.bev.presets import RING_CAMERAS
from topomask.model.targets import LaneTargets
from topomask.raster import BevGrid, build_targets
from topomask.raster.targets import FG_BAND_PX, MASK_THICKNESS_PX

LINE_KEYS = {"centerline": "lane_centerline", "lane_divider": "lane_divider"}


@dataclass(frozen=True)
class PhotometricAugment:
    """Colour jitter of the camera images (training only); geometry is untouched, so intrinsics stay valid.

    Attributes: the ``torchvision.transforms.ColorJitter`` ranges.
    """

    brightness: float = 0.0
    contrast: float = 0.0
    saturation: float = 0.0
    hue: float = 0.0

    def __call__(self, images: torch.Tensor) -> torch.Tensor:
        """``images (N, 3, H, W)`` in ``[0, 1]``, each camera jittered independently."""
        jitter = ColorJitter(self.brightness, self.contrast, self.saturation, self.hue)
        return torch.stack([jitter(img) for img in images])


class FrameFileError(FileNotFoundError):
    """A file a frame refers to is missing; the message names frame, sensor and path."""


class OpenLaneV2Dataset(Dataset):
    """Samples of OpenLane-V2 frames.

    Args:
        frames: ``{(split, segment_id, timestamp): frame}``.
        data_root: folder the frame paths are relative to.
        grid: the BEV grid of the targets (the BEV encoder's grid).
        preprocess: image pre-processing of the BEV encoder.
        cameras: cameras in encoder order (the seven AV2 ring cameras).
        use_lidar: load ``frame['lidar_path']``.
        representation: ``"centerline"`` or ``"lane_divider"``.
        augment: photometric augmentation, or ``None``.
        check_files: verify every referenced file exists on construction.
        mask_px, band_px: target mask thickness and offset / height band radius in pixels
            (:func:`topomask.raster.build_targets`; the paper's 4 and 4 at 0.5 m cells).
    """

    def __init__(self, frames: Mapping[Hashable, Mapping[str, Any]], data_root: str | os.PathLike[str], grid: BevGrid,
                 preprocess: ImagePreprocess, cameras: Sequence[str] = RING_CAMERAS, use_lidar: bool = False,
                 representation: str = "centerline", augment: PhotometricAugment | None = None,
                 check_files: bool = True, mask_px: int = MASK_THICKNESS_PX, band_px: float = FG_BAND_PX) -> None:
        if representation not in LINE_KEYS:
            raise ValueError(f"representation must be one of {sorted(LINE_KEYS)}, got {representation!r}")
        self.keys = sorted(frames)
        self.frames = frames
        self.data_root = Path(data_root)
        self.grid, self.preprocess, self.cameras = grid, preprocess, tuple(cameras)
        self.use_lidar, self.line_key, self.augment = use_lidar, LINE_KEYS[representation], augment
        self.mask_px, self.band_px = mask_px, band_px
        if check_files:
            for key in self.keys:
                self._paths(key)

    def __len__(self) -> int:
        return len(self.keys)

    def _paths(self, key: Hashable) -> tuple[dict[str, Path], Path | None]:
        frame = self.frames[key]
        sensors = frame.get("sensor") or {}
        images = {}
        for cam in self.cameras:
            rel = (sensors.get(cam) or {}).get("image_path")
            if rel is None:
                raise FrameFileError(f"frame {key}: camera {cam!r} has no image_path in frame['sensor']")
            path = self.data_root / rel
            if not path.is_file():
                raise FrameFileError(f"frame {key}: camera {cam!r} image {path} does not exist")
            images[cam] = path
        lidar = None
        if self.use_lidar:
            rel = frame.get("lidar_path")
            if rel is None:
                raise FrameFileError(f"frame {key}: sensor=camera_lidar but the frame has no lidar_path")
            lidar = self.data_root / rel
            if not lidar.is_file():
                raise FrameFileError(f"frame {key}: LiDAR sweep {lidar} does not exist")
        return images, lidar

    def targets(self, key: Hashable) -> LaneTargets:
        """Raster targets of frame ``key`` on the grid."""
        annotation = self.frames[key]["annotation"]
        lines = annotation.get(self.line_key)
        if lines is None:
            raise ValueError(f"frame {key}: annotation has no {self.line_key!r} entry")
        polylines = [np.asarray(line["points"], dtype=np.float64) for line in lines]
        n = len(polylines)
        topology = np.asarray(annotation.get("topology_lclc", np.zeros((n, n))), dtype=np.float32)
        if self.line_key != "lane_centerline" or topology.shape != (n, n):
            if self.line_key == "lane_centerline":
                raise ValueError(f"frame {key}: topology_lclc must be ({n}, {n}), got {topology.shape}")
            topology = np.zeros((n, n), dtype=np.float32)
        return LaneTargets.from_frame_targets(build_targets(polylines, self.grid, self.mask_px, self.band_px), topology)

    def __getitem__(self, index: int) -> dict[str, Any]:
        key = self.keys[index]
        frame = self.frames[key]
        image_paths, lidar_path = self._paths(key)
        images, intrinsics, extrinsics = [], [], []
        for cam in self.cameras:
            bgr = cv2.imread(str(image_paths[cam]), cv2.IMREAD_COLOR)
            if bgr is None:
                raise FrameFileError(f"frame {key}: camera {cam!r} image {image_paths[cam]} cannot be decoded")
            entry = frame["sensor"][cam]
            image, K = self.preprocess(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), np.asarray(entry["intrinsic"]["K"]), cam)
            cam_to_ego = np.eye(4)
            cam_to_ego[:3, :3] = np.asarray(entry["extrinsic"]["rotation"], dtype=np.float64)
            cam_to_ego[:3, 3] = np.asarray(entry["extrinsic"]["translation"], dtype=np.float64).reshape(3)
            images.append(image)
            intrinsics.append(K)
            extrinsics.append(cam_to_ego)
        stacked = torch.stack(images)
        if self.augment is not None:
            stacked = self.augment(stacked)
        sample = {
            "key": key,
            "images": stacked,
            "intrinsics": torch.as_tensor(np.stack(intrinsics), dtype=torch.float32),
            "cam_to_ego": torch.as_tensor(np.stack(extrinsics), dtype=torch.float32),
            "targets": self.targets(key),
        }
        if lidar_path is not None:
            sample["lidar"] = torch.from_numpy(read_lidar_sweep(lidar_path))
        return sample


def collate(samples: list[dict[str, Any]]) -> dict[str, Any]:
    """Batch samples: ``keys`` (list), ``images (B, N, 3, H, W)``, ``intrinsics (B, N, 3, 3)``,
    ``cam_to_ego (B, N, 4, 4)``, ``lidar`` (list of ``(P_b, 4)`` or ``None``), ``targets`` (list of LaneTargets)."""
    return {
        "keys": [s["key"] for s in samples],
        "images": torch.stack([s["images"] for s in samples]),
        "intrinsics": torch.stack([s["intrinsics"] for s in samples]),
        "cam_to_ego": torch.stack([s["cam_to_ego"] for s in samples]),
        "lidar": [s["lidar"] for s in samples] if "lidar" in samples[0] else None,
        "targets": [s["targets"] for s in samples],
    }


def _load_frames(source: str | os.PathLike[str] | Mapping, what: str) -> Mapping:
    if isinstance(source, Mapping):
        return source
    path = Path(source)
    if not path.is_file():
        raise FileNotFoundError(f"{what} frames: collection pickle {path} does not exist")
    return read_collection(path)


class OpenLaneV2DataModule(pl.LightningDataModule):
    """Train / validation / predict loaders over OpenLane-V2 collections.

    Args:
        train_frames, val_frames: collection pickles (``topomask.gt.formats.write_collection``) or dicts.
        data_root: folder the frame paths are relative to.
        grid, preprocess, cameras, use_lidar, representation: see :class:`OpenLaneV2Dataset`.
        batch_size, num_workers, pin_memory: DataLoader settings.
        augment: photometric augmentation of the training images, or ``None``.
        seed: seed of the training shuffle (workers are seeded by ``seed_everything(workers=True)``).
        mask_px, band_px: target mask thickness and offset / height band radius in pixels.
    """

    def __init__(self, train_frames: str | os.PathLike[str] | Mapping, val_frames: str | os.PathLike[str] | Mapping,
                 data_root: str | os.PathLike[str], grid: BevGrid, preprocess: ImagePreprocess,
                 cameras: Sequence[str] = RING_CAMERAS, use_lidar: bool = False, representation: str = "centerline",
                 batch_size: int = 8, num_workers: int = 0, pin_memory: bool = False,
                 augment: PhotometricAugment | None = None, seed: int = 0, mask_px: int = MASK_THICKNESS_PX,
                 band_px: float = FG_BAND_PX) -> None:
        super().__init__()
        self.sources = {"train": train_frames, "val": val_frames}
        self.kwargs = dict(data_root=data_root, grid=grid, preprocess=preprocess, cameras=cameras,
                           use_lidar=use_lidar, representation=representation, mask_px=mask_px, band_px=band_px)
        self.batch_size, self.num_workers, self.pin_memory = batch_size, num_workers, pin_memory
        self.augment, self.seed = augment, seed
        self.datasets: dict[str, OpenLaneV2Dataset] = {}

    def setup(self, stage: str | None = None) -> None:
        parts = ("train", "val") if stage in (None, "fit") else ("val",)
        for part in parts:
            if part not in self.datasets:
                frames = _load_frames(self.sources[part], part)
                self.datasets[part] = OpenLaneV2Dataset(frames, augment=self.augment if part == "train" else None,
                                                        **self.kwargs)

    def _loader(self, part: str, shuffle: bool) -> DataLoader:
        if part not in self.datasets:
            self.setup("fit" if part == "train" else "validate")
        generator = torch.Generator().manual_seed(self.seed) if shuffle else None
        return DataLoader(self.datasets[part], batch_size=self.batch_size, shuffle=shuffle,
                          num_workers=self.num_workers, pin_memory=self.pin_memory, collate_fn=collate,
                          generator=generator, persistent_workers=self.num_workers > 0)

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", shuffle=False)

    def predict_dataloader(self) -> DataLoader:
        return self._loader("val", shuffle=False)
