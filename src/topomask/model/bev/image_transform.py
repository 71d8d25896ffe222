"""Camera image pre-processing that carries the intrinsics through every resize and crop.

The paper (supplementary "Dataset Preprocessing"): images are scaled by 0.5 and top-cropped by 178 px (front
camera) or 19 px (the others) *after* scaling, giving 1024 x 736 (width x height) network inputs. AV2 ring images
are 1550 x 2048 (front, portrait) and 2048 x 1550 (others), so after scaling the front image is 775 x 1024 and
the others 1024 x 775. We read the paper as: take the 736-row window starting ``crop_top`` rows down, and pad
the 775-px-wide front image on the right to the common 1024 px width (as OpenLane-V2's
``PadMultiViewImageSame2Max`` does). The top crops are the paper's own: the OpenLane-V2 / TopoNet baselines
instead cut the *bottom* of the front image (``CropFrontViewImageForAv2(crop_h=(0, 1906))``).

Pixel convention (see :mod:`topomask.model.bev.geometry`): pixel ``(i, j)`` covers ``[j, j + 1) x [i, i + 1)``,
so a resize by ``(sx, sy)`` maps ``u -> sx u`` and a crop of ``top`` rows maps ``v -> v - top``. Both are one
3 x 3 *post-transform* ``P`` acting on homogeneous pixels; the network-input intrinsics are ``P @ K``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch
from torch import Tensor

AV2_FRONT_CAMERA = "ring_front_center"
SIZE_MULTIPLE = 32


def to_unit_float(images: Tensor) -> Tensor:
    """Network-input images as float32 in ``[0, 1]``: ``uint8`` (0..255, what the loaders ship) divided by 255 (the
    float operation the pre-processing used to run in the workers, now on the images' device); float images are
    taken to be in ``[0, 1]`` already and come back as they are. Any shape."""
    if images.dtype == torch.uint8:
        return images.float() / 255.0
    if not images.is_floating_point():
        raise TypeError(f"network-input images must be uint8 (0..255) or float ([0, 1]), got {images.dtype}")
    return images


def _round_to_multiple(value: float, multiple: int = SIZE_MULTIPLE) -> int:
    return max(multiple, round(value / multiple) * multiple)


@dataclass(frozen=True)
class ImagePreprocess:
    """Resize by ``scale``, then cut the ``out_width x out_height`` window whose top edge is ``crop_top`` rows
    below the top of the resized image (left edge at column 0); zero-pad right/bottom where the resized image is
    smaller.

    Attributes:
        scale: resize factor (the paper: 0.5).
        crop_top_front: rows removed from the top of the resized front image (paper: 178).
        crop_top_other: rows removed from the top of the other resized images (paper: 19).
        out_width, out_height: network-input size in pixels (paper: 1024 x 736); multiples of 32 so that every
            ResNet stride (up to 1/32) divides them exactly.
        front_camera: name of the camera that gets ``crop_top_front``.
    """

    scale: float = 0.5
    crop_top_front: int = 178
    crop_top_other: int = 19
    out_width: int = 1024
    out_height: int = 736
    front_camera: str = AV2_FRONT_CAMERA

    def __post_init__(self) -> None:
        if not self.scale > 0:
            raise ValueError(f"ImagePreprocess.scale must be > 0, got {self.scale}")
        if self.crop_top_front < 0 or self.crop_top_other < 0:
            raise ValueError("ImagePreprocess crops must be >= 0 px")
        for size, name in ((self.out_width, "out_width"), (self.out_height, "out_height")):
            if size <= 0 or size % SIZE_MULTIPLE:
                raise ValueError(f"ImagePreprocess.{name} must be a positive multiple of {SIZE_MULTIPLE}, got {size}")

    @classmethod
    def paper(cls) -> ImagePreprocess:
        """The paper's AV2 settings: 0.5x, top crops 178 / 19 px, 1024 x 736 inputs."""
        return cls()

    @classmethod
    def paper_scaled(
        cls, source_factor: float, input_factor: float = 0.5, front_camera: str = AV2_FRONT_CAMERA
    ) -> ImagePreprocess:
        """The paper's pre-processing for a rig whose images are ``source_factor`` times AV2's resolution, with
        network inputs at ``input_factor`` times AV2's resolution (the paper: 0.5).

        The resize is ``input_factor / source_factor``; the crops and the output size are the paper's multiplied
        by ``input_factor / 0.5`` (the output rounded to multiples of 32 px). ``paper_scaled(1.0)`` is
        :meth:`paper`. The synthetic world renders at 1/16 of AV2 (``synth`` ``camera.scale``); keeping that
        resolution, ``paper_scaled(1 / 16, 1 / 16)`` is no resize, crops of 22 / 2 px and 128 x 96 inputs.
        """
        if not (source_factor > 0 and input_factor > 0):
            raise ValueError(f"source_factor and input_factor must be > 0, got {source_factor}, {input_factor}")
        base = cls()
        rel = input_factor / base.scale
        return cls(
            scale=input_factor / source_factor,
            crop_top_front=round(base.crop_top_front * rel),
            crop_top_other=round(base.crop_top_other * rel),
            out_width=_round_to_multiple(base.out_width * rel),
            out_height=_round_to_multiple(base.out_height * rel),
            front_camera=front_camera,
        )

    def crop_top(self, camera: str) -> int:
        """Rows cropped from the top of ``camera``'s resized image."""
        return self.crop_top_front if camera == self.front_camera else self.crop_top_other

    def resized_size(self, width: int, height: int) -> tuple[int, int]:
        """``(width, height)`` of a ``width x height`` image after the resize."""
        return max(1, round(width * self.scale)), max(1, round(height * self.scale))

    def content_size(self, camera: str, width: int, height: int) -> tuple[int, int]:
        """``(width, height)`` of the real image inside the output canvas (the rest is zero padding)."""
        new_w, new_h = self.resized_size(width, height)
        return min(self.out_width, new_w), max(0, min(self.out_height, new_h - self.crop_top(camera)))

    def post_transform(self, camera: str, width: int, height: int) -> np.ndarray:
        """The 3 x 3 pixel map ``P`` (source pixels -> network-input pixels) for a ``width x height`` image."""
        new_w, new_h = self.resized_size(width, height)
        sx, sy = new_w / width, new_h / height
        return np.array([[sx, 0.0, 0.0], [0.0, sy, -float(self.crop_top(camera))], [0.0, 0.0, 1.0]])

    def transform_intrinsics(self, K: np.ndarray, camera: str, width: int, height: int) -> np.ndarray:
        """Network-input intrinsics ``P @ K`` (3 x 3, float64) of a ``width x height`` source camera."""
        K = np.asarray(K, dtype=np.float64)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)):
            raise ValueError(f"camera {camera!r}: intrinsics must be a finite 3x3 matrix, got shape {K.shape}")
        return self.post_transform(camera, width, height) @ K

    def __call__(self, image: np.ndarray, K: np.ndarray, camera: str) -> tuple[Tensor, np.ndarray]:
        """Pre-process one image.

        Args:
            image: ``(H, W, 3)`` uint8 RGB.
            K: ``(3, 3)`` source intrinsics in pixels.
            camera: camera name (selects the crop).

        Returns:
            ``(3, out_height, out_width)`` uint8 tensor (zero padding outside the content; :func:`to_unit_float`
            turns it into the network's ``[0, 1]`` input on its device) and the matching ``(3, 3)`` intrinsics.
        """
        if image.ndim != 3 or image.shape[2] != 3:
            raise ValueError(f"camera {camera!r}: expected an (H, W, 3) RGB image, got shape {image.shape}")
        if image.dtype != np.uint8:
            raise ValueError(f"camera {camera!r}: expected a uint8 image, got {image.dtype}")
        height, width = image.shape[:2]
        new_w, new_h = self.resized_size(width, height)
        interp = cv2.INTER_AREA if self.scale < 1 else cv2.INTER_LINEAR
        resized = cv2.resize(image, (new_w, new_h), interpolation=interp)
        top = self.crop_top(camera)
        canvas = np.zeros((self.out_height, self.out_width, 3), dtype=resized.dtype)
        window = resized[top:top + self.out_height, : self.out_width]
        canvas[: window.shape[0], : window.shape[1]] = window
        tensor = torch.from_numpy(np.ascontiguousarray(canvas.transpose(2, 0, 1)))
        return tensor, self.transform_intrinsics(K, camera, width, height)
