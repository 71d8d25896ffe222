"""The photometric augmentation drawn in the workers and applied on the batch's device: bit-identical to the
peers' distortion run in the worker on CPU, the tensor path within float32 rounding of it, padding untouched, the
peer ranges, and uint8 transport through the loader."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tests.lit.builders import write_frames
from topomask.lit.datamodule import OpenLaneV2DataModule, OpenLaneV2Dataset, collate
from topomask.lit.host_syncs import HostSyncCounter
from topomask.lit.photometric import (
    PhotometricAugment,
    augment_batch,
    augment_from_name,
    augment_rng,
    distort_numpy,
    distort_torch,
    hsv_to_rgb,
    rgb_to_hsv,
)
from topomask.model.bev import IMAGE_PREPROCESS
from topomask.model.bev.image_transform import to_unit_float
from topomask.model.bev.presets import RING_CAMERAS, TINY_GRID

PRE = IMAGE_PREPROCESS["tiny"]
FRONT = RING_CAMERAS.index("ring_front_center")


def peers_distort(image: np.ndarray, rng: np.random.Generator, aug: PhotometricAugment) -> np.ndarray:
    """The peers' ``PhotoMetricDistortionMultiViewImage`` as the workers ran it before the draws were split from the
    pixels: each coin and value drawn in turn between the operations."""
    img = image.astype(np.float32, copy=True)
    if rng.integers(2):
        img += np.float32(rng.uniform(-aug.brightness_delta, aug.brightness_delta))
    contrast_first = bool(rng.integers(2))
    if contrast_first and rng.integers(2):
        img *= np.float32(rng.uniform(*aug.contrast_range))
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
    if rng.integers(2):
        hsv[..., 1] *= np.float32(rng.uniform(*aug.saturation_range))
    if rng.integers(2):
        hsv[..., 0] = np.mod(hsv[..., 0] + np.float32(rng.uniform(-aug.hue_deg, aug.hue_deg)), 360.0)
    img = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    if not contrast_first and rng.integers(2):
        img *= np.float32(rng.uniform(*aug.contrast_range))
    if rng.integers(2):
        img = img[..., rng.permutation(3)]
    return np.ascontiguousarray(img)


def augmented(dataset: OpenLaneV2Dataset, item) -> dict:
    """Sample ``item`` as the training step sees it: collated, then distorted where the batch lands (CPU here)."""
    return augment_batch(collate([dataset[item]]))


def test_draws_then_apply_on_cpu_equals_the_peers_distortion_in_the_worker_bit_for_bit(tmp_path) -> None:
    frames = write_frames(tmp_path, 2, lidar=False)
    aug = PhotometricAugment()
    train = OpenLaneV2Dataset(frames, tmp_path, TINY_GRID, PRE, augment=aug, augment_seed=5)
    for epoch, index in ((0, 0), (0, 1), (3, 1), (7, 0)):
        sample = train[(epoch, index)]
        assert sample["images"].dtype == torch.uint8 and sample["augment_draws"].shape == (7, 8)
        got = augment_batch(collate([sample]))["images"][0]
        rng = augment_rng(5, epoch, index)
        expected = sample["images"].float() / 255.0
        for cam, (height, width) in enumerate(sample["image_windows"]):
            content = expected[cam, :, :height, :width].permute(1, 2, 0).numpy()
            expected[cam, :, :height, :width] = torch.from_numpy(peers_distort(content, rng, aug)).permute(2, 0, 1)
        assert got.dtype == torch.float32 and torch.equal(got, expected)


def test_tensor_path_matches_opencv_within_float32_rounding() -> None:
    rng = np.random.default_rng(0)
    image = torch.from_numpy(rng.integers(0, 256, (3, 48, 64), dtype=np.uint8)).float() / 255.0
    aug = PhotometricAugment()
    worst = 0.0
    for seed in range(100):
        draw = aug.draw(np.random.default_rng(seed))
        ours = distort_torch(image, torch.from_numpy(draw)).permute(1, 2, 0).numpy()
        opencv = distort_numpy(image.permute(1, 2, 0).numpy(), draw)
        worst = max(worst, float(np.abs(ours - opencv).max()))
    assert worst <= 1e-5


@settings(max_examples=60, deadline=None)
@given(arrays(np.float32, (4, 5, 3), elements=st.floats(-0.25, 1.5, width=32, allow_subnormal=False)))
def test_hsv_round_trip_matches_opencv_on_any_float_image(rgb: np.ndarray) -> None:
    """Brightness and contrast leave values outside [0, 1] (unclipped, like the peers): OpenCV's float formulas."""
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    ours = rgb_to_hsv(torch.from_numpy(rgb).permute(2, 0, 1)).permute(1, 2, 0).numpy()
    np.testing.assert_allclose(ours, hsv, rtol=1e-5, atol=1e-4)  # hue in degrees: 1e-4 of 360
    back = hsv_to_rgb(torch.from_numpy(hsv).permute(2, 0, 1)).permute(1, 2, 0).numpy()
    np.testing.assert_allclose(back, cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB), rtol=1e-5, atol=1e-5)


def test_tensor_path_reads_nothing_back_to_the_host() -> None:
    image = torch.rand(3, 16, 24)
    draw = torch.from_numpy(PhotometricAugment().draw(np.random.default_rng(1)))
    distort_torch(image, draw)  # the sector table's one copy to this device
    with HostSyncCounter() as counter:
        distort_torch(image, draw)
    assert counter.total_calls == 0 and counter.total_ops == 0, counter.summary()


def test_only_training_samples_carry_draws_and_images_travel_as_uint8(tmp_path) -> None:
    frames = write_frames(tmp_path, 1, lidar=False)
    dm = OpenLaneV2DataModule(frames, frames, tmp_path, TINY_GRID, PRE, batch_size=1, augment=PhotometricAugment())
    dm.setup("fit")
    train, val = collate([dm.datasets["train"][0]]), collate([dm.datasets["val"][0]])
    assert train["images"].dtype == val["images"].dtype == torch.uint8
    assert torch.equal(train["images"], val["images"])  # the distortion waits for the device
    assert "augment_draws" not in val and dm.on_after_batch_transfer(val, 0)["images"] is val["images"]
    distorted = dm.on_after_batch_transfer(train, 0)["images"]
    assert distorted.dtype == torch.float32 and not torch.equal(distorted, to_unit_float(val["images"]))


def test_distortion_leaves_padding_and_stays_within_the_peer_ranges(tmp_path) -> None:
    frames = write_frames(tmp_path, 1, lidar=False)
    brightness_only = PhotometricAugment(contrast_range=(1.0, 1.0), saturation_range=(1.0, 1.0), hue_deg=0.0)
    train = OpenLaneV2Dataset(frames, tmp_path, TINY_GRID, PRE, augment=brightness_only)
    plain = to_unit_float(train[0]["images"])
    width, height = PRE.content_size("ring_front_center", 97, 128)
    assert width < plain.shape[-1]  # the portrait front camera is padded on the right
    # pixels that stay >= 0 under any shift (like the peers, negative values are not clipped before HSV)
    bright = plain[FRONT, :, :height, :width].min(0).values > 32 / 255
    shifts = []
    for epoch in range(20):
        out = augmented(train, (epoch, 0))["images"][0]
        assert torch.equal(out[FRONT, :, :, width:], plain[FRONT, :, :, width:])
        before = plain[FRONT, :, :height, :width]
        delta = (out[FRONT, :, :height, :width].sort(0).values - before.sort(0).values)[:, bright]
        torch.testing.assert_close(delta, torch.full_like(delta, float(delta.mean())), atol=1e-5, rtol=0)
        shifts.append(float(delta.mean()))
    assert max(abs(s) for s in shifts) <= 32 / 255 + 1e-6
    assert sum(s == 0 for s in shifts) < len(shifts) and any(abs(s) < 1e-7 for s in shifts)  # p = 1/2


def test_identity_ranges_only_permute_channels(tmp_path) -> None:
    frames = write_frames(tmp_path, 1, lidar=False)
    identity = PhotometricAugment(brightness_delta=0.0, contrast_range=(1.0, 1.0), saturation_range=(1.0, 1.0),
                                  hue_deg=0.0)
    train = OpenLaneV2Dataset(frames, tmp_path, TINY_GRID, PRE, augment=identity)
    plain = to_unit_float(train[0]["images"])
    out = augmented(train, 0)["images"][0]
    torch.testing.assert_close(out.sort(1).values, plain.sort(1).values, atol=1e-5, rtol=0)
    with pytest.raises(ValueError, match="contrast_range"):
        PhotometricAugment(contrast_range=(1.5, 0.5))
    with pytest.raises(ValueError, match=r"data\.augment must be one of"):
        augment_from_name("colour")
    assert augment_from_name("none") is None and augment_from_name("photometric") == PhotometricAugment()
