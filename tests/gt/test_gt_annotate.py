"""Per-keyframe annotation on hand-made maps: clipping into pieces, topology between kept pieces."""

from __future__ import annotations

import numpy as np

from topomask.av2 import SE3
from topomask.gt import RANGES
from topomask.gt.annotate import LogAnnotator

from .helpers import lane, make_map


def _annotate(amap, pose=None):
    return LogAnnotator(amap, RANGES["r50"]).annotate(pose or SE3.identity())


def test_successor_inside_the_box_gives_an_edge_and_dangling_ids_are_ignored() -> None:
    amap = make_map(
        lane(1, [[-40, 2], [0, 2]], [[-40, -2], [0, -2]], successors=[2, 3], intersection=False),
        lane(2, [[0, 2], [20, 2]], [[0, -2], [20, -2]], predecessors=[1], successors=[404]),
        lane(3, [[0, 2], [20, 12]], [[0, -2], [20, 8]], predecessors=[1], intersection=True),
    )
    ann = _annotate(amap)
    lanes = ann["lane_centerline"]
    assert len(lanes) == 3 and [ln["id"] for ln in lanes] == [0, 1, 2]
    assert [ln["is_intersection_or_connector"] for ln in lanes] == [False, False, True]
    np.testing.assert_array_equal(ann["topology_lclc"], [[0, 1, 1], [0, 0, 0], [0, 0, 0]])
    assert ann["topology_lcte"].shape == (3, 0) and ann["traffic_element"] == []
    np.testing.assert_allclose(lanes[0]["points"][[0, -1]], [[-40, 0, 0], [0, 0, 0]], atol=1e-5)
    steps = np.linalg.norm(np.diff(lanes[0]["points"], axis=0), axis=1)
    np.testing.assert_allclose(steps, 40 / 200, atol=1e-4)  # 201 points equally spaced


def test_a_lane_leaving_and_reentering_gives_two_unlinked_pieces() -> None:
    # A U-shaped lane from (10, 0) out to y = 40 (outside |y| <= 25) and back to (30, 0).
    left = [[10, 1.5], [10, 40], [30, 40], [30, 1.5]]
    right = [[8, 0], [8, 42], [32, 42], [32, 0]]
    ann = _annotate(make_map(lane(1, right, left)))
    lanes = ann["lane_centerline"]
    assert len(lanes) == 2
    assert not ann["topology_lclc"].any()
    for item in lanes:
        assert np.abs(item["points"][:, 1]).max() <= 25 + 1e-4
    assert np.isclose(lanes[0]["points"][-1, 1], 25, atol=1e-4) and np.isclose(lanes[1]["points"][0, 1], 25,
                                                                                   atol=1e-4)


def test_a_chain_cut_by_the_box_edge_has_no_successor_in_the_frame() -> None:
    amap = make_map(
        lane(1, [[0, 2], [60, 2]], [[0, -2], [60, -2]], successors=[2, 99]),  # a fork: not merged
        lane(2, [[60, 2], [60, 40]], [[60, -2], [64, 40]], predecessors=[1]),
    )
    ann = _annotate(amap)
    assert len(ann["lane_centerline"]) == 1 and not ann["topology_lclc"].any()
    # Moving the ego 20 m forward brings the joint inside: now the two lanes are linked.
    moved = _annotate(amap, SE3(np.eye(3), np.array([20.0, 0, 0])))
    assert moved["topology_lclc"].sum() == 1


def test_points_are_in_the_ego_frame() -> None:
    amap = make_map(lane(1, [[100, 52, 5], [100, 72, 6]], [[104, 52, 5], [104, 72, 6]]))
    yaw = np.pi / 2  # ego at (102, 50) facing +y of the city
    pose = SE3(np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]),
               np.array([102.0, 50.0, 4.0]))
    pts = _annotate(amap, pose)["lane_centerline"][0]["points"]
    np.testing.assert_allclose(pts[[0, -1]], [[2, 0, 1], [22, 0, 2]], atol=1e-4)
