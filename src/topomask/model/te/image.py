"""The TE branch's input image and the pixel frames of its boxes.

The detector sees the front camera (``ring_front_center``) whole, as TopoNet's TE head does (OpenLane-V2
``ResizeFrontView`` / ``CustomPadMultiViewImage(size_divisor=32)``): resized by the BEV pre-processing's
``scale`` (:class:`topomask.model.bev.ImagePreprocess`), **not** top-cropped (traffic lights sit at the top of the
image, which the lane branch's crop removes), zero-padded right / bottom to multiples of 32 px.

Box frames:

* *original pixels*: the front image as written (OpenLane-V2 ``points`` ``[[x1, y1], [x2, y2]]``, x right,
  y down, pixel-edge coordinates);
* *normalised*: ``(cx, cy, w, h)`` in ``[0, 1]`` of the resized image's content (DETR normalises by the unpadded
  image size). The resize is a pure scale per axis, so this equals the original pixels divided by the original
  ``(width, height)``; padding adds nothing on the top / left, so no offset enters.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch
from torch import Tensor

SIZE_DIVISOR = 32


def boxes_from_pixels(points: np.ndarray, width: int, height: int) -> np.ndarray:
    """Original-pixel boxes -> normalised ``(cx, cy, w, h)``.

    Args:
        points: ``(T, 2, 2)`` ``[[x1, y1], [x2, y2]]`` in the original front image's pixels.
        width, height: the original front image's size in pixels.

    Returns:
        ``(T, 4)`` float64.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2, 2)
    size = np.array([width, height], dtype=np.float64)
    low, high = points[:, 0] / size, points[:, 1] / size
    return np.concatenate([(low + high) / 2, high - low], axis=1)


def boxes_to_pixels(boxes: np.ndarray, width: int, height: int) -> np.ndarray:
    """Normalised ``(cx, cy, w, h)`` ``(T, 4)`` -> original-pixel ``(T, 2, 2)`` ``[[x1, y1], [x2, y2]]`` (float64)."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    size = np.array([width, height], dtype=np.float64)
    centre, extent = boxes[:, :2], boxes[:, 2:]
    return np.stack([(centre - extent / 2) * size, (centre + extent / 2) * size], axis=1)


@dataclass(frozen=True)
class TeImageTransform:
    """Front image -> the TE detector's input: resize by ``scale``, zero-pad right / bottom to multiples of 32.

    Attributes:
        scale: resize factor (the BEV pre-processing's, so both branches see the same resolution).
    """

    scale: float

    def __post_init__(self) -> None:
        if not self.scale > 0:
            raise ValueError(f"TeImageTransform.scale must be > 0, got {self.scale}")

    def resized_size(self, width: int, height: int) -> tuple[int, int]:
        """``(width, height)`` of the resized content (as :meth:`ImagePreprocess.resized_size` rounds)."""
        return max(1, round(width * self.scale)), max(1, round(height * self.scale))

    def canvas_size(self, width: int, height: int) -> tuple[int, int]:
        """``(width, height)`` of the padded network input."""
        new_w, new_h = self.resized_size(width, height)
        return -(-new_w // SIZE_DIVISOR) * SIZE_DIVISOR, -(-new_h // SIZE_DIVISOR) * SIZE_DIVISOR

    def __call__(self, image: np.ndarray) -> Tensor:
        """``(H, W, 3)`` uint8 RGB -> ``(3, H', W')`` uint8 (content top-left, zero padding; the network's ``[0, 1]``
        input is :func:`topomask.model.bev.image_transform.to_unit_float` of it)."""
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f"TE front image: expected an (H, W, 3) uint8 RGB image, got {image.shape} {image.dtype}")
        height, width = image.shape[:2]
        new_w, new_h = self.resized_size(width, height)
        interp = cv2.INTER_AREA if self.scale < 1 else cv2.INTER_LINEAR
        resized = cv2.resize(image, (new_w, new_h), interpolation=interp) if (new_w, new_h) != (width, height) \
            else image
        out_w, out_h = self.canvas_size(width, height)
        canvas = np.zeros((out_h, out_w, 3), dtype=np.uint8)
        canvas[:new_h, :new_w] = resized
        return torch.from_numpy(np.ascontiguousarray(canvas.transpose(2, 0, 1)))
