"""Camera-frustum and voxel geometry for Lift-Splat, in the :class:`~topomask.raster.grid.BevGrid` convention.

Frames and units:

* **image pixels**: continuous ``(u, v)`` with pixel ``(i, j)`` covering ``[j, j + 1) x [i, i + 1)``, so its
  centre is at ``(j + 0.5, i + 0.5)``. Resizing by ``s`` is then exactly ``u' = s u`` and cropping ``left``
  columns is ``u' = u - left`` (see :mod:`topomask.model.bev.image_transform`).
* **camera**: OpenCV / AV2 convention, x right, y down, z forward (metres). ``intrinsics`` map camera points to
  homogeneous image pixels of the *network input* (any resize/crop already folded in).
* **ego**: x forward, y left, z up (metres). ``cam_to_ego`` is the 4 x 4 camera -> ego transform.
* **voxel**: integer ``(row, col, zbin)`` of the BEV grid: row ``floor((x_max - x) / res)``, column
  ``floor((y_max - y) / res)``, Z bin ``floor((z - z_min) / z_res)``. These equal
  ``round(BevGrid.world_to_grid)`` with the grid's half-open cell rule and ``BevGrid.z_to_bin``.
  A voxel's flat index within one sample is ``(zbin * H + row) * W + col``, i.e. a dense
  ``(Z, H_bev, W_bev)`` volume.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from topomask.raster.grid import BevGrid


def depth_bin_centres(d_min: float, d_max: float, d_step: float) -> Tensor:
    """Centres of the categorical depth bins ``[d_min + k d_step, d_min + (k + 1) d_step)`` in metres, ``(D,)``.

    The bins follow BEVDet's ``grid_config['depth']`` (``[1, 60, 1]`` at paper scale: 59 bins); LSS used
    ``[4, 45, 1]``. Lift places each frustum sample at its bin centre.
    """
    if not (d_step > 0 and d_max > d_min >= 0):
        raise ValueError(f"depth bins need 0 <= d_min < d_max and d_step > 0, got ({d_min}, {d_max}, {d_step})")
    n = round((d_max - d_min) / d_step)
    if n < 1 or abs(n * d_step - (d_max - d_min)) > 1e-6:
        raise ValueError(f"depth range [{d_min}, {d_max}) m is not a whole number of {d_step} m bins")
    return d_min + (torch.arange(n, dtype=torch.float64) + 0.5) * d_step


def covering_depth_max(grid: BevGrid, d_min: float, d_step: float, margin_m: float = 2.0) -> float:
    """The smallest ``d_min + k d_step`` that reaches every grid cell: the farthest grid corner's horizontal
    distance from the ego origin plus ``margin_m`` (cameras sit up to ~1.6 m from the origin in AV2).

    Paper grid (+-50 x +-26 m) with ``d_min = d_step = 1``: 59 m (58 bins; BEVDet uses ``[1, 60)``);
    the +-100 m grid gets 115 m.
    """
    corner = max(abs(grid.x_min), abs(grid.x_max)) ** 2 + max(abs(grid.y_min), abs(grid.y_max)) ** 2
    bins = math.ceil((math.sqrt(corner) + margin_m - d_min) / d_step)
    return d_min + bins * d_step


def feature_pixel_centres(image_hw: tuple[int, int], feature_hw: tuple[int, int]) -> tuple[Tensor, Tensor]:
    """Image-pixel ``(u, v)`` of every feature cell centre, each ``(h, w)`` float64.

    Feature cell ``(i, j)`` at stride ``s = H / h`` covers image pixels ``[s j, s (j + 1))``, centre ``s (j + 0.5)``.
    """
    (height, width), (h, w) = image_hw, feature_hw
    if height % h or width % w:
        raise ValueError(f"image {height}x{width} px is not a whole multiple of the feature map {h}x{w}")
    stride_v, stride_u = height / h, width / w
    v = (torch.arange(h, dtype=torch.float64) + 0.5) * stride_v
    u = (torch.arange(w, dtype=torch.float64) + 0.5) * stride_u
    vv, uu = torch.meshgrid(v, u, indexing="ij")
    return uu, vv


def frustum_points_ego(
    intrinsics: Tensor, cam_to_ego: Tensor, image_hw: tuple[int, int], feature_hw: tuple[int, int], depths: Tensor
) -> Tensor:
    """Ego-frame metres of every lift sample: ``(N, D, h, w, 3)`` float64.

    Args:
        intrinsics: ``(N, 3, 3)`` pinhole matrices of the network-input images (post-transform folded in).
        cam_to_ego: ``(N, 4, 4)`` camera -> ego transforms.
        image_hw: network-input image size ``(H, W)`` in pixels.
        feature_hw: feature-map size ``(h, w)`` that the depth distribution lives on.
        depths: ``(D,)`` depth (camera z, metres) of each bin.
    """
    device = intrinsics.device
    uu, vv = feature_pixel_centres(image_hw, feature_hw)
    pix = torch.stack([uu, vv, torch.ones_like(uu)], dim=-1).to(device)  # (h, w, 3)
    k_inv = torch.linalg.inv(intrinsics.to(torch.float64))  # (N, 3, 3)
    rays = torch.einsum("nij,hwj->nhwi", k_inv, pix)  # camera points at z = 1
    cam = rays[:, None] * depths.to(device, torch.float64)[None, :, None, None, None]  # (N, D, h, w, 3)
    rot = cam_to_ego[:, :3, :3].to(torch.float64)
    trans = cam_to_ego[:, :3, 3].to(torch.float64)
    return torch.einsum("nij,ndhwj->ndhwi", rot, cam) + trans[:, None, None, None, :]


def ego_to_voxel(points: Tensor, grid: BevGrid) -> tuple[Tensor, Tensor]:
    """Ego metres ``(..., 3)`` -> flat voxel index ``(...,)`` int64 and an in-grid mask ``(...,)`` bool.

    Out-of-grid points get index 0 and ``False`` in the mask.
    """
    pts = points.to(torch.float64)
    row = torch.floor((grid.x_max - pts[..., 0]) / grid.resolution)
    col = torch.floor((grid.y_max - pts[..., 1]) / grid.resolution)
    zbin = torch.floor((pts[..., 2] - grid.z_min) / grid.z_resolution)
    valid = (
        (row >= 0) & (row < grid.height) & (col >= 0) & (col < grid.width) & (zbin >= 0) & (zbin < grid.z_bins)
    )
    flat = (zbin * grid.height + row) * grid.width + col
    return torch.where(valid, flat, torch.zeros_like(flat)).to(torch.int64), valid


def voxel_centres_ego(grid: BevGrid, device: torch.device | None = None) -> Tensor:
    """Ego-frame metres of every voxel centre, ``(Z, H_bev, W_bev, 3)`` float32."""
    row = torch.arange(grid.height, dtype=torch.float64, device=device)
    col = torch.arange(grid.width, dtype=torch.float64, device=device)
    zb = torch.arange(grid.z_bins, dtype=torch.float64, device=device)
    x = grid.x_max - (row + 0.5) * grid.resolution
    y = grid.y_max - (col + 0.5) * grid.resolution
    z = grid.z_min + (zb + 0.5) * grid.z_resolution
    zz, xx, yy = torch.meshgrid(z, x, y, indexing="ij")
    return torch.stack([xx, yy, zz], dim=-1).to(torch.float32)


def num_voxels(grid: BevGrid) -> int:
    """``Z * H_bev * W_bev``: voxels in one sample's dense volume."""
    return grid.z_bins * grid.height * grid.width
