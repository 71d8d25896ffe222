"""LiDAR branch: voxelise ``(x, y, z, intensity)`` sweeps on the BEV voxel grid and encode a dense voxel volume.

The paper uses SECOND (Yan et al. 2018) as the LiDAR encoder (supplementary "LiDAR Fusion Pipeline"). SECOND
needs spconv, whose CPU backward is broken on current torch (``docs/reference/peer-codebases.md``, "SECOND and
spconv"), so this is a pure-PyTorch encoder. How it differs from SECOND:

* **Voxel feature encoder.** SECOND's "simple VFE" averages the points of a voxel (at most 5 per voxel, 4-d
  input). Ours keeps every point and uses a PointPillars/VoxelNet-style learnt encoder: each point gets
  10 features (position scaled by the grid half-extents, intensity / 255, offsets to the voxel centre and to
  the voxel's point mean, in cells), then Linear + BatchNorm + ReLU, then a per-voxel max
  (``scatter_reduce_(amax)``).
* **Middle encoder.** SECOND runs submanifold/strided *sparse* 3D convolutions that downsample z and the
  BEV plane (to 1/8 in SECOND's KITTI configs). Ours is a *dense* stack of 3x3x3 ``Conv3d`` + BN + ReLU at
  full resolution, because fusion concatenates LiDAR and camera voxels on the same
  ``(Z, H_bev, W_bev)`` grid (the paper's ``F_voxelLidar`` "shares the same spatial dimensions"). Dense costs
  memory and FLOPs on empty voxels (about 5.7 GFLOP per 16-channel layer at 200 x 104 x 20) but needs no
  custom op and runs on CPU and GPU alike.
* No SECOND-style RPN / detection head: the output is the voxel volume, not boxes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor, nn

from topomask.model.bev.geometry import ego_to_voxel, num_voxels, voxel_centres_ego
from topomask.raster.grid import BevGrid

LIDAR_COLUMNS = ("x", "y", "z", "intensity")
POINT_FEATURES = 10
INTENSITY_SCALE = 255.0


def validate_lidar_sweep(points: Tensor | np.ndarray, source: str) -> None:
    """Check a sweep is ``(P, 4)`` ``[x, y, z, intensity]`` (ego metres, intensity 0..255) with finite xyz.

    Raises:
        ValueError: naming ``source`` (e.g. ``"log <id>, sweep <ts>"`` or ``"batch sample 3"``).
    """
    shape = tuple(points.shape)
    if len(shape) != 2 or shape[1] != len(LIDAR_COLUMNS):
        raise ValueError(
            f"{source}: LiDAR sweep must have shape (P, 4) with columns {list(LIDAR_COLUMNS)} in the ego frame, "
            f"got shape {shape}"
        )
    xyz = points[:, :3]
    finite = torch.isfinite(xyz).all() if isinstance(xyz, Tensor) else np.isfinite(xyz).all()
    if not bool(finite):
        raise ValueError(f"{source}: LiDAR sweep has non-finite x/y/z (expected finite ego-frame metres)")


def voxelize_points(points: Tensor, grid: BevGrid) -> tuple[Tensor, Tensor]:
    """Keep the points inside the voxel grid: their flat voxel index ``(Q,)`` int64 and the points ``(Q, 4)``."""
    voxel, valid = ego_to_voxel(points[:, :3], grid)
    return voxel[valid], points[valid]


class LidarVoxelEncoder(nn.Module):
    """Sweeps -> dense LiDAR voxel features ``(B, out_channels, Z, H_bev, W_bev)``.

    Args:
        grid: the shared voxel grid.
        vfe_channels: channels of the point/voxel feature encoder.
        out_channels: ``C_lidar``.
        num_convs: dense 3x3x3 conv layers after the VFE (>= 1).
    """

    def __init__(self, grid: BevGrid, vfe_channels: int = 16, out_channels: int = 16, num_convs: int = 2) -> None:
        super().__init__()
        if num_convs < 1:
            raise ValueError(f"LidarVoxelEncoder.num_convs must be >= 1, got {num_convs}")
        self.grid = grid
        self.out_channels = out_channels
        self.vfe = nn.Sequential(
            nn.Linear(POINT_FEATURES, vfe_channels, bias=False), nn.BatchNorm1d(vfe_channels), nn.ReLU(inplace=True)
        )
        layers: list[nn.Module] = []
        channels = vfe_channels
        for _ in range(num_convs):
            layers += [nn.Conv3d(channels, out_channels, 3, padding=1, bias=False), nn.BatchNorm3d(out_channels),
                       nn.ReLU(inplace=True)]
            channels = out_channels
        self.middle = nn.Sequential(*layers)
        half = torch.tensor([(grid.x_max - grid.x_min) / 2, (grid.y_max - grid.y_min) / 2,
                             (grid.z_max - grid.z_min) / 2])
        cell = torch.tensor([grid.resolution, grid.resolution, grid.z_resolution])
        self.register_buffer("half_extent", half, persistent=False)
        self.register_buffer("cell_size", cell, persistent=False)
        self.register_buffer("voxel_centres", voxel_centres_ego(grid).reshape(-1, 3), persistent=False)

    def _gather(self, sweeps: Sequence[Tensor]) -> tuple[Tensor, Tensor]:
        """All in-grid points of the batch ``(Q, 4)`` and their batch-flat voxel index ``(Q,)``."""
        n_vox = num_voxels(self.grid)
        voxels, points = [], []
        for b, sweep in enumerate(sweeps):
            validate_lidar_sweep(sweep, f"LiDAR sweep of batch sample {b}")
            vox, pts = voxelize_points(sweep.to(self.voxel_centres.device, torch.float32), self.grid)
            voxels.append(vox + b * n_vox)
            points.append(pts)
        return torch.cat(points), torch.cat(voxels)

    def occupancy(self, sweeps: Sequence[Tensor]) -> Tensor:
        """Points per voxel, ``(B, Z, H_bev, W_bev)`` int64."""
        _, voxel = self._gather(sweeps)
        counts = torch.bincount(voxel, minlength=len(sweeps) * num_voxels(self.grid))
        return counts.view(len(sweeps), self.grid.z_bins, self.grid.height, self.grid.width)

    def point_features(self, points: Tensor, voxel: Tensor, total_voxels: int) -> Tensor:
        """The 10 per-point input features ``(Q, 10)`` (see the module docstring)."""
        xyz = points[:, :3]
        centre = self.voxel_centres[voxel % num_voxels(self.grid)]
        ones = torch.ones_like(voxel, dtype=xyz.dtype)
        count = torch.zeros(total_voxels, device=xyz.device).index_add_(0, voxel, ones)
        mean = torch.zeros(total_voxels, 3, device=xyz.device).index_add_(0, voxel, xyz) / count.clamp(min=1)[:, None]
        return torch.cat([xyz / self.half_extent, points[:, 3:4] / INTENSITY_SCALE, (xyz - centre) / self.cell_size,
                          (xyz - mean[voxel]) / self.cell_size], dim=1)

    def voxel_features(self, sweeps: Sequence[Tensor]) -> Tensor:
        """VFE output before the dense convolutions: ``(B, vfe_channels, Z, H_bev, W_bev)``; empty voxels are 0."""
        batch, grid = len(sweeps), self.grid
        total = batch * num_voxels(grid)
        points, voxel = self._gather(sweeps)
        channels = self.vfe[0].out_features
        dense = torch.zeros(total, channels, device=self.voxel_centres.device)
        if voxel.numel():
            per_point = self.vfe(self.point_features(points, voxel, total))
            index = voxel[:, None].expand(-1, channels)
            # under autocast the VFE's Linear returns the autocast dtype (bf16): the volume takes that dtype
            dense = dense.to(per_point.dtype).scatter_reduce(0, index, per_point, reduce="amax", include_self=False)
        return dense.view(batch, grid.z_bins, grid.height, grid.width, channels).permute(0, 4, 1, 2, 3)

    def forward(self, sweeps: Sequence[Tensor]) -> Tensor:
        """``B`` sweeps ``(P_b, 4)`` (ego frame) -> ``(B, out_channels, Z, H_bev, W_bev)``."""
        return self.middle(self.voxel_features(sweeps).contiguous())
