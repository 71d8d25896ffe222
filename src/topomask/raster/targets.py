"""Training targets of the mask head for one frame: labels, 4-px masks, offset / height fields, Bezier fits.

For each ground-truth polyline (a centerline, or a lane divider: the targets do not care which),
given in the ego frame in metres and ordered start to end:

* ``labels``: the quad-direction class (:mod:`topomask.raster.direction`).
* ``masks``: the instance mask, the polyline drawn by OpenCV (``cv2.polylines``, thickness 4 px,
  8-connected, sub-pixel vertex positions with 4 fractional bits) in grid coordinates, where the
  centre of cell (i, j) is at (r, c) = (i, j) (:mod:`topomask.raster.grid`).
* ``offsets``: for every pixel of the supervision band, the vector ``(dr, dc)`` in pixels from the
  pixel centre to the closest point of the **continuous** polyline (paper Eq. TargetOffset). It is
  computed analytically per segment (projection clamped to the segment), in the BEV plane (the
  polyline's x and y; the grid is isotropic, so closest in pixels is closest in metres). On a tie
  between segments (squared distances within 1e-9 px^2, e.g. a polyline that doubles back on itself)
  the earlier segment wins, so the result does not depend on rounding. Zero outside the band.
* ``heights``: the normalised height (:func:`topomask.raster.normalize.normalize_height`) of that
  closest point, interpolated linearly in z along its segment (Eq. TargetHeight). Zero outside the band.
* ``fg``: the band ``M_fg = [||O|| < 4 px]`` (supplementary "Dense Offset and Height Losses"); it
  contains the mask, since the 4-px line covers pixels at most ~2.5 px from the polyline.
* ``beziers``: the end-point-fixed cubic Bezier fit (:func:`topomask.raster.bezier.fit_bezier`),
  normalised with :func:`topomask.raster.normalize.normalize_bezier`.

The offset and height fields of all instances come from one compiled pass that visits, for each
segment, only the pixels of its bounding box grown by the band radius, which holds every pixel
within 4 px of the segment.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numba
import numpy as np

from topomask.raster.bezier import fit_bezier
from topomask.raster.direction import quad_direction_labels
from topomask.raster.grid import BevGrid
from topomask.raster.normalize import normalize_bezier, normalize_height

MASK_THICKNESS_PX = 4
"""Width of the rasterised instance mask in pixels (supplementary "Architecture Hyperparameters")."""
FG_BAND_PX = 4.0
"""Radius of the offset / height supervision band ``||O|| < 4`` in pixels (supplementary "Loss Functions")."""
_CV_SHIFT = 4
_TIE_PX2 = 1e-9
"""Squared distances closer than this (px^2) are a tie between segments; the earlier segment wins."""


@dataclass(frozen=True)
class FrameTargets:
    """Targets of L instances on an H x W grid (all numpy).

    Attributes:
        labels: int64 ``(L,)`` quad-direction classes 0..3.
        masks: bool ``(L, H, W)`` 4-px instance masks.
        offsets: float32 ``(L, 2, H, W)`` pixels ``(dr, dc)`` from each cell centre to the closest
            polyline point; valid where ``fg``, zero elsewhere.
        heights: float32 ``(L, H, W)`` normalised height of that closest point; valid where ``fg``.
        fg: bool ``(L, H, W)`` supervision band ``||offsets|| < 4 px``.
        beziers: float32 ``(L, 4, 3)`` normalised cubic Bezier control points.
    """

    labels: np.ndarray
    masks: np.ndarray
    offsets: np.ndarray
    heights: np.ndarray
    fg: np.ndarray
    beziers: np.ndarray

    def __len__(self) -> int:
        return len(self.labels)


def _validate(polylines: Sequence[np.ndarray]) -> list[np.ndarray]:
    if isinstance(polylines, np.ndarray) and polylines.ndim != 3:
        raise ValueError(f"build_targets: polylines must be a list of (K, 3) arrays, got an array {polylines.shape}")
    out = []
    for i, p in enumerate(polylines):
        arr = np.asarray(p, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < 1:
            raise ValueError(f"build_targets: polylines[{i}] must have shape (K>=1, 3) in ego metres, got {arr.shape}")
        if not np.isfinite(arr).all():
            raise ValueError(f"build_targets: polylines[{i}] has non-finite coordinates")
        out.append(arr)
    return out


@numba.njit(cache=True)
def _closest_point_fields(rc: np.ndarray, h: np.ndarray, starts: np.ndarray, height: int, width: int,
                          band: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Offset / height / band fields of packed polylines.

    Args:
        rc: float64 ``(P, 2)`` vertices of all polylines in grid pixels ``(r, c)``.
        h: float64 ``(P,)`` normalised vertex heights.
        starts: int64 ``(L + 1,)`` polyline l is ``rc[starts[l]:starts[l + 1]]`` (at least one vertex).
        height, width: grid shape.
        band: band radius in pixels (strict).
    """
    n_inst = starts.shape[0] - 1
    offsets = np.zeros((n_inst, 2, height, width), dtype=np.float32)
    heights = np.zeros((n_inst, height, width), dtype=np.float32)
    fg = np.zeros((n_inst, height, width), dtype=np.bool_)
    best = np.empty((height, width))
    band2 = band * band
    for inst in range(n_inst):
        s, e = starts[inst], starts[inst + 1]
        rmin, rmax = rc[s:e, 0].min(), rc[s:e, 0].max()
        cmin, cmax = rc[s:e, 1].min(), rc[s:e, 1].max()
        bi0, bi1 = max(0, int(np.ceil(rmin - band))), min(height - 1, int(np.floor(rmax + band)))
        bj0, bj1 = max(0, int(np.ceil(cmin - band))), min(width - 1, int(np.floor(cmax + band)))
        if bi0 > bi1 or bj0 > bj1:
            continue
        best[bi0:bi1 + 1, bj0:bj1 + 1] = np.inf
        n_seg = max(e - s - 1, 1)
        for k in range(n_seg):
            a = s + k
            b = min(a + 1, e - 1)
            a0, a1, b0, b1 = rc[a, 0], rc[a, 1], rc[b, 0], rc[b, 1]
            ab0, ab1 = b0 - a0, b1 - a1
            len2 = ab0 * ab0 + ab1 * ab1
            i0 = max(bi0, int(np.ceil(min(a0, b0) - band)))
            i1 = min(bi1, int(np.floor(max(a0, b0) + band)))
            j0 = max(bj0, int(np.ceil(min(a1, b1) - band)))
            j1 = min(bj1, int(np.floor(max(a1, b1) + band)))
            for i in range(i0, i1 + 1):
                for j in range(j0, j1 + 1):
                    pr, pc = i - a0, j - a1
                    t = (pr * ab0 + pc * ab1) / len2 if len2 > 0.0 else 0.0
                    t = min(max(t, 0.0), 1.0)
                    dr = a0 + t * ab0 - i
                    dc = a1 + t * ab1 - j
                    d2 = dr * dr + dc * dc
                    if d2 < best[i, j] - _TIE_PX2:
                        best[i, j] = d2
                        offsets[inst, 0, i, j] = dr
                        offsets[inst, 1, i, j] = dc
                        heights[inst, i, j] = h[a] + t * (h[b] - h[a])
        for i in range(bi0, bi1 + 1):
            for j in range(bj0, bj1 + 1):
                if best[i, j] < band2:
                    fg[inst, i, j] = True
                else:
                    offsets[inst, 0, i, j] = 0.0
                    offsets[inst, 1, i, j] = 0.0
                    heights[inst, i, j] = 0.0
    return offsets, heights, fg


def rasterize_masks(polylines_rc: list[np.ndarray], grid: BevGrid, thickness: int = MASK_THICKNESS_PX) -> np.ndarray:
    """Draw each polyline ``(K, 2)`` given in grid pixels ``(r, c)`` into a bool ``(L, H, W)`` mask stack."""
    height, width = grid.shape
    masks = np.zeros((len(polylines_rc), height, width), dtype=np.uint8)
    scale = float(1 << _CV_SHIFT)
    for i, rc in enumerate(polylines_rc):
        if len(rc) == 1:
            rc = np.concatenate([rc, rc], axis=0)
        clipped = np.clip(rc[:, ::-1], -1e5, 1e5)
        pts = np.rint(clipped * scale).astype(np.int32).reshape(1, -1, 2)
        cv2.polylines(masks[i], pts, False, 1, thickness=thickness, lineType=cv2.LINE_8, shift=_CV_SHIFT)
    return masks.astype(bool)


def build_targets(polylines: Sequence[np.ndarray], grid: BevGrid, mask_px: int = MASK_THICKNESS_PX,
                  band_px: float = FG_BAND_PX) -> FrameTargets:
    """All mask-head targets of one frame, vectorised over its instances.

    Args:
        polylines: L arrays ``(K_l >= 1, 3)``, ego frame (x forward, y left, z up), metres, ordered
            start to end. Parts outside the grid are allowed (only pixels inside are written).
        grid: the BEV grid.
        mask_px: instance-mask line thickness in pixels (the paper's 4 px at 0.5 m cells = 2 m).
        band_px: radius of the offset / height band ``M_fg`` in pixels (the paper's 4 px).

    Returns:
        :class:`FrameTargets` (see the module docstring for every field's definition).
    """
    polys = _validate(polylines)
    if int(mask_px) != mask_px or mask_px < 1 or not band_px > 0:
        raise ValueError(f"build_targets: mask_px must be an integer >= 1 and band_px > 0, got {mask_px}, {band_px}")
    height, width = grid.shape
    if not polys:
        return FrameTargets(
            labels=np.zeros(0, dtype=np.int64), masks=np.zeros((0, height, width), dtype=bool),
            offsets=np.zeros((0, 2, height, width), dtype=np.float32),
            heights=np.zeros((0, height, width), dtype=np.float32), fg=np.zeros((0, height, width), dtype=bool),
            beziers=np.zeros((0, 4, 3), dtype=np.float32))
    packed = np.concatenate(polys, axis=0)
    starts = np.concatenate([[0], np.cumsum([len(p) for p in polys])]).astype(np.int64)
    rc = np.ascontiguousarray(grid.world_to_grid(packed[:, :2]))
    h = np.ascontiguousarray(normalize_height(packed[:, 2], grid))
    offsets, heights, fg = _closest_point_fields(rc, h, starts, height, width, float(band_px))
    masks = rasterize_masks([rc[starts[i]:starts[i + 1]] for i in range(len(polys))], grid, int(mask_px))
    beziers = normalize_bezier(fit_bezier(polys), grid).astype(np.float32)
    return FrameTargets(labels=quad_direction_labels(polys), masks=masks, offsets=offsets, heights=heights,
                        fg=fg, beziers=beziers)
