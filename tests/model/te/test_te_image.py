"""TE box frames: original front-image pixels <-> normalised boxes, and the TE input image."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from topomask.model.bev import IMAGE_PREPROCESS
from topomask.model.te import TeImageTransform, boxes_from_pixels, boxes_to_pixels


def test_pixel_box_round_trip_is_exact_for_av2_and_tiny_front_images() -> None:
    rng = np.random.default_rng(0)
    for width, height in ((1550, 2048), (97, 128)):
        low = rng.uniform(0, [width - 10, height - 10], size=(50, 2))
        points = np.stack([low, low + rng.uniform(1, 10, size=(50, 2))], axis=1)
        boxes = boxes_from_pixels(points, width, height)
        assert boxes.shape == (50, 4) and np.all((boxes[:, :2] > 0) & (boxes[:, :2] < 1))
        np.testing.assert_allclose(boxes_to_pixels(boxes, width, height), points, rtol=0, atol=1e-9)


def test_normalised_box_is_the_box_on_the_resized_image_over_its_size() -> None:
    """The resize is a pure per-axis scale, so the normalised box is the same in the original and the resized
    image: a box drawn on the original lands on the same normalised place of the network input."""
    transform = TeImageTransform(IMAGE_PREPROCESS["paper"].scale)
    width, height = 1550, 2048
    new_w, new_h = transform.resized_size(width, height)
    assert (new_w, new_h) == (775, 1024) and transform.canvas_size(width, height) == (800, 1024)
    points = np.array([[[310.0, 204.8], [465.0, 409.6]]])
    boxes = boxes_from_pixels(points, width, height)
    np.testing.assert_allclose(boxes[0], [0.25, 0.15, 0.1, 0.1])
    image = np.zeros((height, width, 3), dtype=np.uint8)
    image[205:410, 310:465] = 255
    tensor = transform(image).numpy()[0] / 255.0
    cx, cy, w, h = boxes[0]
    rows = np.flatnonzero(tensor[:, :new_w].max(1) > 0.5)
    cols = np.flatnonzero(tensor.max(0) > 0.5)
    assert rows.min() == pytest.approx((cy - h / 2) * new_h, abs=1) and rows.max() + 1 == pytest.approx(
        (cy + h / 2) * new_h, abs=1)
    assert cols.min() == pytest.approx((cx - w / 2) * new_w, abs=1) and cols.max() + 1 == pytest.approx(
        (cx + w / 2) * new_w, abs=1)
    assert tensor[:, new_w:].max() == 0.0  # right padding


def test_te_input_of_the_tiny_front_image_is_uncropped_and_padded_to_32() -> None:
    transform = TeImageTransform(IMAGE_PREPROCESS["tiny"].scale)
    image = np.full((128, 97, 3), 200, dtype=np.uint8)
    out = transform(image)
    assert tuple(out.shape) == (3, 128, 128) and out.dtype == torch.uint8  # the loader ships uint8
    assert int(out[:, :, :97].min()) == 200 and int(out[:, :, 97:].max()) == 0


def test_te_input_rejects_non_rgb_uint8() -> None:
    with pytest.raises(ValueError, match="uint8 RGB"):
        TeImageTransform(1.0)(np.zeros((8, 8), dtype=np.uint8))
