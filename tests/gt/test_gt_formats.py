"""OpenLane-V2 formats: info JSON, data_dict JSON, collections, the official-release reader, the spec check."""

from __future__ import annotations

import copy
import json
import pickle
from pathlib import Path

import numpy as np
import pytest

from topomask.gt import (
    OpenLaneFormatError,
    collect,
    read_collection,
    read_data_dict,
    read_info_json,
    read_openlane_release,
    validate_collection,
    write_collection,
    write_data_dict,
    write_info_json,
)
from topomask.gt.formats import dumps_portable, frame_to_json, info_json_path


def make_frame(segment: str = "10073", ts: int = 315966265249927216, lanes: int = 3) -> dict:
    rng = np.random.default_rng(ts % 1000)
    pts = [rng.uniform(-25, 25, (201, 3)).astype(np.float32) for _ in range(lanes)]
    topo = np.zeros((lanes, lanes), dtype=np.int8)
    if lanes > 1:
        topo[0, 1] = 1
    return {
        "version": "topomask-gt-1", "segment_id": segment, "timestamp": ts,
        "meta_data": {"source": "argoverse2", "source_id": "7fab2350-7eaf-3b7e-a39d-6937a4c1bede", "city": "PIT"},
        "sensor": {"ring_front_center": {
            "image_path": "log/sensors/cameras/ring_front_center/1.jpg",
            "extrinsic": {"rotation": np.eye(3), "translation": np.array([1.6, 0.0, 1.4])},
            "intrinsic": {"K": np.array([[1776.0, 0, 775], [0, 1776, 1024], [0, 0, 1]]),
                          "distortion": np.array([-0.25, -0.05, 0.1])}}},
        "pose": {"rotation": np.eye(3), "translation": np.array([5000.0, 2300.0, 70.0])},
        "lidar_path": None,
        "annotation": {
            "lane_centerline": [{"id": i, "points": p, "is_intersection_or_connector": i == 0}
                                for i, p in enumerate(pts)],
            "traffic_element": [], "topology_lclc": topo, "topology_lcte": np.zeros((lanes, 0), dtype=np.int8),
            "lane_divider": [{"id": lanes, "points": p[::-1].copy(), "is_intersection_or_connector": False}
                             for p in pts[:1]],
        },
    }


def test_info_json_round_trip(tmp_path: Path) -> None:
    frame = make_frame()
    path = write_info_json(tmp_path, frame)
    assert path == info_json_path(tmp_path, "10073", 315966265249927216)
    assert path.relative_to(tmp_path).as_posix() == "10073/info/315966265249927216.json"
    back = read_info_json(path)
    validate_collection({("val", "10073", "315966265249927216"): back}, points_per_line=201)
    for a, b in zip(back["annotation"]["lane_centerline"], frame["annotation"]["lane_centerline"]):
        np.testing.assert_allclose(a["points"], b["points"], atol=5e-5)  # 0.1 mm rounding
        assert a["is_intersection_or_connector"] == b["is_intersection_or_connector"]
    np.testing.assert_array_equal(back["annotation"]["topology_lclc"], frame["annotation"]["topology_lclc"])
    assert back["annotation"]["topology_lcte"].shape == (3, 0)
    assert back["meta_data"] == frame["meta_data"] and back["lidar_path"] is None
    np.testing.assert_array_equal(back["sensor"]["ring_front_center"]["intrinsic"]["K"],
                                  frame["sensor"]["ring_front_center"]["intrinsic"]["K"])


def test_empty_frame_round_trips_with_square_empty_topology(tmp_path: Path) -> None:
    back = read_info_json(write_info_json(tmp_path, make_frame(lanes=0)))
    assert back["annotation"]["topology_lclc"].shape == (0, 0)
    assert back["annotation"]["topology_lcte"].shape == (0, 0)


def test_data_dict_round_trip_and_errors(tmp_path: Path) -> None:
    dd = {"train": {"00001": [3, 1, 2]}, "val": {"10000": [5]}}
    path = write_data_dict(tmp_path / "dd.json", dd)
    doc = json.loads(path.read_text())
    assert doc == {"train": {"00001": ["3.json", "1.json", "2.json"]}, "val": {"10000": ["5.json"]}, "test": {}}
    assert read_data_dict(path) == {"train": {"00001": [3, 1, 2]}, "val": {"10000": [5]}, "test": {}}
    (tmp_path / "bad.json").write_text(json.dumps({"train": {"1": ["abc.json"]}}))
    with pytest.raises(OpenLaneFormatError, match=r"train/1: frame name 'abc\.json'"):
        read_data_dict(tmp_path / "bad.json")
    (tmp_path / "bad2.json").write_text(json.dumps({"training": {}}))
    with pytest.raises(OpenLaneFormatError, match="expected sections among"):
        read_data_dict(tmp_path / "bad2.json")


def test_real_openlane_split_file_parses(shared_data) -> None:
    dd = read_data_dict(shared_data[1])
    assert {p: len(s) for p, s in dd.items()} == {"train": 700, "val": 150, "test": 150}
    assert sum(len(v) for s in dd.values() for v in s.values()) == 32099


def test_collect_subsamples_eval_parts_and_keys_by_strings(tmp_path: Path) -> None:
    frames = [("train", make_frame("00001", 11)), ("val", make_frame("10000", 12)), ("test", make_frame("2", 13))]
    coll = collect(frames)
    assert list(coll) == [("train", "00001", "11"), ("val", "10000", "12"), ("test", "2", "13")]
    assert coll[("train", "00001", "11")]["annotation"]["lane_centerline"][0]["points"].shape == (201, 3)
    val = coll[("val", "10000", "12")]["annotation"]
    assert val["lane_centerline"][0]["points"].shape == (11, 3) and val["lane_divider"][0]["points"].shape == (11, 3)
    np.testing.assert_array_equal(val["lane_centerline"][1]["points"],
                                  frames[1][1]["annotation"]["lane_centerline"][1]["points"][::20])
    assert frames[1][1]["annotation"]["lane_centerline"][0]["points"].shape == (201, 3)  # input untouched
    for frame in coll.values():
        frame["meta_data"] = {"source": "argoverse2", "source_id": "7fab2350-7eaf-3b7e-a39d-6937a4c1bede"}
    path = write_collection(tmp_path / "c.pkl", coll)
    back = read_collection(path, cities={"7fab2350-7eaf-3b7e-a39d-6937a4c1bede": "PIT"})
    assert back.keys() == coll.keys()
    assert {f["meta_data"]["city"] for f in back.values()} == {"PIT"}
    assert b"numpy._core" not in path.read_bytes()  # loadable under the devkit's NumPy 1.23
    assert back[("val", "10000", "12")]["annotation"]["lane_centerline"][0]["points"].flags.writeable
    (tmp_path / "x.pkl").write_bytes(pickle.dumps({"a": 1}))
    with pytest.raises(OpenLaneFormatError, match="keyed by"):
        read_collection(tmp_path / "x.pkl")


def test_portable_pickles_keep_every_array_shape_and_dtype() -> None:
    arrays = [np.array(3.5), np.array(7, np.int8), np.arange(6.0).reshape(2, 3).T, np.zeros((0, 3), np.float32),
              np.eye(3)[:, ::2]]
    for array in arrays:
        back = pickle.loads(dumps_portable(array))
        assert back.shape == array.shape and back.dtype == array.dtype and np.array_equal(back, array), array.shape


@pytest.mark.parametrize(("change", "message"), [
    (lambda f: f["annotation"]["lane_centerline"][0].update(points=np.zeros((201, 3))), r"lane_centerline\[0\]"),
    (lambda f: f["annotation"].update(topology_lclc=np.zeros((2, 2), np.int8)), "topology_lclc: expected int8"),
    (lambda f: f["annotation"]["lane_divider"][0].update(id=0), r"lane_divider\[0\]\.id: expected ids unique"),
    (lambda f: f["pose"].update(rotation=[[1, 0, 0]]), r"pose\.rotation"),
    (lambda f: f.pop("meta_data"), "meta_data: expected the field"),
    (lambda f: f["annotation"]["lane_centerline"][1].update(is_intersection_or_connector=1), "a bool"),
])
def test_validation_names_frame_and_field(change, message) -> None:
    frame = copy.deepcopy(make_frame())
    change(frame)
    with pytest.raises(OpenLaneFormatError, match=message):
        validate_collection({("val", "10073", "315966265249927216"): frame})


def test_validation_checks_points_per_line() -> None:
    coll = collect([("val", make_frame())])
    validate_collection(coll, points_per_line=11)
    with pytest.raises(OpenLaneFormatError, match=r"expected float32 array \(201, 3\)"):
        validate_collection(coll, points_per_line=201)


def test_reads_an_official_style_release(tmp_path: Path) -> None:
    root = tmp_path / "OpenLane-V2"
    official = {k: v for k, v in frame_to_json(make_frame("10073", 7)).items() if k not in ("lidar_path", "version")}
    official["meta_data"].pop("city")
    official["annotation"].pop("lane_divider")
    official["annotation"]["lane_centerline"][0]["id"] = "1001"  # official ids may be strings
    path = info_json_path(root / "val", "10073", 7)
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(official))
    frames = read_openlane_release(root, {"val": {"10073": [7]}},
                                   cities={"7fab2350-7eaf-3b7e-a39d-6937a4c1bede": "PIT"})
    frame = frames[("val", "10073", "7")]
    assert frame["meta_data"]["city"] == "PIT"
    assert frame["annotation"]["lane_centerline"][0]["points"].dtype == np.float32
    validate_collection(frames, points_per_line=201)
    merged = read_openlane_release(root.parent / "elsewhere", {"val": {}}, folder={"val": "merged"})
    assert merged == {}
    with pytest.raises(OpenLaneFormatError, match="cannot read info JSON"):
        read_openlane_release(root, {"train": {"10073": [7]}})
