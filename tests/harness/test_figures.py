"""BEV and camera pictures: projection geometry and files written."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from topomask.harness.figures import GT_BGR, draw_bev, draw_cameras, project

K = np.array([[100.0, 0.0, 64.0], [0.0, 100.0, 48.0], [0.0, 0.0, 1.0]])
# camera -> ego for a front camera 1.5 m up: camera z (forward) = ego x, camera x (right) = -ego y,
# camera y (down) = -ego z.
FRONT = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
FRONT_T = np.array([0.0, 0.0, 1.5])


def test_point_on_the_optical_axis_projects_to_the_principal_point() -> None:
    uv, ok = project(np.array([[10.0, 0.0, 1.5], [-5.0, 0.0, 1.5]]), FRONT, FRONT_T, K)
    assert ok.tolist() == [True, False]
    np.testing.assert_allclose(uv[0], [64.0, 48.0])


def test_left_and_ground_points_land_left_and_low() -> None:
    uv, ok = project(np.array([[10.0, 2.0, 1.5], [10.0, 0.0, 0.0]]), FRONT, FRONT_T, K)
    assert ok.all()
    assert uv[0, 0] < 64.0 and abs(uv[0, 1] - 48.0) < 1e-9  # y left -> image left
    assert uv[1, 1] > 48.0  # below the camera -> lower in the image


def _frame(tmp_path: Path) -> dict:
    image = np.full((96, 128, 3), 40, dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "front.jpg"), image)
    lane = {"id": 0, "points": np.stack([np.linspace(5, 40, 11), np.zeros(11), np.zeros(11)], 1)}
    return {
        "annotation": {"lane_centerline": [lane], "topology_lclc": np.zeros((1, 1))},
        "sensor": {"ring_front_center": {"image_path": "front.jpg", "extrinsic": {"rotation": FRONT,
                                         "translation": FRONT_T}, "intrinsic": {"K": K}}},
    }


def test_camera_picture_draws_the_gt_lane_below_the_horizon(tmp_path: Path) -> None:
    frame = _frame(tmp_path)
    pred = {"predictions": {"lane_centerline": [], "topology_lclc": np.zeros((0, 0))}}
    path = draw_cameras(frame, pred, tmp_path, tmp_path / "out" / "cams.png")
    picture = cv2.imread(str(path))
    green = np.all(picture == np.array(GT_BGR, dtype=np.uint8), axis=-1)
    rows, cols = np.nonzero(green)
    assert len(rows) > 20
    assert rows.min() > 48 and abs(np.median(cols) - 64) < 3  # on the ground, straight ahead


def test_bev_picture_is_written(tmp_path: Path) -> None:
    frame = _frame(tmp_path)
    lanes = [{"id": i, "points": np.stack([np.linspace(-20, 20, 11), np.full(11, 3.0 * i), np.linspace(0, 1, 11)], 1),
              "confidence": 0.9} for i in range(2)]
    pred = {"predictions": {"lane_centerline": lanes, "topology_lclc": np.array([[0.0, 0.9], [0.0, 0.0]])}}
    path = draw_bev(frame, pred, tmp_path / "bev.png", "test")
    picture = cv2.imread(str(path))
    assert picture is not None and picture.shape[0] > 300 and picture.std() > 10
