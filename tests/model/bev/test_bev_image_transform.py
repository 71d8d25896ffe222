"""Image pre-processing carries the intrinsics through the resize and the crop."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from bev_rigs import pinhole

from topomask.model.bev.image_transform import ImagePreprocess

AV2_FRONT_WH = (1550, 2048)
AV2_OTHER_WH = (2048, 1550)


def test_paper_preset_numbers() -> None:
    pre = ImagePreprocess.paper()
    assert (pre.scale, pre.crop_top_front, pre.crop_top_other, pre.out_width, pre.out_height) == (
        0.5, 178, 19, 1024, 736)
    assert ImagePreprocess.paper_scaled(1.0) == pre
    K = pinhole(1776.0, 775.0, 1024.0)
    front = pre.transform_intrinsics(K, "ring_front_center", *AV2_FRONT_WH)
    other = pre.transform_intrinsics(K, "ring_side_left", *AV2_OTHER_WH)
    assert np.allclose(front, [[888.0, 0, 387.5], [0, 888.0, 512.0 - 178.0], [0, 0, 1]])
    assert np.allclose(other, [[888.0, 0, 387.5], [0, 888.0, 512.0 - 19.0], [0, 0, 1]])


def test_synthetic_preset_scales_the_paper_crops() -> None:
    pre = ImagePreprocess.paper_scaled(source_factor=1 / 16, input_factor=1 / 16)
    assert (pre.scale, pre.crop_top_front, pre.crop_top_other, pre.out_width, pre.out_height) == (
        1.0, 22, 2, 128, 96)
    quarter = ImagePreprocess.paper_scaled(source_factor=1 / 4)  # 1/4-AV2 images to the paper's 0.5: upsample
    assert quarter.scale == 2.0 and quarter.crop_top_front == 178


@pytest.mark.parametrize("camera, size_wh", [("ring_front_center", AV2_FRONT_WH), ("ring_rear_left", AV2_OTHER_WH)])
def test_marker_lands_where_the_new_intrinsics_project(camera: str, size_wh: tuple[int, int]) -> None:
    """Project a 3D point with the source K, paint a blob there, pre-process the image: the blob's centroid in
    the output is where ``P @ K`` projects the point (to a fraction of a pixel)."""
    pre = ImagePreprocess.paper_scaled(source_factor=0.25)  # keeps the test image small: 388x512 / 512x388
    width, height = round(size_wh[0] * 0.25), round(size_wh[1] * 0.25)
    K = pinhole(440.0, width / 2 + 7.0, height / 2 - 5.0)
    point_cam = np.array([1.3, 0.9, 12.0])
    uvw = K @ point_cam
    u, v = uvw[:2] / uvw[2]
    image = np.zeros((height, width, 3), np.uint8)
    # the blob covers pixels whose centres (j + 0.5, i + 0.5) lie within 6 px of (u, v)
    jj, ii = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    image[(jj - u) ** 2 + (ii - v) ** 2 <= 36] = 255
    out, K_new = pre(image, K, camera)
    assert out.shape == (3, pre.out_height, pre.out_width) and out.dtype == torch.uint8
    weights = out[0].numpy().astype(np.float64)
    rows, cols = np.mgrid[: weights.shape[0], : weights.shape[1]]
    centroid = np.array([(weights * (cols + 0.5)).sum(), (weights * (rows + 0.5)).sum()]) / weights.sum()
    uvw_new = K_new @ point_cam
    assert np.allclose(centroid, uvw_new[:2] / uvw_new[2], atol=0.3)


def test_crop_window_and_padding() -> None:
    pre = ImagePreprocess.paper_scaled(source_factor=1 / 16, input_factor=1 / 16)
    rng = np.random.default_rng(0)
    front = rng.integers(0, 256, (128, 97, 3), dtype=np.uint8)  # portrait, 1/16 of AV2
    out, _ = pre(front, pinhole(100.0, 48.0, 64.0), "ring_front_center")
    pixels = out.numpy().transpose(1, 2, 0)
    assert pre.content_size("ring_front_center", 97, 128) == (97, 96)
    assert pre.content_size("ring_side_left", 128, 97) == (128, 95)
    assert np.array_equal(pixels[:, :97], front[22:22 + 96])
    assert not pixels[:, 97:].any()  # right padding to the common 128 px width
    other = rng.integers(0, 256, (97, 128, 3), dtype=np.uint8)
    out, _ = pre(other, pinhole(100.0, 64.0, 48.0), "ring_side_left")
    pixels = out.numpy().transpose(1, 2, 0)
    assert np.array_equal(pixels[:95], other[2:])
    assert not pixels[95:].any()  # bottom padding


def test_resize_matches_opencv() -> None:
    pre = ImagePreprocess(scale=0.5, crop_top_front=0, crop_top_other=0, out_width=64, out_height=64)
    image = np.random.default_rng(1).integers(0, 256, (128, 128, 3), dtype=np.uint8)
    out, K_new = pre(image, pinhole(50.0, 64.0, 64.0), "ring_side_left")
    expected = cv2.resize(image, (64, 64), interpolation=cv2.INTER_AREA)
    assert np.array_equal(out.numpy().transpose(1, 2, 0), expected)
    assert np.allclose(K_new, pinhole(25.0, 32.0, 32.0))


def test_bad_inputs_name_the_camera() -> None:
    pre = ImagePreprocess.paper()
    with pytest.raises(ValueError, match=r"ring_side_left.*3x3"):
        pre.transform_intrinsics(np.full((3, 3), np.nan), "ring_side_left", 2048, 1550)
    with pytest.raises(ValueError, match=r"ring_front_left.*RGB"):
        pre(np.zeros((10, 10), np.uint8), np.eye(3), "ring_front_left")
    with pytest.raises(ValueError, match="uint8"):
        pre(np.zeros((10, 10, 3), np.float32), np.eye(3), "ring_front_left")
    with pytest.raises(ValueError, match="multiple of 32"):
        ImagePreprocess(out_width=1000)
