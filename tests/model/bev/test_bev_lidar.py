"""LiDAR voxelisation lands points in the right BEV cell and Z bin; the encoder's features and errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from topomask.model.bev.lidar import LidarVoxelEncoder, validate_lidar_sweep, voxelize_points
from topomask.raster.grid import BevGrid

PAPER = BevGrid.paper()


def test_point_lands_in_hand_computed_voxel() -> None:
    # (20.3, -3.7, 0.4) m: row floor((50 - 20.3) / 0.5) = 59, column floor((26 + 3.7) / 0.5) = 59,
    # Z bin floor((0.4 + 10) / 1) = 10; the second point is behind the grid (x = -60 m) and is dropped.
    encoder = LidarVoxelEncoder(PAPER, vfe_channels=4, out_channels=4, num_convs=1)
    sweep = torch.tensor([[20.3, -3.7, 0.4, 100.0], [-60.0, 0.0, 0.0, 5.0]])
    occupancy = encoder.occupancy([sweep])
    assert occupancy.shape == (1, 20, 200, 104)
    assert occupancy[0, 10, 59, 59] == 1 and int(occupancy.sum()) == 1
    assert np.allclose(PAPER.world_to_grid(np.array([20.3, -3.7])), [58.9, 58.9])  # rounds to (59, 59)
    assert PAPER.z_to_bin(0.4) == 10


def test_voxel_features_only_in_occupied_voxels() -> None:
    grid = BevGrid(resolution=2.0, z_bins=5)
    encoder = LidarVoxelEncoder(grid, vfe_channels=6, out_channels=5, num_convs=2).eval()
    sweeps = [torch.tensor([[10.1, 5.1, 0.2, 10.0], [10.6, 5.7, 0.9, 200.0], [-30.0, -20.0, -3.0, 50.0]]),
              torch.tensor([[0.5, 0.5, 7.0, 0.0]])]
    feats = encoder.voxel_features(sweeps)
    assert feats.shape == (2, 6, 5, 50, 26)
    occupied = encoder.occupancy(sweeps) > 0
    assert int(occupied.sum()) == 3  # the first two points share a voxel
    nonzero = feats.abs().sum(1) > 0
    assert bool((nonzero <= occupied).all())  # features only where points are
    assert occupied[0, 2, 19, 10] and occupied[1, 4, 24, 12] and occupied[0, 1, 40, 23]
    out = encoder(sweeps)
    assert out.shape == (2, 5, 5, 50, 26) and out.dtype == torch.float32


def test_point_features_are_relative_to_voxel_centre_and_mean() -> None:
    grid = BevGrid(resolution=2.0, z_bins=5)
    encoder = LidarVoxelEncoder(grid)
    points = torch.tensor([[10.1, 5.1, 0.2, 51.0], [10.7, 5.7, 1.0, 255.0]])
    voxel, kept = voxelize_points(points, grid)
    assert voxel[0] == voxel[1]
    feats = encoder.point_features(kept, voxel, grid.z_bins * grid.height * grid.width)
    # voxel centre (11, 5, 0) m -> offsets in cells; mean (10.4, 5.4, 0.6) m
    assert torch.allclose(feats[0, :4], torch.tensor([10.1 / 50, 5.1 / 26, 0.2 / 10, 0.2]))
    assert torch.allclose(feats[0, 4:7], torch.tensor([-0.45, 0.05, 0.05]), atol=1e-6)
    assert torch.allclose(feats[0, 7:], torch.tensor([-0.15, -0.15, -0.1]), atol=1e-6)


def test_gradients_reach_the_vfe() -> None:
    encoder = LidarVoxelEncoder(BevGrid(resolution=2.0, z_bins=5), vfe_channels=4, out_channels=4)
    sweep = torch.cat([torch.rand(200, 3) * 40 - 20, torch.rand(200, 1) * 255], 1)
    encoder([sweep, sweep[:50]]).square().mean().backward()
    assert encoder.vfe[0].weight.grad.abs().sum() > 0


def test_empty_sweep_gives_zero_voxels() -> None:
    encoder = LidarVoxelEncoder(BevGrid(resolution=2.0, z_bins=5), vfe_channels=4, out_channels=4)
    feats = encoder.voxel_features([torch.zeros(0, 4)])
    assert feats.shape == (1, 4, 5, 50, 26) and not feats.any()


def test_wrong_columns_name_the_source() -> None:
    with pytest.raises(ValueError, match=r"log abc, sweep 42.*\(P, 4\).*intensity.*\(100, 3\)"):
        validate_lidar_sweep(np.zeros((100, 3), np.float32), "log abc, sweep 42")
    with pytest.raises(ValueError, match=r"log abc.*non-finite"):
        validate_lidar_sweep(np.array([[np.nan, 0, 0, 0]], np.float32), "log abc")
    encoder = LidarVoxelEncoder(BevGrid(resolution=2.0, z_bins=5))
    with pytest.raises(ValueError, match="batch sample 1"):
        encoder([torch.zeros(5, 4), torch.zeros(5, 6)])
