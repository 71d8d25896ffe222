"""Photometric augmentation of the training images, drawn in the loader workers and applied after the batch
reaches its device.

The workers ship ``uint8`` images (a quarter of float32's bytes through shared memory, pinned memory and the
host-to-device copy: about 16 instead of 63 MB a paper-size sample) with each camera's random draws, a row of
:data:`DRAW_FIELDS`. :func:`augment_batch` (the data module's ``on_after_batch_transfer``) turns the images to
``[0, 1]`` floats and distorts them there. On a CPU device it runs the peers' float operations through OpenCV
exactly as the workers did before (bit-identical results); on an accelerator :func:`distort_torch` runs the same
steps as tensor operations, OpenCV's HSV formulas transcribed, without a host round trip.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import torch
from torch import Tensor

from topomask.model.bev.image_transform import to_unit_float

AUGMENTS = ("photometric", "none")

DRAW_FIELDS = ("brightness", "contrast_before", "saturation", "hue_deg", "contrast_after", "channel_0", "channel_1",
               "channel_2")
"""One camera's draws: the brightness shift (0: none), the contrast factor before and after the HSV steps (1: none),
the saturation factor (1: none), the hue shift in degrees (0: none) and the output's channel order (0, 1, 2: none)."""

IDENTITY_DRAW = np.array([0.0, 1.0, 1.0, 0.0, 1.0, 0.0, 1.0, 2.0], dtype=np.float32)

_HSV_EPS = np.float32(np.finfo(np.float32).eps)  # OpenCV's FLT_EPSILON in its float RGB -> HSV
# OpenCV's HSV -> RGB sector table: for sectors 0..5 of the hue, which of (v, v(1-s), v(1-sf), v(1-s(1-f))) is
# blue, green and red.
_SECTOR_BGR = ((1, 3, 0), (1, 0, 2), (3, 0, 1), (0, 2, 1), (0, 1, 3), (2, 1, 0))


@dataclass(frozen=True)
class PhotometricAugment:
    """TopoNet's / TopoMLP's ``PhotoMetricDistortionMultiViewImage`` (from BEVFormer, mmdet's PhotoMetricDistortion)
    with its default parameters, on images scaled to ``[0, 1]`` instead of ``[0, 255]``.

    The paper is silent on augmentation; both peers' OpenLane-V2 Subset-A train pipelines apply this distortion
    (and no geometric augmentation), so the camera geometry and the BEV targets stay exact. Per camera, in the
    peers' order, each step with probability 1/2: brightness ``+U(-delta, delta)``; contrast ``*U(contrast_range)``
    either first or last (a coin picks which); saturation ``*U(saturation_range)`` and hue ``+U(-hue_deg, hue_deg)``
    in HSV (hue in degrees, wrapped to [0, 360)); a random channel permutation. Like the peers, values are not
    clipped (they are normalised next). The peers distort before resizing and padding; here the distortion acts on
    the pre-processed content window only (every step is per pixel), so the zero padding stays zero.

    Every random number comes from the ``rng`` passed to :meth:`draw` (seeded per sample, see :func:`augment_rng`),
    never from global state, so a batch is the same for any ``num_workers`` and after a resume. The draws do not
    depend on the pixels: a sample's are drawn in its worker and applied later (:func:`augment_batch`).

    Attributes:
        brightness_delta: brightness shift bound, in ``[0, 1]`` image units (the peers' 32 of 255).
        contrast_range, saturation_range: ``(low, high)`` multiplier ranges.
        hue_deg: hue shift bound in degrees.
    """

    brightness_delta: float = 32.0 / 255.0
    contrast_range: tuple[float, float] = (0.5, 1.5)
    saturation_range: tuple[float, float] = (0.5, 1.5)
    hue_deg: float = 18.0

    def __post_init__(self) -> None:
        for name in ("contrast_range", "saturation_range"):
            low, high = getattr(self, name)
            if not 0 <= low <= high:
                raise ValueError(f"PhotometricAugment.{name} must be (low, high) with 0 <= low <= high, "
                                 f"got {(low, high)}")
        if self.brightness_delta < 0 or self.hue_deg < 0:
            raise ValueError(f"PhotometricAugment: brightness_delta and hue_deg must be >= 0, "
                             f"got {self.brightness_delta}, {self.hue_deg}")

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        """One camera's draws, a ``(8,)`` float32 row of :data:`DRAW_FIELDS`, taken from ``rng`` in the peers'
        order (each step's coin, then its value)."""
        row = IDENTITY_DRAW.copy()
        if rng.integers(2):
            row[0] = np.float32(rng.uniform(-self.brightness_delta, self.brightness_delta))
        contrast_first = bool(rng.integers(2))
        if contrast_first and rng.integers(2):
            row[1] = np.float32(rng.uniform(*self.contrast_range))
        if rng.integers(2):
            row[2] = np.float32(rng.uniform(*self.saturation_range))
        if rng.integers(2):
            row[3] = np.float32(rng.uniform(-self.hue_deg, self.hue_deg))
        if not contrast_first and rng.integers(2):
            row[4] = np.float32(rng.uniform(*self.contrast_range))
        if rng.integers(2):
            row[5:] = rng.permutation(3)
        return row

    def draws(self, cameras: int, rng: np.random.Generator) -> np.ndarray:
        """``(cameras, 8)`` float32: the draws of each camera in encoder order, one after the other from ``rng``."""
        return np.array([self.draw(rng) for _ in range(cameras)], dtype=np.float32).reshape(cameras, len(DRAW_FIELDS))


def distort_numpy(image: np.ndarray, draw: np.ndarray) -> np.ndarray:
    """Distort one ``(H, W, 3)`` float32 RGB image (``[0, 1]`` scale) by one camera's ``draw`` (see
    :data:`DRAW_FIELDS`) with NumPy and OpenCV, skipping the steps whose draw is the identity; returns a new array."""
    brightness, contrast_before, saturation, hue, contrast_after = (np.float32(v) for v in draw[:5])
    img = image.astype(np.float32, copy=True)
    if brightness != 0:
        img += brightness
    if contrast_before != 1:
        img *= contrast_before
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
    if saturation != 1:
        hsv[..., 1] *= saturation
    if hue != 0:
        hsv[..., 0] = np.mod(hsv[..., 0] + hue, 360.0)
    img = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    if contrast_after != 1:
        img *= contrast_after
    order = draw[5:].astype(np.int64)
    if not np.array_equal(order, np.arange(3)):
        img = img[..., order]
    return np.ascontiguousarray(img)


def rgb_to_hsv(image: Tensor) -> Tensor:
    """``(3, H, W)`` float RGB -> HSV with hue in degrees ``[0, 360)``: OpenCV's float ``COLOR_RGB2HSV`` formulas
    (``s = (v - min) / (|v| + eps)``, hue from the largest channel, ties resolved red, then green)."""
    r, g, b = image.unbind(0)
    v = torch.maximum(torch.maximum(r, g), b)
    diff = v - torch.minimum(torch.minimum(r, g), b)
    s = diff / (v.abs() + _HSV_EPS)
    scale = 60.0 / (diff + _HSV_EPS)
    h = torch.where(v == r, (g - b) * scale, torch.where(v == g, (b - r) * scale + 120.0, (r - g) * scale + 240.0))
    h = torch.where(h < 0, h + 360.0, h)
    return torch.stack((h, s, v))


@functools.cache
def _sector_table(device: torch.device) -> Tensor:
    """:data:`_SECTOR_BGR` on ``device``, copied there once."""
    return torch.tensor(_SECTOR_BGR, device=device)


def hsv_to_rgb(image: Tensor) -> Tensor:
    """``(3, H, W)`` HSV (hue in degrees) -> float RGB: OpenCV's float ``COLOR_HSV2RGB`` formulas (hue sector and
    fraction, its sector table)."""
    h, s, v = image.unbind(0)
    h = h * np.float32(6.0 / 360.0)
    sector = torch.floor(h)
    fraction = h - sector
    sector = torch.remainder(sector, 6).to(torch.int64)
    tab = torch.stack((v, v * (1.0 - s), v * (1.0 - s * fraction), v * (1.0 - s * (1.0 - fraction))))
    table = _sector_table(image.device)[sector]  # (H, W, 3): indices of blue, green, red
    bgr = torch.gather(tab, 0, table.permute(2, 0, 1))
    return bgr.flip(0)


def distort_torch(image: Tensor, draw: Tensor) -> Tensor:
    """Distort one ``(3, H, W)`` float RGB image by one camera's ``draw`` (``(8,)``, see :data:`DRAW_FIELDS`) with
    tensor operations on its device: every step is applied (an identity draw changes nothing), so nothing is read
    back to the host. Agrees with :func:`distort_numpy` to float32 rounding."""
    draw = draw.to(image.dtype)
    img = (image + draw[0]) * draw[1]
    hsv = rgb_to_hsv(img)
    hsv = torch.stack((torch.remainder(hsv[0] + draw[3], 360.0), hsv[1] * draw[2], hsv[2]))
    img = hsv_to_rgb(hsv) * draw[4]
    return img[draw[5:].to(torch.int64)]


def distort(image: Tensor, draw: Tensor) -> Tensor:
    """:func:`distort_numpy` for a CPU tensor (the float operations the workers used to run), :func:`distort_torch`
    on any other device. ``image`` ``(3, H, W)`` float in ``[0, 1]``; returns a new tensor."""
    if image.device.type == "cpu":
        out = distort_numpy(image.permute(1, 2, 0).numpy(), draw.numpy())
        return torch.from_numpy(out).permute(2, 0, 1)
    return distort_torch(image, draw)


def _distort_windows(images: Tensor, draws: Tensor, windows: Sequence[tuple[int, int]]) -> Tensor:
    """``images (N, 3, H, W)`` uint8 or float -> float, each camera distorted by its ``draws`` row inside its
    ``(height, width)`` content window (the padding stays as it is)."""
    if len(windows) != len(images) or len(draws) != len(images):
        raise ValueError(f"augment: {len(images)} images but {len(windows)} content windows and {len(draws)} draws")
    out = to_unit_float(images)
    if out is images:  # already float: distort a copy
        out = out.clone()
    for cam, (height, width) in enumerate(windows):
        out[cam, :, :height, :width] = distort(out[cam, :, :height, :width], draws[cam])
    return out


def augment_batch(batch: Mapping[str, Any]) -> dict[str, Any]:
    """The batch with its ``images`` (and ``te_images``) distorted by the draws its samples carry, as float in
    ``[0, 1]``. Reads ``augment_draws (B, N, 8)`` and ``image_windows`` (per sample, one ``(height, width)`` content
    window per camera), and with traffic elements ``te_augment_draws (B, 8)`` and ``te_windows``. A batch without
    draws (validation, prediction, ``data.augment=none``) comes back as it is."""
    if "augment_draws" not in batch:
        return dict(batch)
    out = dict(batch)
    out["images"] = torch.stack([_distort_windows(images, draws, windows) for images, draws, windows
                                 in zip(batch["images"], batch["augment_draws"], batch["image_windows"])])
    if "te_images" in batch:
        out["te_images"] = torch.stack([_distort_windows(image[None], draw[None], [window])[0] for image, draw, window
                                        in zip(batch["te_images"], batch["te_augment_draws"], batch["te_windows"])])
    return out


def augment_from_name(name: str) -> PhotometricAugment | None:
    """The training augmentation ``data.augment`` names: ``photometric`` (the peers') or ``none``."""
    if name not in AUGMENTS:
        raise ValueError(f"data.augment must be one of {list(AUGMENTS)}, got {name!r}")
    return PhotometricAugment() if name == "photometric" else None


def augment_rng(seed: int, epoch: int, index: int) -> np.random.Generator:
    """The generator of sample ``index``'s augmentation in ``epoch`` of a run seeded ``seed`` (all >= 0)."""
    if min(seed, epoch, index) < 0:
        raise ValueError(f"augment_rng: seed, epoch and index must be >= 0, got {seed}, {epoch}, {index}")
    return np.random.default_rng([seed, epoch, index])
