"""The sanity tools' geometry: LiDAR projection and frustum coverage on a hand-built rig."""

from __future__ import annotations

import numpy as np
from bev_rigs import camera_to_ego, pinhole

from topomask.model.bev.rig import CameraRig
from topomask.model.bev.sanity import ground_coverage, lift_coverage, project_to_image
from topomask.raster.grid import BevGrid


def front_rig() -> CameraRig:
    return CameraRig(("front",), pinhole(50.0, 64.0, 48.0)[None], camera_to_ego(0.0, (1.5, 0.0, 1.5))[None])


def test_project_to_image_hand_computed() -> None:
    rig = front_rig()
    # ego (11.5, 2, 0.5) is 10 m ahead of the camera, 2 m left, 1 m down: u = 64 - 50 * 2 / 10 = 54, v = 48 + 5 = 53
    points = np.array([[11.5, 2.0, 0.5], [-5.0, 0.0, 1.5], [11.5, 40.0, 1.5]])
    uv, depth = project_to_image(points, rig.intrinsics[0], rig.cam_to_ego[0], 128, 96)
    assert np.allclose(uv, [[54.0, 53.0]]) and np.allclose(depth, [10.0])  # behind and out-of-view dropped


def test_ground_and_lift_coverage_of_a_front_camera() -> None:
    rig = front_rig()
    grid = BevGrid(resolution=2.0, z_bins=5)
    ground = ground_coverage(rig, grid, [(128, 96)], max_depth=60.0)[0]
    row = lambda x: int(np.floor((grid.x_max - x) / grid.resolution))  # noqa: E731
    col = lambda y: int(np.floor((grid.y_max - y) / grid.resolution))  # noqa: E731
    assert ground[row(30.0), col(0.0)] and not ground[row(-30.0), col(0.0)]
    assert not ground[row(3.0), col(20.0)]  # far outside the 104 deg horizontal field of view at 1.5 m ahead
    lift = lift_coverage(rig, grid, (96, 128), 16, 1.0, 1.0)[0]
    # the ray through feature column 3 (u = 56, 8 px left of the axis) at the 21.5 m bin: x = 23, y = 3.44 m
    assert lift[row(23.0), col(3.44)]
    assert lift.sum() < ground.sum()  # lift samples are points: they miss cells
    assert not lift[grid.height // 2 + 5:].any()  # nothing behind the camera


def test_ground_depth_onehot_hits_the_ground_plane() -> None:
    import torch

    from topomask.model.bev.geometry import depth_bin_centres
    from topomask.model.bev.sanity import ground_depth_onehot

    rig = front_rig()  # camera 1.5 m above the ground, f = 50 px, principal point row 48
    depths = depth_bin_centres(0.5, 60.5, 1.0)
    onehot = ground_depth_onehot(rig, (96, 128), depths)
    assert onehot.shape == (1, 96, 128, 60)
    assert not onehot[0, :48].any()  # at or above the horizon: no ground hit
    # pixel row 72 (centre v = 72.5) is 24.5 px below the axis: ground at depth 1.5 * 50 / 24.5 = 3.06 m -> bin 2
    assert int(onehot[0, 72, 64].argmax()) == 2 and onehot[0, 72].sum() == 128
    assert torch.all(onehot.sum(-1) <= 1)
