"""Lift + splat geometry: a feature at a known 3D point lands in the right BEV cell and Z bin."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from bev_rigs import camera_to_ego, pinhole
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from topomask.model.bev.geometry import (
    covering_depth_max,
    depth_bin_centres,
    ego_to_voxel,
    feature_pixel_centres,
    voxel_centres_ego,
)
from topomask.model.bev.voxel_pool import build_pooling_table, voxel_pool
from topomask.raster.grid import BevGrid

PAPER = BevGrid.paper()
IMAGE_HW = (96, 128)
STRIDE = 16
FEATURE_HW = (IMAGE_HW[0] // STRIDE, IMAGE_HW[1] // STRIDE)
DEPTHS = depth_bin_centres(1.0, 41.0, 2.0)  # centres 2, 4, ..., 40 m


def splat_one_feature(K: np.ndarray, E: np.ndarray, pixel: tuple[int, int], depth_bin: int, grid: BevGrid,
                      channels: int = 3) -> tuple[torch.Tensor, torch.Tensor]:
    """Pool a one-hot depth at feature pixel ``(i, j)`` / ``depth_bin`` of a single camera; other pixels carry
    random features but zero depth. Returns the ``(Z, H, W, C)`` volume and the planted feature."""
    h, w = FEATURE_HW
    d = len(DEPTHS)
    depth = torch.zeros(1, h, w, d)
    depth[0, pixel[0], pixel[1], depth_bin] = 1.0
    feat = torch.randn(1, h, w, channels)
    table = build_pooling_table(torch.tensor(K[None]), torch.tensor(E[None]), IMAGE_HW, FEATURE_HW, DEPTHS, grid)
    out = voxel_pool(depth.reshape(-1), feat.reshape(-1, channels), table)
    return out.view(grid.z_bins, grid.height, grid.width, channels), feat[0, pixel[0], pixel[1]]


def test_front_camera_point_lands_in_hand_computed_cell() -> None:
    # Front camera at ego (1.6, 0.1, 1.6) m looking along +x. Feature pixel (3, 4) has its centre at image
    # pixel (u, v) = (4.5 * 16, 3.5 * 16) = (72, 56) = the principal point, so its ray is the optical axis.
    # Depth bin 9 has its centre at 20 m, so the lift sample is at ego (21.6, 0.1, 1.6):
    # row floor((50 - 21.6) / 0.5) = 56, column floor((26 - 0.1) / 0.5) = 51, Z bin floor((1.6 + 10) / 1) = 11.
    K = pinhole(100.0, 72.0, 56.0)
    E = camera_to_ego(0.0, (1.6, 0.1, 1.6))
    volume, planted = splat_one_feature(K, E, (3, 4), 9, PAPER)
    assert torch.allclose(volume[11, 56, 51], planted)
    volume[11, 56, 51] = 0
    assert torch.count_nonzero(volume) == 0


def test_left_camera_point_lands_in_hand_computed_cell() -> None:
    # Side camera yawed +90 deg (looking along +y, left) at ego (1.3, 0.3, 1.4). The optical-axis sample at
    # 20 m is at ego (1.3, 20.3, 1.4): row floor(48.7 / 0.5) = 97, column floor(5.7 / 0.5) = 11, Z bin 11.
    K = pinhole(100.0, 72.0, 56.0)
    E = camera_to_ego(math.pi / 2, (1.3, 0.3, 1.4))
    volume, planted = splat_one_feature(K, E, (3, 4), 9, PAPER)
    assert torch.allclose(volume[11, 97, 11], planted)
    assert torch.count_nonzero(volume) == planted.count_nonzero()


def test_off_axis_pixel_above_the_horizon_goes_up() -> None:
    # Feature pixel (0, 4): image v = 8, 48 px above the principal point; at 20 m depth the sample is
    # 20 * 48 / 100 = 9.6 m above the camera (z = 11.2 m, outside [-10, 10)) -> nothing lands in the grid.
    # Feature pixel (5, 4): v = 88, 32 px below: z = 1.6 - 6.4 = -4.8 m -> Z bin floor(5.2) = 5.
    K = pinhole(100.0, 72.0, 56.0)
    E = camera_to_ego(0.0, (1.6, 0.1, 1.6))
    volume, _ = splat_one_feature(K, E, (0, 4), 9, PAPER)
    assert torch.count_nonzero(volume) == 0
    volume, planted = splat_one_feature(K, E, (5, 4), 9, PAPER)
    assert torch.allclose(volume[5, 56, 51], planted)


@settings(max_examples=40, deadline=None)
@given(
    yaw=st.floats(-math.pi, math.pi),
    pitch=st.floats(-0.2, 0.2),
    position=st.tuples(st.floats(-2, 2), st.floats(-1, 1), st.floats(1.0, 2.0)),
    focal=st.floats(40.0, 160.0),
    pixel=st.tuples(st.integers(0, FEATURE_HW[0] - 1), st.integers(0, FEATURE_HW[1] - 1)),
    depth_bin=st.integers(0, len(DEPTHS) - 1),
)
def test_random_camera_sample_lands_in_the_bevgrid_cell(yaw, pitch, position, focal, pixel, depth_bin) -> None:
    """Independent numpy back-projection + ``BevGrid.world_to_grid`` / ``z_to_bin`` give the expected voxel."""
    K = pinhole(focal, IMAGE_HW[1] / 2 + 3.0, IMAGE_HW[0] / 2 - 2.0)
    E = camera_to_ego(yaw, position, pitch)
    u, v = (pixel[1] + 0.5) * STRIDE, (pixel[0] + 0.5) * STRIDE
    depth = float(DEPTHS[depth_bin])
    cam = depth * np.linalg.solve(K, np.array([u, v, 1.0]))
    ego = E[:3, :3] @ cam + E[:3, 3]
    grid = BevGrid(resolution=1.0, z_bins=10)
    rc = grid.world_to_grid(ego[:2])
    zb = int(grid.z_to_bin(ego[2]))
    z_frac = (ego[2] - grid.z_min) / grid.z_resolution
    assume(np.all(np.abs(rc - np.round(rc)) < 0.499) and abs(z_frac - round(z_frac)) > 1e-3)
    row, col = (int(x) for x in np.round(rc))
    volume, planted = splat_one_feature(K, E, pixel, depth_bin, grid)
    inside = 0 <= row < grid.height and 0 <= col < grid.width and 0 <= zb < grid.z_bins
    if inside:
        assert torch.allclose(volume[zb, row, col], planted)
        volume[zb, row, col] = 0
    assert torch.count_nonzero(volume) == 0


@settings(max_examples=200, deadline=None)
@given(st.floats(-60, 60), st.floats(-30, 30), st.floats(-12, 12))
def test_ego_to_voxel_matches_bevgrid(x: float, y: float, z: float) -> None:
    rc = PAPER.world_to_grid(np.array([x, y]))
    assume(np.all(np.abs(rc - np.round(rc) - 0.5) > 1e-6) and np.all(np.abs(rc - np.round(rc) + 0.5) > 1e-6))
    zf = (z - PAPER.z_min) / PAPER.z_resolution
    assume(abs(zf - round(zf)) > 1e-6)
    flat, valid = ego_to_voxel(torch.tensor([[x, y, z]], dtype=torch.float64), PAPER)
    row, col, zb = (int(np.floor(rc[0] + 0.5)), int(np.floor(rc[1] + 0.5)), int(PAPER.z_to_bin(z)))
    inside = 0 <= row < PAPER.height and 0 <= col < PAPER.width and 0 <= zb < PAPER.z_bins
    assert bool(valid[0]) == inside
    if inside:
        assert int(flat[0]) == (zb * PAPER.height + row) * PAPER.width + col


def test_voxel_centres_round_trip() -> None:
    grid = BevGrid(resolution=2.0, z_bins=4)
    centres = voxel_centres_ego(grid)
    flat, valid = ego_to_voxel(centres.reshape(-1, 3), grid)
    assert bool(valid.all())
    assert torch.equal(flat, torch.arange(centres.shape[0] * centres.shape[1] * centres.shape[2]))
    assert np.allclose(centres[0, :, :, :2].numpy(), grid.cell_centres(), atol=1e-5)


def test_depth_bins_and_pixel_centres() -> None:
    assert torch.allclose(depth_bin_centres(1.0, 5.0, 1.0), torch.tensor([1.5, 2.5, 3.5, 4.5], dtype=torch.float64))
    with pytest.raises(ValueError, match="whole number"):
        depth_bin_centres(1.0, 5.5, 1.0)
    uu, vv = feature_pixel_centres((32, 64), (4, 8))
    assert uu[0, 0] == 4.0 and uu[0, -1] == 60.0 and vv[-1, 0] == 28.0
    with pytest.raises(ValueError, match="multiple"):
        feature_pixel_centres((30, 64), (4, 8))
    assert covering_depth_max(PAPER, 1.0, 1.0) == 59.0  # ceil(hypot(50, 26) + 2) m
    assert covering_depth_max(BevGrid.long_range(), 1.0, 1.0) == 115.0
