"""Optional equality check against the official ``av2`` package (skipped where it is not installed).

``av2`` is not a dependency (it pins opencv-python, which clashes with opencv-python-headless). To run
these, make a side venv that sees the project's packages and add only av2::

    python3 -m venv .cache/av2-venv
    PTH=.cache/av2-venv/lib/python3.11/site-packages/main.pth
    .venv/bin/python -c "import site; print(site.getsitepackages()[0])" > $PTH && echo "$PWD/src" >> $PTH
    .cache/av2-venv/bin/pip install --no-deps av2==0.3.6 && .cache/av2-venv/bin/pip install universal-pathlib
    .cache/av2-venv/bin/python -m pytest tests/av2/test_av2_crosscheck.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from topomask.av2 import compute_midpoint_line, interp_arc, read_map, read_poses


def test_map_and_centerlines_match_av2(real_logs: dict[str, Path]) -> None:
    map_api = pytest.importorskip("av2.map.map_api")
    av2_interp = pytest.importorskip("av2.geometry.interpolate")
    from av2.utils.io import read_city_SE3_ego

    for log_dir in real_logs.values():
        theirs = map_api.ArgoverseStaticMap.from_map_dir(log_dir / "map", build_raster=False)
        ours = read_map(log_dir)
        assert set(theirs.vector_lane_segments) == set(ours.lane_segments)
        for lane_id, lane in ours.lane_segments.items():
            np.testing.assert_allclose(theirs.get_lane_segment_centerline(lane_id),
                                       compute_midpoint_line(lane.left_boundary, lane.right_boundary)[0], atol=1e-9)
            assert theirs.get_lane_segment_successor_ids(lane_id) == lane.successors
            np.testing.assert_allclose(av2_interp.interp_arc(25, lane.left_boundary),
                                       interp_arc(25, lane.left_boundary), atol=1e-9)
        poses = read_poses(log_dir)
        theirs_poses = read_city_SE3_ego(log_dir)
        ts = int(poses.timestamps_ns[7])
        np.testing.assert_allclose(theirs_poses[ts].rotation, poses.at(ts).rotation, atol=1e-12)


def test_calibration_and_lidar_match_av2(calibrated_log: Path) -> None:
    io = pytest.importorskip("av2.utils.io")
    from topomask.av2 import SensorLog, read_calibration, read_lidar_sweep

    theirs = io.read_ego_SE3_sensor(calibrated_log)
    ours = read_calibration(calibrated_log)
    assert set(theirs) == set(ours)
    for name, pose in theirs.items():
        np.testing.assert_allclose(ours[name].ego_SE3_sensor.rotation, pose.rotation, atol=1e-12)
        np.testing.assert_allclose(ours[name].ego_SE3_sensor.translation, pose.translation, atol=1e-12)
    log = SensorLog(calibrated_log)
    path = log.lidar_path(log.lidar_timestamps()[0])
    sweep = read_lidar_sweep(path)
    np.testing.assert_allclose(sweep[:, :3], io.read_lidar_sweep(path, attrib_spec="xyz"), atol=1e-6)
    np.testing.assert_array_equal(sweep[:, 3], io.read_feather(path)["intensity"].to_numpy())
