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
from collections.abc import Callable, Hashable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import lightning.pytorch as pl
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, DistributedSampler

from topomask.av2 import read_lidar_sweep
from topomask.gt.formats import read_collection
from topomask.lit.photometric import PhotometricAugment, augment_batch, augment_rng
from topomask.model.bev import ImagePreprocess, PoolingTableBuilder, rig_digest
from topomask.model.bev.presets import RING_CAMERAS
from topomask.model.targets import LaneTargets
from topomask.model.te import TeImageTransform, TeTargets
from topomask.raster import BevGrid, build_targets
from topomask.raster.targets import FG_BAND_PX, MASK_THICKNESS_PX

LINE_KEYS = {"centerline": "lane_centerline", "lane_divider": "lane_divider"}


class EpochShuffleSampler(DistributedSampler):
    """Training sampler: ``torch.utils.data.DistributedSampler``'s per-epoch shuffle (seeded ``seed + epoch``,
    this process's ``rank`` of ``num_replicas`` shards), yielding ``(epoch, index)`` pairs so that the dataset
    seeds each sample's augmentation by (seed, epoch, index).

    Lightning calls ``set_epoch`` at every epoch start (also after a resume) and keeps a DistributedSampler
    under DDP instead of wrapping it, so the order and the augmentation depend on the epoch only, not on
    the process's history or on ``num_workers``. :meth:`start_at` makes the next pass begin part-way into
    the epoch's order (a resumed epoch, see :class:`ResumableDataLoader`); ``len`` stays the whole shard.
    """

    _start: int = 0

    def start_at(self, position: int) -> None:
        """Begin the next pass at ``position`` (samples of this process's shard, ``0 <= position <= len``),
        skipping the ones before it without loading them; later passes start at 0 again."""
        if not 0 <= position <= self.num_samples:
            raise ValueError(f"EpochShuffleSampler.start_at: position must be in [0, {self.num_samples}] "
                             f"(this process's samples per epoch), got {position}")
        self._start = position

    def __iter__(self) -> Iterator[tuple[int, int]]:
        epoch, start, self._start = self.epoch, self._start, 0
        order = list(super().__iter__())[start:]
        return ((epoch, int(index)) for index in order)


class OneThreadWorkersLoader(DataLoader):
    """DataLoader whose worker processes run one OpenCV thread each (torch already gives them one).

    OpenCV would otherwise run a pool as large as the machine in every worker: 8 ranks x 6 workers x 16-128
    threads on a GPU node, for JPEG decoding and resizing that one core per worker keeps up with. The setting is
    inherited: the workers are forked while the parent's OpenCV is set to one thread, which is restored right
    after. (``cv2.setNumThreads`` inside a forked worker deadlocks once the parent has used OpenCV's pool.)
    Numerically a no-op: the same operations, serially.
    """

    def _get_iterator(self) -> Any:
        if self.num_workers == 0:
            return super()._get_iterator()
        previous = cv2.getNumThreads()
        cv2.setNumThreads(1)
        try:
            return super()._get_iterator()
        finally:
            cv2.setNumThreads(previous)


class ResumableDataLoader(OneThreadWorkersLoader):
    """Training DataLoader that continues an epoch where a resumed run left it (exact mid-epoch resume).

    Lightning restores a training loader's position only if the loader implements ``state_dict`` /
    ``load_state_dict`` (its ``_Stateful`` protocol, the interface of torchdata's ``StatefulDataLoader``;
    otherwise it warns that a mid-epoch resume "can cause unreliable results" and replays the epoch from its
    first batch). Each pass begins at batch :meth:`start_batch` of the epoch: its sampler (an
    :class:`EpochShuffleSampler`) skips the samples of the batches before it, so the run sees the batches
    the uninterrupted run would have seen, without loading the skipped ones.

    The batch a pass begins at is ``resume_position()`` when it returns a number: the
    :class:`OpenLaneV2DataModule` passes the fit loop's count of the epoch's batches already run, which after
    a restore is the batch Lightning resumes at, also when the checkpoint was written by an exception inside a
    step (the interrupted batch is run again; a count of the batches yielded would skip it). Otherwise it is the
    ``batches`` count of a state given to :meth:`load_state_dict` (a whole epoch's count begins the next), else 0.
    ``generator`` should be given (the DataModule seeds one): without it, each pass draws its worker base seed
    from the global torch RNG, which a resumed run would draw at another step than the uninterrupted one.

    Args:
        resume_position: ``() -> int | None``, the batch of the current epoch to begin a pass at.
        *args, **kwargs: ``torch.utils.data.DataLoader``'s; ``sampler`` must be an :class:`EpochShuffleSampler`.
    """

    def __init__(self, *args: Any, resume_position: Callable[[], int | None] | None = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if not isinstance(self.sampler, EpochShuffleSampler):
            raise TypeError(f"ResumableDataLoader: sampler must be an EpochShuffleSampler (it skips the batches "
                            f"already run), got {type(self.sampler).__name__}")
        if self.batch_size is None:
            raise TypeError("ResumableDataLoader: batch_size must be given (a batch_sampler cannot skip batches)")
        self.resume_position = resume_position
        self._loaded: int | None = None
        self._served = 0

    def start_batch(self) -> int:
        """The batch of the current epoch the next pass begins at (see the class docstring); consumes a loaded
        state."""
        loaded, self._loaded = self._loaded, None
        position = self.resume_position() if self.resume_position is not None else None
        if position is None:
            position = loaded or 0
        if not 0 <= position < max(len(self), 1):
            raise ValueError(f"ResumableDataLoader: the epoch has {len(self)} batches, "
                             f"cannot begin at batch {position}")
        return position

    def __iter__(self) -> Iterator[Any]:
        """The batches of one pass from :meth:`start_batch` on, counted; the start is read at the first batch."""
        start = self.start_batch()
        self.sampler.start_at(start * int(self.batch_size))
        self._served = start
        for batch in super().__iter__():
            self._served += 1
            yield batch

    def state_dict(self) -> dict[str, int]:
        """``{"epoch": the sampler's epoch, "batches": batches of that epoch yielded so far}``."""
        return {"epoch": int(self.sampler.epoch), "batches": self._served}

    def load_state_dict(self, state_dict: Mapping[str, int]) -> None:
        """Begin the next pass at batch ``state_dict["batches"]`` of epoch ``state_dict["epoch"]`` (unless
        ``resume_position`` says otherwise); a whole epoch's count begins the next epoch."""
        missing = {"epoch", "batches"} - set(state_dict)
        if missing:
            raise ValueError(f"ResumableDataLoader.load_state_dict: the state lacks {sorted(missing)}, "
                             f"got {dict(state_dict)}")
        epoch, batches = int(state_dict["epoch"]), int(state_dict["batches"])
        if batches >= len(self):
            epoch, batches = epoch + 1, 0
        self.sampler.set_epoch(epoch)
        self._loaded = batches


def fit_loop_position(trainer: pl.Trainer | None) -> int | None:
    """Batches of the current epoch ``trainer``'s fit loop has run (Lightning's ``batch_progress.current.ready``:
    0 at an epoch start, after a restore the batch it resumes at), or ``None`` when it is not training (or is a
    stand-in without a fit loop)."""
    if trainer is None or not getattr(trainer, "training", False):
        return None
    return int(trainer.fit_loop.epoch_loop.batch_progress.current.ready)


def per_process_batch(global_batch_size: int, processes: int) -> int:
    """The batch each of ``processes`` training processes loads so that together they step on
    ``global_batch_size`` samples (the paper's batch 8, whatever the number of GPUs)."""
    if global_batch_size < 1 or processes < 1:
        raise ValueError(f"data.global_batch_size and the process count must be >= 1, "
                         f"got {global_batch_size} and {processes}")
    if global_batch_size % processes:
        raise ValueError(f"data.global_batch_size={global_batch_size} does not divide over {processes} training "
                         f"processes (trainer.devices x trainer.num_nodes); choose a multiple of {processes}")
    return global_batch_size // processes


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
        augment_seed: run seed of the augmentation (:func:`augment_rng` with the epoch and the sample index).
        check_files: verify every referenced file exists on construction.
        mask_px, band_px: target mask thickness and offset / height band radius in pixels
            (:func:`topomask.raster.build_targets`; the paper's 4 and 4 at 0.5 m cells).
        traffic_elements: also load the traffic-element branch's input and targets (``te.enabled``): the
            sample gains ``te_image`` (the front camera whole, :class:`topomask.model.te.TeImageTransform` at the
            pre-processing's scale; with ``augment``, distorted exactly as the lane branch's front image, inside
            its content window), ``te_size`` ``(width, height)`` of the original front image
            in pixels and ``te_targets`` (:meth:`TeTargets.from_annotation`; a frame without traffic elements has
            empty ones). Off, samples are exactly the lane-only ones.
        pooling_tables: the BEV encoder's :class:`~topomask.model.bev.PoolingTableBuilder`: each sample gains its
            ``pooling_table``, built here (in the worker) from its network-input calibration; ``None``: the encoder
            builds and caches them.
    """

    def __init__(self, frames: Mapping[Hashable, Mapping[str, Any]], data_root: str | os.PathLike[str], grid: BevGrid,
                 preprocess: ImagePreprocess, cameras: Sequence[str] = RING_CAMERAS, use_lidar: bool = False,
                 representation: str = "centerline", augment: PhotometricAugment | None = None,
                 augment_seed: int = 0, check_files: bool = True, mask_px: int = MASK_THICKNESS_PX,
                 band_px: float = FG_BAND_PX, traffic_elements: bool = False,
                 pooling_tables: PoolingTableBuilder | None = None) -> None:
        if representation not in LINE_KEYS:
            raise ValueError(f"representation must be one of {sorted(LINE_KEYS)}, got {representation!r}")
        self.keys = sorted(frames)
        self.frames = frames
        self.data_root = Path(data_root)
        self.grid, self.preprocess, self.cameras = grid, preprocess, tuple(cameras)
        self.use_lidar, self.line_key = use_lidar, LINE_KEYS[representation]
        self.augment, self.augment_seed = augment, augment_seed
        self.mask_px, self.band_px = mask_px, band_px
        self.te_transform = TeImageTransform(preprocess.scale) if traffic_elements else None
        self.pooling_tables = pooling_tables
        if traffic_elements and (preprocess.front_camera not in self.cameras or representation != "centerline"):
            raise ValueError(f"traffic_elements=True needs the front camera {preprocess.front_camera!r} among the "
                             f"cameras {list(self.cameras)} and representation='centerline' (lane-TE topology is "
                             f"defined on centerlines), got representation={representation!r}")
        self._listings: dict[Path, frozenset[str]] = {}
        if check_files:
            for key in self.keys:
                self._paths(key, check=True)
        self._listings = {}

    def __len__(self) -> int:
        return len(self.keys)

    def _paths(self, key: Hashable, check: bool = False) -> tuple[dict[str, Path], Path | None]:
        """Frame ``key``'s image paths (by camera) and LiDAR sweep path (``None`` without LiDAR); ``check``: each
        must be listed in its folder (:meth:`_listed`), else :class:`FrameFileError` names the frame, the sensor
        and the path."""
        frame = self.frames[key]
        sensors = frame.get("sensor") or {}
        images = {}
        for cam in self.cameras:
            rel = (sensors.get(cam) or {}).get("image_path")
            if rel is None:
                raise FrameFileError(f"frame {key}: camera {cam!r} has no image_path in frame['sensor']")
            path = self.data_root / rel
            if check and not self._listed(path):
                raise FrameFileError(f"frame {key}: camera {cam!r} image {path} does not exist")
            images[cam] = path
        lidar = None
        if self.use_lidar:
            rel = frame.get("lidar_path")
            if rel is None:
                raise FrameFileError(f"frame {key}: sensor=camera_lidar but the frame has no lidar_path")
            lidar = self.data_root / rel
            if check and not self._listed(lidar):
                raise FrameFileError(f"frame {key}: LiDAR sweep {lidar} does not exist")
        return images, lidar

    def _listed(self, path: Path) -> bool:
        """Whether ``path`` is a file of its folder, from one listing per folder (a segment's camera or LiDAR
        folder): setting up Subset A's ~190k files per rank costs a few thousand folder reads, not a ``stat`` per
        file (which a cluster file system serves one round trip at a time)."""
        folder = path.parent
        if folder not in self._listings:
            try:
                with os.scandir(folder) as entries:
                    self._listings[folder] = frozenset(e.name for e in entries if e.is_file())
            except (FileNotFoundError, NotADirectoryError):
                self._listings[folder] = frozenset()
        return path.name in self._listings[folder]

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

    def __getitem__(self, item: int | tuple[int, int]) -> dict[str, Any]:
        """Sample ``item``: an index, or ``(epoch, index)`` from :class:`EpochShuffleSampler` (the epoch seeds
        the augmentation; a bare index is epoch 0).

        Images stay ``uint8`` (a quarter of float32's bytes through the loader's shared memory and the copy to the
        device). With ``augment`` the sample carries its draws instead of distorted images: ``augment_draws``
        ``(N, 8)`` (:meth:`PhotometricAugment.draws`, one row per camera) and ``image_windows`` (each camera's
        ``(height, width)`` content window), with traffic elements also ``te_augment_draw`` (the front camera's
        row: the TE image gets the lane branch's front-image distortion) and ``te_window``;
        :func:`~topomask.lit.photometric.augment_batch` applies them on the batch's device."""
        epoch, index = item if isinstance(item, tuple) else (0, item)
        key = self.keys[index]
        frame = self.frames[key]
        image_paths, lidar_path = self._paths(key)
        images, intrinsics, extrinsics, windows = [], [], [], []
        for cam in self.cameras:
            bgr = cv2.imread(str(image_paths[cam]), cv2.IMREAD_COLOR)
            if bgr is None:
                raise FrameFileError(f"frame {key}: camera {cam!r} image {image_paths[cam]} does not exist or "
                                     f"cannot be decoded")
            entry = frame["sensor"][cam]
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            image, K = self.preprocess(rgb, np.asarray(entry["intrinsic"]["K"]), cam)
            cam_to_ego = np.eye(4)
            cam_to_ego[:3, :3] = np.asarray(entry["extrinsic"]["rotation"], dtype=np.float64)
            cam_to_ego[:3, 3] = np.asarray(entry["extrinsic"]["translation"], dtype=np.float64).reshape(3)
            width, height = self.preprocess.content_size(cam, bgr.shape[1], bgr.shape[0])
            if self.te_transform is not None and cam == self.preprocess.front_camera:
                te_image = self.te_transform(rgb)
                te_size = (bgr.shape[1], bgr.shape[0])
            windows.append((height, width))
            images.append(image)
            intrinsics.append(K)
            extrinsics.append(cam_to_ego)
        stacked = torch.stack(images)
        sample = {
            "key": key,
            "images": stacked,
            "intrinsics": torch.as_tensor(np.stack(intrinsics), dtype=torch.float32),
            "cam_to_ego": torch.as_tensor(np.stack(extrinsics), dtype=torch.float32),
            "targets": self.targets(key) if "annotation" in frame else None,
        }
        if self.augment is not None:
            draws = torch.from_numpy(self.augment.draws(len(self.cameras),
                                                        augment_rng(self.augment_seed, epoch, index)))
            sample["augment_draws"], sample["image_windows"] = draws, tuple(windows)
        if self.pooling_tables is not None:
            sample["pooling_table"] = self.pooling_tables(sample["intrinsics"], sample["cam_to_ego"],
                                                          tuple(stacked.shape[-2:]))
        if lidar_path is not None:
            sample["lidar"] = torch.from_numpy(read_lidar_sweep(lidar_path))
        if self.te_transform is not None:
            sample["te_image"], sample["te_size"] = te_image, torch.tensor(te_size, dtype=torch.int64)
            if self.augment is not None:
                width, height = self.te_transform.resized_size(*te_size)
                sample["te_augment_draw"] = sample["augment_draws"][self.cameras.index(self.preprocess.front_camera)]
                sample["te_window"] = (height, width)
            lanes = sample["targets"]
            sample["te_targets"] = None if lanes is None else TeTargets.from_annotation(
                frame["annotation"], len(lanes), te_size[0], te_size[1], str(key))
        return sample


def collate(samples: list[dict[str, Any]]) -> dict[str, Any]:
    """Batch samples: ``keys`` (list), ``images (B, N, 3, H, W)`` uint8, ``intrinsics (B, N, 3, 3)``,
    ``cam_to_ego (B, N, 4, 4)``, ``lidar`` (list of ``(P_b, 4)`` or ``None``), ``targets`` (list of LaneTargets;
    ``None`` for a frame without annotation, e.g. the public test split, which only the predict loader reads); with
    traffic elements also ``te_images (B, 3, H', W')`` uint8, ``te_sizes (B, 2)`` and ``te_targets`` (list of
    TeTargets or ``None``); with loader-built pooling tables ``pooling_tables`` (list of
    :class:`~topomask.model.bev.PoolingTable`), otherwise ``rigs`` (the samples' rig digests for the BEV encoder's
    pooling-table cache, computed here on the host: :func:`topomask.model.bev.voxel_pool.rig_digest`). Augmented
    samples add ``augment_draws (B, N, 8)`` and ``image_windows`` (list), with traffic elements
    ``te_augment_draws (B, 8)`` and ``te_windows`` (list), for :func:`~topomask.lit.photometric.augment_batch`."""
    batch = {
        "keys": [s["key"] for s in samples],
        "images": torch.stack([s["images"] for s in samples]),
        "intrinsics": torch.stack([s["intrinsics"] for s in samples]),
        "cam_to_ego": torch.stack([s["cam_to_ego"] for s in samples]),
        "lidar": [s["lidar"] for s in samples] if "lidar" in samples[0] else None,
        "targets": [s["targets"] for s in samples],
    }
    if "augment_draws" in samples[0]:
        batch.update(augment_draws=torch.stack([s["augment_draws"] for s in samples]),
                     image_windows=[s["image_windows"] for s in samples])
    if "pooling_table" in samples[0]:
        batch["pooling_tables"] = [s["pooling_table"] for s in samples]
    else:  # the encoder's cache looks the tables up by these
        batch["rigs"] = [rig_digest(s["intrinsics"], s["cam_to_ego"]) for s in samples]
    if "te_image" in samples[0]:
        batch.update(te_images=torch.stack([s["te_image"] for s in samples]),
                     te_sizes=torch.stack([s["te_size"] for s in samples]),
                     te_targets=[s["te_targets"] for s in samples])
        if "te_augment_draw" in samples[0]:
            batch.update(te_augment_draws=torch.stack([s["te_augment_draw"] for s in samples]),
                         te_windows=[s["te_window"] for s in samples])
    return batch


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
        batch_size: the global training batch, all processes together (the paper's 8); each of the trainer's
            ``world_size`` processes loads ``batch_size / world_size`` (:func:`per_process_batch`), 1 process
            when no trainer is attached. Validation / prediction loaders use the same per-process batch.
        num_workers, pin_memory: DataLoader settings.
        augment: photometric augmentation of the training images, or ``None``.
        seed: seed of the training shuffle and of the augmentation (per epoch and sample, independent of
            ``num_workers``; see :class:`EpochShuffleSampler`), and of the loaders' worker-seed generators.
            The training loader resumes mid-epoch at the batch the fit loop resumes at (:class:`ResumableDataLoader`).
        mask_px, band_px: target mask thickness and offset / height band radius in pixels.
        traffic_elements: load the TE branch's inputs and targets (see :class:`OpenLaneV2Dataset`).
        pooling_tables: build each sample's pooling table in the loader (see :class:`OpenLaneV2Dataset`).
    """

    def __init__(self, train_frames: str | os.PathLike[str] | Mapping, val_frames: str | os.PathLike[str] | Mapping,
                 data_root: str | os.PathLike[str], grid: BevGrid, preprocess: ImagePreprocess,
                 cameras: Sequence[str] = RING_CAMERAS, use_lidar: bool = False, representation: str = "centerline",
                 batch_size: int = 8, num_workers: int = 0, pin_memory: bool = False,
                 augment: PhotometricAugment | None = None, seed: int = 0, mask_px: int = MASK_THICKNESS_PX,
                 band_px: float = FG_BAND_PX, traffic_elements: bool = False,
                 pooling_tables: PoolingTableBuilder | None = None) -> None:
        super().__init__()
        self.sources = {"train": train_frames, "val": val_frames}
        self.kwargs = dict(data_root=data_root, grid=grid, preprocess=preprocess, cameras=cameras,
                           use_lidar=use_lidar, representation=representation, mask_px=mask_px, band_px=band_px,
                           traffic_elements=traffic_elements, pooling_tables=pooling_tables)
        self.batch_size, self.num_workers, self.pin_memory = batch_size, num_workers, pin_memory
        self.augment, self.seed = augment, seed
        self.datasets: dict[str, OpenLaneV2Dataset] = {}

    def setup(self, stage: str | None = None) -> None:
        parts = ("train", "val") if stage in (None, "fit") else ("val",)
        for part in parts:
            if part not in self.datasets:
                frames = _load_frames(self.sources[part], part)
                augment = self.augment if part == "train" else None
                self.datasets[part] = OpenLaneV2Dataset(frames, augment=augment, augment_seed=self.seed,
                                                        **self.kwargs)

    def _processes(self) -> tuple[int, int]:
        """``(world_size, global_rank)`` of the attached trainer, ``(1, 0)`` without one."""
        trainer = getattr(self, "trainer", None)
        return (1, 0) if trainer is None else (int(trainer.world_size), int(trainer.global_rank))

    @property
    def per_process_batch_size(self) -> int:
        """The batch one training process loads: ``batch_size / world_size``."""
        return per_process_batch(self.batch_size, self._processes()[0])

    def fit_position(self) -> int | None:
        """:func:`fit_loop_position` of the attached trainer."""
        return fit_loop_position(self.trainer)

    def _loader(self, part: str, shuffle: bool) -> DataLoader:
        """``part``'s loader: the training one (``shuffle``) resumable mid-epoch (:class:`ResumableDataLoader`).
        Every loader draws its worker seeds from a generator of its own, seeded ``seed``, never from the global
        torch RNG (whose state a resumed run restores and must not see drawn at another step)."""
        if part not in self.datasets:
            self.setup("fit" if part == "train" else "validate")
        dataset = self.datasets[part]
        kwargs: dict[str, Any] = dict(batch_size=self.per_process_batch_size, num_workers=self.num_workers,
                                      pin_memory=self.pin_memory, collate_fn=collate,
                                      persistent_workers=self.num_workers > 0,
                                      generator=torch.Generator().manual_seed(self.seed))
        if not shuffle:
            return OneThreadWorkersLoader(dataset, **kwargs)
        world, rank = self._processes()
        sampler = EpochShuffleSampler(dataset, num_replicas=world, rank=rank, shuffle=True, seed=self.seed)
        return ResumableDataLoader(dataset, sampler=sampler, resume_position=self.fit_position, **kwargs)

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", shuffle=False)

    def predict_dataloader(self) -> DataLoader:
        return self._loader("val", shuffle=False)

    def on_after_batch_transfer(self, batch: Any, dataloader_idx: int) -> Any:
        """The training batch's photometric augmentation, on the device the batch has just reached
        (:func:`~topomask.lit.photometric.augment_batch`); other batches pass as they are."""
        return augment_batch(batch)
