"""The AV2 reader on the real logs in ../shared/data and on broken copies of them."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.feather as feather
import pytest

from topomask.av2 import (
    RING_CAMERAS,
    Av2FormatError,
    SensorLog,
    compute_midpoint_line,
    find_map_file,
    read_calibration,
    read_lidar_sweep,
    read_map,
    read_poses,
)

EXPECTED = {  # log id -> (city, lane segments, drivable areas, ped crossings), counted in the map JSONs
    "7fab2350-7eaf-3b7e-a39d-6937a4c1bede": ("PIT", 183, 13, 11),
    "adcf7d18-0510-35b0-a2fa-b4cea13a6d76": ("PIT", 199, 8, 11),
    "3b3570b4-7b0b-3268-a571-b0889dbf40b6": ("MIA", 150, 5, 6),
    "3bffdcff-c3a7-38b6-a0f2-64196d130958": ("PIT", 211, 15, 14),
}


def test_finds_the_four_real_logs(real_logs: dict[str, Path]) -> None:
    assert sorted(real_logs) == sorted(EXPECTED)


def test_read_map_matches_the_json(real_logs: dict[str, Path]) -> None:
    for log_id, log_dir in real_logs.items():
        amap = read_map(log_dir)
        assert (amap.city_name, len(amap.lane_segments), len(amap.drivable_areas),
                len(amap.pedestrian_crossings)) == EXPECTED[log_id]
        raw = json.loads(find_map_file(log_dir).read_text())
        for key, rec in raw["lane_segments"].items():
            lane = amap.lane_segments[int(key)]
            assert lane.left_boundary.dtype == np.float64 and lane.left_boundary.shape[1] == 3
            np.testing.assert_array_equal(lane.left_boundary[:, 2], [p["z"] for p in rec["left_lane_boundary"]])
            np.testing.assert_array_equal(lane.right_boundary[:, 0], [p["x"] for p in rec["right_lane_boundary"]])
            assert lane.successors == rec["successors"] and lane.predecessors == rec["predecessors"]
            assert lane.left_neighbor_id == rec["left_neighbor_id"]
            assert lane.right_mark_type == rec["right_lane_mark_type"]
            assert lane.lane_type in {"VEHICLE", "BIKE", "BUS"}
        for edge1, edge2 in amap.pedestrian_crossings.values():
            assert edge1.shape == edge2.shape == (2, 3)


def test_known_facts_of_log_7fab(calibrated_log: Path) -> None:
    lanes = read_map(calibrated_log).lane_segments.values()
    assert sum(ln.lane_type == "VEHICLE" for ln in lanes) == 163
    assert sum(ln.is_intersection for ln in lanes) == 73
    ids = {ln.id for ln in lanes}
    dangling = sum(s not in ids for ln in lanes for s in ln.successors)
    # successor references leaving the cropped map (docs/reference/data-formats.md, "Argoverse 2 maps")
    assert dangling == 21


def test_real_midlines_lie_between_the_boundaries(calibrated_log: Path) -> None:
    for lane in read_map(calibrated_log).lane_segments.values():
        center, width = compute_midpoint_line(lane.left_boundary, lane.right_boundary)
        assert center.shape == (10, 3)
        assert 1.0 < width < 12.0
        np.testing.assert_allclose(center[0], (lane.left_boundary[0] + lane.right_boundary[0]) / 2)


def test_poses_are_sorted_rigid_and_looked_up_by_time(real_logs: dict[str, Path]) -> None:
    for log_dir in real_logs.values():
        poses = read_poses(log_dir)
        assert poses.timestamps_ns.dtype == np.int64 and np.all(np.diff(poses.timestamps_ns) > 0)
        assert 2600 < len(poses) < 2800
        np.testing.assert_allclose(np.einsum("tij,tkj->tik", poses.rotation, poses.rotation),
                                   np.broadcast_to(np.eye(3), poses.rotation.shape), atol=1e-9)
        i = 100
        exact = poses.at(int(poses.timestamps_ns[i]))
        np.testing.assert_array_equal(exact.translation, poses.translation[i])
        near = poses.at(int(poses.timestamps_ns[i]) + 1)
        np.testing.assert_array_equal(near.translation, poses.translation[i])
        np.testing.assert_array_equal(poses.at(0).translation, poses.translation[0])
        np.testing.assert_array_equal(poses.at(2**62).translation, poses.translation[-1])


def test_calibration_of_the_ring_cameras(calibrated_log: Path) -> None:
    calib = read_calibration(calibrated_log)
    assert set(RING_CAMERAS) <= set(calib)
    assert len(calib) == 11
    front = calib["ring_front_center"]
    assert (front.width, front.height) == (1550, 2048)
    assert front.K[0, 0] == pytest.approx(1776.04, abs=0.01) and front.K[2, 2] == 1.0
    assert front.distortion.shape == (3,)
    np.testing.assert_allclose(front.ego_SE3_sensor.translation, [1.635018, 0.002676, 1.397967], atol=1e-6)
    # The camera looks forward: its optical axis (+z in the camera frame) is the ego +x axis.
    np.testing.assert_allclose(front.ego_SE3_sensor.rotation @ [0, 0, 1], [1, 0, 0], atol=0.05)
    for cam in RING_CAMERAS[:3] + RING_CAMERAS[4:]:
        assert (calib[cam].width, calib[cam].height) == (2048, 1550)
    assert not calib["up_lidar"].is_camera


def test_sensor_log_indexes_lidar_and_reads_sweeps(calibrated_log: Path) -> None:
    log = SensorLog(calibrated_log)
    assert log.city_name == "PIT" and log.log_id == calibrated_log.name
    stamps = log.lidar_timestamps()
    np.testing.assert_array_equal(stamps, [315966265259836000, 315966265360032000])
    sweep = read_lidar_sweep(log.lidar_path(stamps[0]))
    assert sweep.dtype == np.float32 and sweep.shape == (99229, 4)
    assert sweep[:, 3].min() >= 0 and sweep[:, 3].max() <= 255
    assert np.median(np.linalg.norm(sweep[:, :2], axis=1)) < 50
    assert log.camera_timestamps("ring_front_center").size == 0  # no images in the test data
    assert log.camera_path("ring_front_center", 5).name == "5.jpg"


@pytest.fixture()
def log_copy(tmp_path: Path, calibrated_log: Path) -> Path:
    dst = tmp_path / calibrated_log.name
    shutil.copytree(calibrated_log, dst, ignore=shutil.ignore_patterns("lidar"))
    return dst


def test_missing_map_names_log_and_folder(log_copy: Path) -> None:
    for f in (log_copy / "map").glob("log_map_archive_*.json"):
        f.unlink()
    with pytest.raises(Av2FormatError, match=f"log {log_copy.name}: .*map: no map file") as err:
        read_map(log_copy)
    assert isinstance(err.value, ValueError)


def test_malformed_map_json_names_the_file(log_copy: Path) -> None:
    path = find_map_file(log_copy)
    path.write_text(path.read_text()[:1000])
    with pytest.raises(Av2FormatError, match=rf"{log_copy.name}.*{path.name}: malformed JSON"):
        read_map(log_copy)


def test_wrong_field_names_lane_and_field(log_copy: Path) -> None:
    path = find_map_file(log_copy)
    doc = json.loads(path.read_text())
    key = next(iter(doc["lane_segments"]))
    doc["lane_segments"][key]["left_lane_boundary"] = [{"x": 1.0, "y": 2.0}]
    path.write_text(json.dumps(doc))
    with pytest.raises(Av2FormatError, match=rf"lane_segments\[{key}\]\.left_lane_boundary: expected"):
        read_map(log_copy)


def test_missing_poses_and_missing_column(log_copy: Path) -> None:
    pose_file = log_copy / "city_SE3_egovehicle.feather"
    table = feather.read_table(pose_file).drop_columns(["qz"])
    feather.write_feather(table, pose_file)
    with pytest.raises(Av2FormatError, match=r"missing column\(s\) \['qz'\]"):
        read_poses(log_copy)
    pose_file.unlink()
    with pytest.raises(Av2FormatError, match=f"log {log_copy.name}: .*city_SE3_egovehicle.feather: file not found"):
        read_poses(log_copy)


def test_lidar_columns_are_validated(tmp_path: Path) -> None:
    path = tmp_path / "1.feather"
    feather.write_feather(pa.table({"x": [1.0], "y": [2.0], "z": [3.0]}), path)
    with pytest.raises(Av2FormatError, match="intensity"):
        read_lidar_sweep(path)
