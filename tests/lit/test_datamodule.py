"""OpenLaneV2DataModule on frames written to disk: seven images, LiDAR, targets, seeding, clear errors."""

from __future__ import annotations

import pytest
import torch

from tests.lit.builders import write_frames
from topomask.lit.datamodule import FrameFileError, OpenLaneV2DataModule, OpenLaneV2Dataset, PhotometricAugment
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
    assert batch["images"].dtype == torch.float32
    assert 0 <= float(batch["images"].min()) < float(batch["images"].max()) <= 1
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


def test_augmentation_only_on_training_images(tmp_path) -> None:
    frames = write_frames(tmp_path, 1, lidar=False)
    dm = datamodule(tmp_path, frames, batch_size=1, augment=PhotometricAugment(brightness=0.5, contrast=0.5))
    dm.setup("fit")
    train = dm.datasets["train"][0]["images"]
    val = dm.datasets["val"][0]["images"]
    plain = OpenLaneV2Dataset(frames, tmp_path, TINY_GRID, IMAGE_PREPROCESS["tiny"])[0]["images"]
    assert torch.equal(val, plain)
    assert not torch.equal(train, plain)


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


def test_worker_loading_is_reproducible_with_augmentation(tmp_path) -> None:
    frames = write_frames(tmp_path, 2, lidar=False)

    def epoch(workers: int) -> list[torch.Tensor]:
        dm = datamodule(tmp_path, frames, batch_size=1, num_workers=workers, seed=7,
                        augment=PhotometricAugment(brightness=0.4, saturation=0.4))
        return [b["images"] for b in dm.train_dataloader()]

    first, second = epoch(2), epoch(2)
    assert len(first) == 2 and all(torch.equal(a, b) for a, b in zip(first, second))
