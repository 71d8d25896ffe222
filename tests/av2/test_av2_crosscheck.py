"""Optional equality check against the official ``av2`` package (skipped where it is not installed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from topomask.av2 import compute_midpoint_line, interp_arc, read_map, read_poses


def test_map_and_centerlines_match_av2(real_logs: dict[str, Path]) -> None:
    map_api = pytest.importorskip("av2.map.map_api")
    av2_interp = pytest.importorskip("av2.geometry.interpolate")
    from av2.geometry.se3 import SE3 as Av2SE3  # noqa: F401  (import proves the geometry module is usable)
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
