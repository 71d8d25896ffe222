"""OpenLaneV2DataModule on frames written to disk: seven images, LiDAR, targets, seeding, the peers' photometric
augmentation, the global batch over processes, clear errors."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from tests.lit.builders import write_frames
from topomask.gt.formats import write_collection
from topomask.harness import stack
from topomask.harness.sweeps import compose_cell, composer
from topomask.lit.datamodule import (
    FrameFileError,
    OpenLaneV2DataModule,
    OpenLaneV2Dataset,
    collate,
    per_process_batch,
)
from topomask.lit.photometric import PhotometricAugment, augment_batch
from topomask.model.bev import IMAGE_PREPROCESS
from topomask.model.bev.presets import RING_CAMERAS, TINY_GRID


def datamodule(root, frames, **kwargs) -> OpenLaneV2DataModule:
    return OpenLaneV2DataModule(frames, frames, root, TINY_GRID, IMAGE_PREPROCESS["tiny"], **kwargs)


def test_batches_hold_seven_images_lidar_and_targets(tmp_path) -> None:
    frames = write_frames(tmp_path, 3)
    dm = datamodule(tmp_path, frames, use_lidar=True, batch_size=2)
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    assert batch["images"].shape == (2, 7, 3, 96, 128)
    assert batch["images"].dtype == torch.uint8 and "augment_draws" not in batch
    assert 0 <= int(batch["images"].min()) < int(batch["images"].max()) <= 255
    assert batch["intrinsics"].shape == (2, 7, 3, 3) and batch["cam_to_ego"].shape == (2, 7, 4, 4)
    assert len(batch["lidar"]) == 2 and batch["lidar"][0].shape == (400, 4)
    targets = batch["targets"][0]
    assert len(targets) == 3 and targets.masks.shape == (3, TINY_GRID.height, TINY_GRID.width)
    assert targets.topology.tolist() == [[0, 1, 1], [0, 0, 0], [0, 0, 0]]
    assert targets.masks.sum() > 0 and targets.fg.any()
    assert len(batch["keys"]) == 2 and batch["keys"][0][0] == "train"


def test_shuffle_order_is_seeded(tmp_path) -> None:
    frames = write_frames(tmp_path, 4, lidar=False)

    def order(seed: int) -> list:
        dm = datamodule(tmp_path, frames, batch_size=1, seed=seed)
        return [b["keys"][0] for b in dm.train_dataloader()]

    assert order(3) == order(3)
    assert sorted(order(3)) == sorted(frames)
    assert any(order(s) != order(3) for s in (4, 5, 6))


def test_missing_files_fail_at_setup_naming_frame_and_sensor(tmp_path) -> None:
    frames = write_frames(tmp_path, 2)
    key = sorted(frames)[1]
    (tmp_path / frames[key]["sensor"]["ring_side_left"]["image_path"]).unlink()
    with pytest.raises(FrameFileError, match=r"ring_side_left.*does not exist") as err:
        datamodule(tmp_path, frames).setup("fit")
    assert str(key) in str(err.value)
    frames2 = write_frames(tmp_path / "b", 1)
    only = next(iter(frames2))
    (tmp_path / "b" / frames2[only]["lidar_path"]).unlink()
    with pytest.raises(FrameFileError, match="LiDAR sweep"):
        datamodule(tmp_path / "b", frames2, use_lidar=True).setup("fit")
    datamodule(tmp_path / "b", frames2, use_lidar=False).setup("fit")  # camera-only runs do not need it
    with pytest.raises(FileNotFoundError, match="collection pickle"):
        OpenLaneV2DataModule(tmp_path / "nope.pkl", frames2, tmp_path, TINY_GRID, IMAGE_PREPROCESS["tiny"]).setup()


def test_cameras_follow_encoder_order(tmp_path) -> None:
    frames = write_frames(tmp_path, 1, lidar=False)
    ds = OpenLaneV2Dataset(frames, tmp_path, TINY_GRID, IMAGE_PREPROCESS["tiny"], cameras=RING_CAMERAS[::-1])
    fwd = OpenLaneV2Dataset(frames, tmp_path, TINY_GRID, IMAGE_PREPROCESS["tiny"])
    torch.testing.assert_close(ds[0]["cam_to_ego"], fwd[0]["cam_to_ego"].flip(0))


def test_setup_lists_each_folder_once_instead_of_a_stat_per_file(tmp_path, monkeypatch) -> None:
    """~190k files a rank on Subset A: one folder listing per segment's camera (and LiDAR) folder, no stat per
    file; a file that goes missing after setup fails on load, naming the frame and the path."""
    import os
    from pathlib import Path

    frames = write_frames(tmp_path, 4)
    files = {tmp_path / s[c]["image_path"] for s in (f["sensor"] for f in frames.values()) for c in s}
    files |= {tmp_path / f["lidar_path"] for f in frames.values()}
    folders = {f.parent for f in files}
    listed, stats = [], []
    real_scandir, real_is_file = os.scandir, Path.is_file
    monkeypatch.setattr(os, "scandir", lambda path: listed.append(Path(path)) or real_scandir(path))
    monkeypatch.setattr(Path, "is_file", lambda self: stats.append(self) or real_is_file(self))
    dataset = OpenLaneV2Dataset(frames, tmp_path, TINY_GRID, IMAGE_PREPROCESS["tiny"], use_lidar=True)
    assert sorted(listed) == sorted(folders) and len(folders) < len(files) and not stats
    key = dataset.keys[2]
    path = tmp_path / frames[key]["sensor"]["ring_rear_left"]["image_path"]
    path.unlink()
    with pytest.raises(FrameFileError, match=r"ring_rear_left.*does not exist or cannot be decoded") as err:
        dataset[2]
    assert str(key) in str(err.value) and str(path) in str(err.value)


def _epochs(dm: OpenLaneV2DataModule, epochs: int) -> list[dict]:
    """``{key: images}`` of every training sample, per epoch, as Lightning drives the sampler."""
    loader = dm.train_dataloader()
    seen = []
    for epoch in range(epochs):
        loader.sampler.set_epoch(epoch)
        seen.append({b["keys"][0]: augment_batch(b)["images"][0] for b in loader})
    return seen


def test_augmentation_is_seeded_by_epoch_and_sample_not_by_workers_or_history(tmp_path) -> None:
    frames = write_frames(tmp_path, 3, lidar=False)

    def run(workers: int, seed: int = 7) -> list[dict]:
        return _epochs(datamodule(tmp_path, frames, batch_size=1, num_workers=workers, seed=seed,
                                  augment=PhotometricAugment()), 2)

    serial, parallel = run(0), run(2)
    for a, b in zip(serial, parallel):
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    assert any(not torch.equal(serial[0][k], serial[1][k]) for k in frames)  # a new draw every epoch
    assert any(not torch.equal(serial[0][k], run(0, seed=8)[0][k]) for k in frames)
    resumed = datamodule(tmp_path, frames, batch_size=1, seed=7, augment=PhotometricAugment())
    loader = resumed.train_dataloader()
    loader.sampler.set_epoch(1)  # a fresh process resuming at epoch 1
    again = {b["keys"][0]: augment_batch(b)["images"][0] for b in loader}
    assert all(torch.equal(again[k], serial[1][k]) for k in frames)


def test_shuffle_order_depends_on_seed_and_epoch_only(tmp_path) -> None:
    frames = write_frames(tmp_path, 6, lidar=False)

    def orders(seed: int) -> list[list]:
        loader = datamodule(tmp_path, frames, batch_size=1, seed=seed).train_dataloader()
        out = []
        for epoch in (0, 1):
            loader.sampler.set_epoch(epoch)
            out.append([b["keys"][0] for b in loader])
        return out

    first = orders(3)
    assert first == orders(3) and first[0] != first[1]
    fresh = datamodule(tmp_path, frames, batch_size=1, seed=3).train_dataloader()
    fresh.sampler.set_epoch(1)
    assert [b["keys"][0] for b in fresh] == first[1]


def test_each_process_loads_its_share_of_the_global_batch(tmp_path) -> None:
    frames = write_frames(tmp_path, 8, lidar=False)
    shards = []
    for rank in range(4):
        dm = datamodule(tmp_path, frames, batch_size=8, seed=1)
        dm.trainer = SimpleNamespace(world_size=4, global_rank=rank)
        loader = dm.train_dataloader()
        assert loader.batch_size == dm.per_process_batch_size == 2
        shards.append([k for b in loader for k in b["keys"]])
    assert sorted(k for shard in shards for k in shard) == sorted(frames)
    assert datamodule(tmp_path, frames, batch_size=8).train_dataloader().batch_size == 8  # no trainer: 1 process
    dm = datamodule(tmp_path, frames, batch_size=8)
    dm.trainer = SimpleNamespace(world_size=3, global_rank=0)
    with pytest.raises(ValueError, match=r"data\.global_batch_size=8 does not divide over 3"):
        dm.train_dataloader()
    assert per_process_batch(8, 8) == 1 and per_process_batch(8, 1) == 8


def _stack_cfg(*overrides: str):
    with composer():
        return compose_cell(list(overrides)).cfg


def test_the_stack_datamodule_augments_training_images_by_default(tmp_path) -> None:
    """data=openlane_v2 on collected pickles of frames written to disk: the harness's own datamodule."""
    frames = write_frames(tmp_path, 2)
    for part in ("train", "val"):
        write_collection(tmp_path / f"data_dict_subset_A_{part}.pkl", frames)
    cfg = _stack_cfg("data=openlane_v2", f"data.root={tmp_path}", "data.image_preprocess=tiny")
    dm = stack.datamodule(cfg)
    dm.setup("fit")
    assert dm.batch_size == 8 and dm.augment == PhotometricAugment()
    train = dm.on_after_batch_transfer(collate([dm.datasets["train"][0]]), 0)["images"]
    val = dm.on_after_batch_transfer(collate([dm.datasets["val"][0]]), 0)["images"]
    assert train.dtype == torch.float32 and val.dtype == torch.uint8
    assert not torch.equal(train, val.float() / 255)
    off = stack.datamodule(_stack_cfg("data=openlane_v2", f"data.root={tmp_path}", "data.image_preprocess=tiny",
                                      "data.augment=none"))
    off.setup("fit")
    assert off.augment is None and torch.equal(off.datasets["train"][0]["images"], val[0])


def test_real_data_batches_carry_the_encoders_pooling_tables(tmp_path) -> None:
    """data=openlane_v2 (``data.pooling_tables: loader``): a worker builds each sample's table, equal to the one the
    model's encoder would build; the synthetic world leaves them to the encoder."""
    from topomask.harness.pipeline import builder

    frames = write_frames(tmp_path, 2)
    for part in ("train", "val"):
        write_collection(tmp_path / f"data_dict_subset_A_{part}.pkl", frames)
    cfg = _stack_cfg("data=openlane_v2", f"data.root={tmp_path}", "data.image_preprocess=tiny",
                     "data.global_batch_size=2", "data.num_workers=1")
    dm = stack.datamodule(cfg)
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    encoder = builder(cfg, "module")(cfg).bev_encoder
    image_hw = tuple(batch["images"].shape[-2:])
    feature_hw = (image_hw[0] // encoder.lift_stride, image_hw[1] // encoder.lift_stride)
    assert len(batch["pooling_tables"]) == 2
    for i, table in enumerate(batch["pooling_tables"]):
        expected = encoder.pooling_table(batch["intrinsics"][i], batch["cam_to_ego"][i], image_hw, feature_hw)
        assert all(torch.equal(getattr(table, k), getattr(expected, k)) for k in table._tensors())
    assert stack.loader_pooling_tables(_stack_cfg()) is None
    with pytest.raises(ValueError, match=r"data\.pooling_tables must be 'loader' or 'model'"):
        stack.loader_pooling_tables(_stack_cfg("data=openlane_v2", "data.root=/x", "data.pooling_tables=gpu"))


class _ThreadCounts(torch.utils.data.Dataset):
    """Each item: the OpenCV and torch thread counts of the process that loads it, after a threaded resize."""

    def __len__(self) -> int:
        return 2

    def __getitem__(self, index: int) -> tuple[int, int]:
        import cv2

        cv2.resize(np.zeros((1200, 1600, 3), np.uint8), (800, 600))
        return cv2.getNumThreads(), torch.get_num_threads()


def test_loader_workers_run_one_opencv_and_one_torch_thread(tmp_path) -> None:
    """Also after the parent has used OpenCV's thread pool (where setting it inside a forked worker deadlocks)."""
    import cv2

    from topomask.lit.datamodule import OneThreadWorkersLoader

    cv2.resize(np.zeros((1200, 1600, 3), np.uint8), (800, 600))
    frames = write_frames(tmp_path, 2)
    dm = datamodule(tmp_path, frames, batch_size=1, num_workers=1)
    dm.setup("fit")
    assert all(isinstance(loader, OneThreadWorkersLoader) for loader in (dm.train_dataloader(),
                                                                          dm.predict_dataloader()))
    default = cv2.getNumThreads()
    seen = list(OneThreadWorkersLoader(_ThreadCounts(), batch_size=None, num_workers=1))
    assert seen == [[1, 1], [1, 1]] and cv2.getNumThreads() == default  # the parent keeps its own
