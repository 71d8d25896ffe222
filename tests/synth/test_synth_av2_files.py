"""The synthetic logs are real AV2 sensor logs: same files, columns, dtypes, and the same reader."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.feather as feather
import pytest

from topomask.av2 import RING_CAMERAS, SensorLog, read_calibration, read_lidar_sweep, read_map, read_poses

FEATHERS = ("city_SE3_egovehicle.feather", "calibration/egovehicle_SE3_sensor.feather",
            "calibration/intrinsics.feather")


def _schema(path: Path) -> list[tuple[str, str]]:
    return [(f.name, str(f.type)) for f in feather.read_table(path).schema]


def test_feather_columns_and_dtypes_match_real_files(log_dirs: list[Path], real_log_dirs: list[Path]) -> None:
    real_calibrated = next(p for p in real_log_dirs if (p / "calibration").is_dir())
    real_lidar = sorted((real_calibrated / "sensors" / "lidar").glob("*.feather"))[0]
    ours = log_dirs[0]
    for rel in FEATHERS:
        assert _schema(ours / rel) == _schema(real_calibrated / rel), rel
    our_lidar = sorted((ours / "sensors" / "lidar").glob("*.feather"))[0]
    assert _schema(our_lidar) == _schema(real_lidar)


def test_map_folder_matches_real_naming_and_schema(log_dirs: list[Path], real_log_dirs: list[Path]) -> None:
    real = json.loads(next((real_log_dirs[0] / "map").glob("log_map_archive_*.json")).read_text())
    seen = set()
    for log in log_dirs:
        names = sorted(p.name for p in (log / "map").iterdir())
        assert len(names) == 3
        assert any(n.startswith(f"log_map_archive_{log.name}____") and "_city_" in n for n in names)
        assert f"{log.name}___img_Sim2_city.json" in names
        assert any(n.startswith(f"{log.name}_ground_height_surface____") and n.endswith(".npy") for n in names)
        doc = json.loads(next((log / "map").glob("log_map_archive_*.json")).read_text())
        assert list(doc) == list(real)
        for section in doc:
            if not doc[section]:
                continue
            seen.add(section)
            ours, theirs = next(iter(doc[section].values())), next(iter(real[section].values()))
            assert sorted(ours) == sorted(theirs), section
        sim2 = json.loads((log / "map" / f"{log.name}___img_Sim2_city.json").read_text())
        assert sorted(sim2) == ["R", "s", "t"]
        height = np.load(next((log / "map").glob("*_ground_height_surface____*.npy")))
        assert height.dtype == np.float16 and height.ndim == 2
    assert seen == set(real)


def test_same_reader_loads_synthetic_and_real_logs(log_dirs: list[Path], real_log_dirs: list[Path],
                                                   world_doc: dict) -> None:
    for real in real_log_dirs:
        m, poses = read_map(real), read_poses(real)
        assert len(m.lane_segments) > 0 and len(poses.timestamps_ns) > 100
    for log in log_dirs:
        sl = SensorLog(log)
        meta = world_doc["logs"][sl.log_id]
        assert sl.city_name == meta["city"]
        m = sl.map
        assert len(m.lane_segments) >= 10 and len(m.drivable_areas) > 0
        for lane in m.lane_segments.values():
            assert lane.left_boundary.shape[1] == 3 and lane.right_boundary.shape[1] == 3
        cal = sl.calibration
        assert set(RING_CAMERAS) <= set(cal) and "up_lidar" in cal
        keyframes = np.array(meta["keyframe_timestamps_ns"])
        np.testing.assert_array_equal(sl.lidar_timestamps(), keyframes)
        for cam in RING_CAMERAS:
            np.testing.assert_array_equal(sl.camera_timestamps(cam), keyframes)
            c = cal[cam]
            import cv2

            img = cv2.imread(str(sl.camera_path(cam, int(keyframes[0]))))
            assert img.shape[:2] == (c.height, c.width)
            assert c.K[0, 2] == pytest.approx(c.width / 2, abs=2) and c.K[1, 2] == pytest.approx(c.height / 2, abs=2)
        assert cal["ring_front_center"].height > cal["ring_front_center"].width  # portrait, as in AV2
        for ts in keyframes:
            assert int(ts) in set(sl.poses.timestamps_ns.tolist())  # exact pose at every keyframe
        pts = read_lidar_sweep(sl.lidar_path(int(keyframes[0])))
        assert pts.shape[1] == 4 and len(pts) > 3000


def test_frame_conventions(log_dirs: list[Path]) -> None:
    """Camera z axis looks along its AV2 yaw, camera y points down; ego z up; LiDAR ground below the ego."""
    cal = read_calibration(log_dirs[0])
    yaws = {"ring_front_center": 0, "ring_front_left": 45, "ring_side_left": 99, "ring_rear_left": 153,
            "ring_front_right": -45, "ring_side_right": -99, "ring_rear_right": -153}
    for name, yaw in yaws.items():
        R = cal[name].ego_SE3_sensor.rotation
        z = R[:, 2]
        assert np.degrees(np.arctan2(z[1], z[0])) == pytest.approx(yaw, abs=1.5)
        assert R[2, 1] < -0.99  # camera +y (down) is ego -z
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    poses = read_poses(log_dirs[0])
    assert np.all(poses.rotation[:, 2, 2] > 0.99)  # levelled on grades <= 8 %
    pts = read_lidar_sweep(sorted((log_dirs[0] / "sensors" / "lidar").glob("*.feather"))[0])
    near = np.hypot(pts[:, 0], pts[:, 1]) < 10
    assert np.median(pts[near, 2]) == pytest.approx(-0.33, abs=0.25)  # ground returns sit at ego z - 0.33 m


def test_ground_height_raster_agrees_with_map_z(log_dirs: list[Path]) -> None:
    """AV2's Sim(2) convention: pixel = s (p_city + t); array[row = y, col = x] equals lane z."""
    for log in log_dirs:
        sim2 = json.loads(next((log / "map").glob("*___img_Sim2_city.json")).read_text())
        grid = np.load(next((log / "map").glob("*_ground_height_surface____*.npy"))).astype(np.float64)
        m = read_map(log)
        pts = np.concatenate([ln.left_boundary for ln in m.lane_segments.values()])
        pix = (sim2["s"] * (pts[:, :2] + np.array(sim2["t"]))).astype(np.int64)
        ok = (pix[:, 0] >= 0) & (pix[:, 1] >= 0) & (pix[:, 0] < grid.shape[1]) & (pix[:, 1] < grid.shape[0])
        assert ok.sum() > 20
        z = grid[pix[ok, 1], pix[ok, 0]]
        assert np.max(np.abs(z - pts[ok, 2])) < 0.15  # 0.3 m cells on <= 8 % grades, float16 at ~100 m
