"""The empty / constant / retrieval baselines (topomask.baselines) on hand-made OpenLane-V2 frames,
scored with the real evaluator."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from topomask.baselines import (
    BaselineInputError,
    BaselineUnavailable,
    constant_submission,
    empty_submission,
    retrieval_submission,
    search_constant,
    transfer,
)
from topomask.gt.ranges import get_range
from topomask.metrics import evaluate, evaluate_modes

BOX = get_range("r50")
MODES = ("v1.1", "remapped", "fixed")


def rotation(yaw: float, pitch: float = 0.0, roll: float = 0.0) -> np.ndarray:
    cz, sz, cy, sy, cx, sx = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    return rz @ ry @ rx


def line(start: tuple[float, float], end: tuple[float, float], n: int = 201) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[:, None]
    a, b = np.array([*start, 0.0]), np.array([*end, 0.0])
    return (a + t * (b - a)).astype(np.float32)


def arc(radius: float, start: float, sweep: float, centre: tuple[float, float], n: int = 201) -> np.ndarray:
    """Points evenly spaced in angle (so in arc length) on a circle, z = 0.3."""
    angle = start + np.linspace(0.0, sweep, n)
    pts = np.stack([centre[0] + radius * np.cos(angle), centre[1] + radius * np.sin(angle),
                    np.full(n, 0.3)], axis=1)
    return pts.astype(np.float32)


def frame(key: tuple[str, str, str], lanes: list[np.ndarray], topology: np.ndarray | None = None,
          city: str | None = "CTY", pose: tuple[np.ndarray, np.ndarray] | None = None) -> dict:
    n = len(lanes)
    r, t = pose if pose is not None else (np.eye(3), np.zeros(3))
    meta = {"source": "test", "source_id": key[1]} | ({"city": city} if city else {})
    return {
        "segment_id": key[1], "timestamp": int(key[2]), "meta_data": meta,
        "pose": {"rotation": np.asarray(r, dtype=np.float64), "translation": np.asarray(t, dtype=np.float64)},
        "annotation": {
            "lane_centerline": [{"id": i, "points": p, "is_intersection_or_connector": False}
                                for i, p in enumerate(lanes)],
            "traffic_element": [],
            "topology_lclc": (np.zeros((n, n), np.int8) if topology is None else topology.astype(np.int8)),
            "topology_lcte": np.zeros((n, 0), np.int8),
        },
    }


def as_val(f: dict) -> dict:
    """A val GT frame from a train-style frame: every 20th point (201 -> 11), as preprocess.py does."""
    out = dict(f)
    ann = dict(f["annotation"])
    ann["lane_centerline"] = [{**item, "points": item["points"][::20]} for item in ann["lane_centerline"]]
    out["annotation"] = ann
    return out


def predicted(sub: dict, key: tuple) -> tuple[list[np.ndarray], np.ndarray]:
    pred = sub["results"][key]["predictions"]
    return [item["points"] for item in pred["lane_centerline"]], pred["topology_lclc"]


# Two-lane road through the ego and a successor lane; the lanes the constant search should prefer.
ROAD = [line((-40, 0), (30, 0)), line((-40, 3.5), (30, 3.5)), line((30, 0), (45, 0))]
ROAD_TOPOLOGY = np.array([[0, 0, 1], [0, 0, 0], [0, 0, 0]])


def test_empty_scores_zero_on_every_detection_metric() -> None:
    gt = {("val", "s", str(i)): as_val(frame(("val", "s", str(i)), ROAD, ROAD_TOPOLOGY)) for i in range(3)}
    sub = empty_submission(gt)
    assert set(sub["results"]) == set(gt)
    assert all(not p["predictions"]["lane_centerline"] for p in sub["results"].values())
    for mode, result in evaluate_modes(gt, sub, MODES).items():
        assert result["frames"] == 3, mode
        for metric in ("DET_l", "DET_l_ch", "TOP_ll", "OLS_l"):
            assert result[metric] == 0.0, (mode, metric)


def test_constant_picks_the_candidate_that_scores_best_on_the_training_frames() -> None:
    # Sorted segments a, b, c, d, e, f: candidates come from a, c, e; scored frames from b, d, f.
    near_road = [line((-40, 0.4), (30, 0.4)), line((-40, 3.9), (30, 3.9)), line((30, 0.4), (45, 0.4))]
    half_road = [line((-40, 0), (30, 0))]
    far_lanes = [line((-40, 20), (30, 20)), line((-40, -20), (30, -20))]
    train = {}
    for seg, lanes in (("a", half_road), ("c", near_road), ("e", far_lanes)):
        for t in range(2):
            key = ("train", seg, str(100 + t))
            train[key] = frame(key, lanes, ROAD_TOPOLOGY if len(lanes) == 3 else None)
    for seg in ("b", "d", "f"):
        for t in range(4):
            key = ("train", seg, str(200 + t))
            train[key] = frame(key, ROAD, ROAD_TOPOLOGY)
    choice = search_constant(train, candidates=6, scored_frames=12)
    assert len(choice.scores) == 6 and len(choice.scored_keys) == 12
    assert {k[1] for k in choice.scored_keys} == {"b", "d", "f"}
    scores = {tuple(key)[1]: (det, ols) for key, det, ols in choice.scores}
    assert choice.key == ("train", "c", "100")  # 0.4 m off every scored lane; of c's two equal frames the first
    assert scores["c"][0] > scores["a"][0] > scores["e"][0] == 0.0
    assert np.allclose(choice.lanes[0], near_road[0][::20]) and choice.topology[0, 2] == 1

    val = {("val", "v", str(i)): as_val(frame(("val", "v", str(i)), ROAD, ROAD_TOPOLOGY)) for i in range(2)}
    sub = constant_submission(val, choice)
    for key in val:
        lanes, topo = predicted(sub, key)
        assert len(lanes) == 3 and np.allclose(lanes[2], near_road[2][::20]) and topo[0, 2] == 1.0
    worse = constant_submission(val, type(choice)(("train", "e", "100"), [p[::20] for p in far_lanes],
                                                  np.zeros((2, 2), np.int8), [], []))
    assert evaluate(val, sub)["DET_l"] > 0.5 > evaluate(val, worse)["DET_l"] == 0.0


def test_constant_choice_survives_its_json_cache() -> None:
    train = {("train", s, str(t)): frame(("train", s, str(t)), ROAD if s == "b" else ROAD[:1], ROAD_TOPOLOGY
                                         if s == "b" else None) for s in ("a", "b") for t in range(3)}
    choice = search_constant(train, candidates=3, scored_frames=3)
    again = type(choice).from_json(choice.to_json())
    assert again.key == choice.key and again.scores == choice.scores and again.scored_keys == choice.scored_keys
    assert all(np.array_equal(a, b) for a, b in zip(again.lanes, choice.lanes))
    assert np.array_equal(again.topology, choice.topology)


def test_retrieval_at_a_train_pose_reproduces_its_gt() -> None:
    pose = (rotation(0.7, 0.02, -0.01), np.array([1200.0, -340.0, 12.0]))
    elsewhere = (rotation(-2.0), np.array([1500.0, 80.0, 11.0]))
    train_key, other_key = ("train", "t1", "1"), ("train", "t2", "2")
    train = {train_key: frame(train_key, ROAD, ROAD_TOPOLOGY, pose=pose),
             other_key: frame(other_key, [line((-30, -10), (30, -10))], pose=elsewhere)}
    val_key = ("val", "v1", "5")
    val = {val_key: as_val(frame(val_key, ROAD, ROAD_TOPOLOGY, pose=pose))}
    sub = retrieval_submission(val, train, BOX)
    lanes, topo = predicted(sub, val_key)
    assert len(lanes) == 3
    for got, want in zip(lanes, ROAD):
        assert np.abs(got - want[::20]).max() < 1e-3
    assert np.array_equal(topo, ROAD_TOPOLOGY)
    result = evaluate(val, sub, topology="v1.1")
    assert result["DET_l"] == pytest.approx(1.0, abs=1e-6) and result["TOP_ll"] == pytest.approx(1.0, abs=1e-6)
    assert sub["baseline"]["median_distance_m"] == pytest.approx(0.0) and sub["baseline"]["within_5m"] == 1.0


@settings(max_examples=40, deadline=None)
@given(
    yaw=st.floats(-np.pi, np.pi), pitch=st.floats(-0.05, 0.05), roll=st.floats(-0.05, 0.05),
    x=st.floats(-5e3, 5e3), y=st.floats(-5e3, 5e3), z=st.floats(-50, 50),
    dx=st.floats(-8, 8), dy=st.floats(-5, 5), dyaw=st.floats(-np.pi, np.pi),
)
def test_retrieval_moves_lanes_by_the_relative_pose(yaw, pitch, roll, x, y, z, dx, dy, dyaw) -> None:
    """The val ego sits at offset o, turned by Q = Rz(dyaw), in the train ego frame; whatever the world
    pose, a train-ego point p must land at Q^T (p - o) in the val ego frame."""
    r_train, t_train = rotation(yaw, pitch, roll), np.array([x, y, z])
    offset, q = np.array([dx, dy, 0.0]), rotation(dyaw)
    r_val, t_val = r_train @ q, t_train + r_train @ offset
    lanes = [arc(9.0, 0.2, 1.5, (1.0, -2.0)), line((-10, 1), (8, 4))]
    train_key, val_key = ("train", "t", "1"), ("val", "v", "1")
    train = {train_key: frame(train_key, lanes, np.array([[0, 1], [0, 0]]), pose=(r_train, t_train))}
    val = {val_key: frame(val_key, [], pose=(r_val, t_val))}
    got, topo = predicted(retrieval_submission(val, train, BOX), val_key)
    assert len(got) == 2 and topo[0, 1] == 1.0
    for points, lane in zip(got, lanes):
        expected = (lane[::20].astype(np.float64) - offset) @ q  # rows: Q^T (p - o)
        assert np.abs(points - expected).max() < 2e-3


def test_retrieval_clips_to_the_val_box_and_keeps_only_surviving_edges() -> None:
    lanes = [line((0, 0), (40, 0)), line((40, 0), (48, 0))]
    topology = np.array([[0, 1], [0, 0]])
    r = rotation(0.3)
    source = (r, np.array([10.0, 20.0, 0.0]))
    behind = (r, source[1] + r @ np.array([-20.0, 0.0, 0.0]))  # ego 20 m back: lanes at x = 20..68
    out, adjacency = transfer(lanes, topology, source, behind, BOX)
    assert len(out) == 1 and adjacency.shape == (1, 1) and adjacency.sum() == 0
    assert np.allclose(out[0][0], [20, 0, 0], atol=1e-3) and np.allclose(out[0][-1], [50, 0, 0], atol=1e-3)
    ahead = (r, source[1] + r @ np.array([10.0, 0.0, 0.0]))
    out, adjacency = transfer(lanes, topology, source, ahead, BOX)
    assert len(out) == 2 and adjacency[0, 1] == 1


def test_retrieval_without_a_train_frame_in_the_city_predicts_nothing() -> None:
    pose = (np.eye(3), np.array([5.0, 5.0, 0.0]))
    train = {("train", "t", "1"): frame(("train", "t", "1"), ROAD, ROAD_TOPOLOGY, city="AAA", pose=pose)}
    val = {("val", "v", "1"): as_val(frame(("val", "v", "1"), ROAD, ROAD_TOPOLOGY, city="AAA", pose=pose)),
           ("val", "w", "1"): as_val(frame(("val", "w", "1"), ROAD, ROAD_TOPOLOGY, city="BBB", pose=pose))}
    sub = retrieval_submission(val, train, BOX)
    assert len(predicted(sub, ("val", "v", "1"))[0]) == 3
    lanes, topo = predicted(sub, ("val", "w", "1"))
    assert lanes == [] and topo.shape == (0, 0)
    assert sub["baseline"]["frames_without_train_city"] == 1
    alone = {("val", "w", "1"): val[("val", "w", "1")]}
    with pytest.raises(BaselineUnavailable, match=r"city of a scored frame: scored cities \['BBB'\], training "
                                                  r"cities \['AAA'\]"):
        retrieval_submission(alone, train, BOX)


def test_baselines_the_data_cannot_give_say_why() -> None:
    """One training segment, no training frames: the constant and retrieval baselines cannot be made, and say so
    (the job leaves them out of its record with that reason)."""
    one_segment = {("train", "a", str(t)): frame(("train", "a", str(t)), ROAD, ROAD_TOPOLOGY) for t in range(4)}
    with pytest.raises(BaselineUnavailable, match=r"needs training frames of at least 2 segments .*got 1"):
        search_constant(one_segment)
    with pytest.raises(BaselineUnavailable, match="got 0"):
        search_constant({})
    val = {("val", "v", "1"): as_val(frame(("val", "v", "1"), ROAD, ROAD_TOPOLOGY))}
    with pytest.raises(BaselineUnavailable, match="retrieval baseline needs training frames, got none"):
        retrieval_submission(val, {}, BOX)
    assert issubclass(BaselineInputError, BaselineUnavailable)  # a frame without city or pose: left out too


def test_frames_without_pose_or_city_fail_naming_the_frame_and_field() -> None:
    train = {("train", "t", "1"): frame(("train", "t", "1"), ROAD, ROAD_TOPOLOGY)}
    no_pose = frame(("val", "v", "9"), ROAD)
    del no_pose["pose"]
    with pytest.raises(BaselineInputError, match=r"frame \('val', 'v', '9'\): pose"):
        retrieval_submission({("val", "v", "9"): no_pose}, train, BOX)
    bad_rotation = frame(("val", "v", "9"), ROAD)
    bad_rotation["pose"]["rotation"] = np.eye(2)
    with pytest.raises(BaselineInputError, match=r"frame \('val', 'v', '9'\): pose.rotation: expected finite"):
        retrieval_submission({("val", "v", "9"): bad_rotation}, train, BOX)
    with pytest.raises(BaselineInputError, match=r"frame \('val', 'v', '8'\): meta_data.city"):
        retrieval_submission({("val", "v", "8"): frame(("val", "v", "8"), ROAD, city=None)}, train, BOX)
    cityless = {("train", "t", "2"): frame(("train", "t", "2"), ROAD, city=None)}
    with pytest.raises(BaselineInputError, match=r"frame \('train', 't', '2'\): meta_data.city"):
        retrieval_submission({("val", "v", "1"): frame(("val", "v", "1"), ROAD)}, cityless, BOX)


def test_lane_divider_collections_swap_the_lane_key_and_resize_the_topology() -> None:
    from topomask.harness.stack import _with_lane_key

    pose = (rotation(1.0), np.array([50.0, 60.0, 0.0]))
    dividers = [{"id": 10 + i, "points": line((-30, y), (30, y)), "is_intersection_or_connector": False}
                for i, y in enumerate((-1.75, 1.75, 5.25, 8.75))]
    train = {("train", "t", "1"): frame(("train", "t", "1"), ROAD, ROAD_TOPOLOGY, pose=pose)}
    val = {("val", "v", "1"): as_val(frame(("val", "v", "1"), ROAD, ROAD_TOPOLOGY, pose=pose))}
    val[("val", "v", "1")]["annotation"]["lane_divider"] = [{**d, "points": d["points"][::20]} for d in dividers]
    train[("train", "t", "1")]["annotation"]["lane_divider"] = dividers
    for collection in (train, val):
        _with_lane_key(collection, "lane_divider")
    ann = val[("val", "v", "1")]["annotation"]
    assert len(ann["lane_centerline"]) == 4 and ann["topology_lclc"].shape == (4, 4)
    assert ann["topology_lcte"].shape == (4, 0) and not ann["topology_lclc"].any()
    result = evaluate(val, retrieval_submission(val, train, BOX))
    assert result["DET_l"] == pytest.approx(1.0, abs=1e-6)
