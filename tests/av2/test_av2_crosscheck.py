"""Equality check against the official ``av2`` package, in a side venv (skipped where av2 is not installed,
except under ``TOPOMASK_REQUIRE_AV2=1``, where a missing av2 or missing real logs fail).

``av2`` is not a dependency (it pins opencv-python, which clashes with opencv-python-headless). The side
venv sees the project's packages and adds only av2 (``.ci/run`` builds it and runs these there)::

    .venv/bin/python benchmarks/setup_side_venvs.py av2
    TOPOMASK_REQUIRE_AV2=1 .cache/av2-venv/bin/python -m pytest -n 0 tests/av2/test_av2_crosscheck.py

which does, by hand::

    python3 -m venv .cache/av2-venv
    PTH=.cache/av2-venv/lib/python3.11/site-packages/main.pth
    .venv/bin/python -c "import site; print(site.getsitepackages()[0])" > $PTH && echo "$PWD/src" >> $PTH
    .cache/av2-venv/bin/pip install --no-deps av2==0.3.6 && .cache/av2-venv/bin/pip install universal-pathlib
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from tests.av2.conftest import AV2_TESTDATA
from topomask.av2 import compute_midpoint_line, interp_arc, read_map, read_poses

REQUIRE_AV2 = os.environ.get("TOPOMASK_REQUIRE_AV2") == "1"
"""Set by ``.ci/run`` in the av2 side venv: there a missing av2 or missing real logs are failures."""


def av2_module(name: str) -> ModuleType:
    """Import ``name`` from av2: a plain import under :data:`REQUIRE_AV2`, else skip where av2 is missing."""
    if REQUIRE_AV2:
        return importlib.import_module(name)
    return pytest.importorskip(name, reason="av2 is not installed (see this module's docstring for its side venv)")


@pytest.fixture
def logs(request: pytest.FixtureRequest) -> dict[str, Path]:
    """The real logs (``real_logs``); their absence fails under :data:`REQUIRE_AV2` instead of skipping."""
    if REQUIRE_AV2 and not AV2_TESTDATA.is_dir():
        pytest.fail(f"TOPOMASK_REQUIRE_AV2=1 but the real AV2 test logs are not at {AV2_TESTDATA}")
    return request.getfixturevalue("real_logs")


@pytest.fixture
def calibrated(logs: dict[str, Path], calibrated_log: Path) -> Path:
    """``calibrated_log``, after :func:`logs` has checked that the logs are there."""
    return calibrated_log


def test_map_and_centerlines_match_av2(logs: dict[str, Path]) -> None:
    map_api = av2_module("av2.map.map_api")
    av2_interp = av2_module("av2.geometry.interpolate")
    read_city_SE3_ego = av2_module("av2.utils.io").read_city_SE3_ego

    for log_dir in logs.values():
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


def test_calibration_and_lidar_match_av2(calibrated: Path) -> None:
    io = av2_module("av2.utils.io")
    from topomask.av2 import SensorLog, read_calibration, read_lidar_sweep

    theirs = io.read_ego_SE3_sensor(calibrated)
    ours = read_calibration(calibrated)
    assert set(theirs) == set(ours)
    for name, pose in theirs.items():
        np.testing.assert_allclose(ours[name].ego_SE3_sensor.rotation, pose.rotation, atol=1e-12)
        np.testing.assert_allclose(ours[name].ego_SE3_sensor.translation, pose.translation, atol=1e-12)
    log = SensorLog(calibrated)
    path = log.lidar_path(log.lidar_timestamps()[0])
    sweep = read_lidar_sweep(path)
    np.testing.assert_allclose(sweep[:, :3], io.read_lidar_sweep(path, attrib_spec="xyz"), atol=1e-6)
    np.testing.assert_array_equal(sweep[:, 3], io.read_feather(path)["intensity"].to_numpy())
