"""An OpenLane-V2 release on disk (:mod:`topomask.gt.release`): layout detection, info-tree collection, geographic
re-splits and our official-layout writer, on small releases written here."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from topomask.gt import read_collection
from topomask.gt.formats import OpenLaneFormatError, write_collection
from topomask.gt.release import (
    ReleaseLayoutError,
    ReleaseSplitError,
    collect_info_tree,
    detect_layout,
    release_collections,
    resplit,
    split_file_for,
    write_release_tree,
)

CAMERA = "ring_front_center"
SEGMENTS = {"train": ["00492", "00556"], "val": ["10000"], "test": ["20000"]}


def _frame(segment: str, ts: int, annotated: bool = True, lanes: int = 2) -> dict:
    frame = {
        "version": "v2.0", "segment_id": segment, "timestamp": ts,
        "meta_data": {"source": "argoverse2", "source_id": f"log-{segment}"},
        "sensor": {CAMERA: {"image_path": f"src/{segment}/{ts}.jpg",
                            "extrinsic": {"rotation": np.eye(3), "translation": np.array([1.6, 0.0, 1.4])},
                            "intrinsic": {"K": np.array([[1777.5, 0, 777.8], [0, 1777.5, 1016.3], [0, 0, 1]]),
                                          "distortion": np.zeros(3)}}},
        "pose": {"rotation": np.eye(3), "translation": np.array([float(ts % 1000), 0.0, 0.0])},
    }
    if annotated:
        x = np.linspace(-40.0, 40.0, 201)
        frame["annotation"] = {
            "lane_centerline": [{"id": i, "points": np.stack([x, np.full(201, 3.5 * i), np.zeros(201)], 1)
                                 .astype(np.float32), "is_intersection_or_connector": False} for i in range(lanes)],
            "traffic_element": [], "topology_lclc": np.zeros((lanes, lanes), np.int8),
            "topology_lcte": np.zeros((lanes, 0), np.int8)}
    return frame


def _release(tmp_path: Path, annotate_test: bool = False) -> Path:
    """A release tree of two frames per segment, written by :func:`write_release_tree` (images linked)."""
    data_root = tmp_path / "data"
    frames = []
    for part, segments in SEGMENTS.items():
        for segment in segments:
            for k in range(2):
                ts = 315970276749927222 + 500_000_000 * k + int(segment)
                image = data_root / "src" / segment / f"{ts}.jpg"
                image.parent.mkdir(parents=True, exist_ok=True)
                image.write_bytes(b"jpeg")
                frames.append((part, _frame(segment, ts, annotated=part != "test" or annotate_test)))
    return write_release_tree(tmp_path / "release", frames, data_root)


def test_the_writer_follows_the_official_layout_and_links_the_images(tmp_path: Path) -> None:
    root = _release(tmp_path)
    infos = sorted(p.relative_to(root).as_posix() for p in root.glob("*/*/info/*.json"))
    assert len(infos) == 8 and infos[0].startswith("test/20000/info/")
    doc = json.loads(next((root / "train" / "00492" / "info").glob("*.json")).read_text())
    rel = doc["sensor"][CAMERA]["image_path"]
    assert rel == f"train/00492/image/{CAMERA}/{doc['timestamp']}.jpg"
    assert (root / rel).is_symlink() and (root / rel).read_bytes() == b"jpeg"
    data_dict = json.loads((root / "data_dict_subset_A.json").read_text())
    assert sorted(data_dict["train"]) == ["00492", "00556"] and len(data_dict["val"]["10000"]) == 2


def test_layout_errors_name_the_root_and_the_expected_layout(tmp_path: Path) -> None:
    with pytest.raises(ReleaseLayoutError, match=r"data.root=.*/nowhere: no such folder; expected .*"
                                                 r"data_dict_subset_A_\{train,val\}.pkl"):
        detect_layout(tmp_path / "nowhere")
    (tmp_path / "wrong" / "images").mkdir(parents=True)
    with pytest.raises(ReleaseLayoutError, match=r"wrong is not an OpenLane-V2 release \(it holds \['images'\], "
                                                 r"pickles for no part, info trees for no part\)"):
        detect_layout(tmp_path / "wrong")
    root = _release(tmp_path)
    layout = detect_layout(root)
    assert layout.kind == "info_tree" and layout.info_parts == ("train", "val", "test") and not layout.pickles


def test_info_tree_is_collected_with_the_devkit_point_intervals_and_reused(tmp_path: Path) -> None:
    layout = detect_layout(_release(tmp_path))
    paths = collect_info_tree(layout, ("train", "val", "test"), tmp_path / "cache", "id-1", progress=False)
    train, val, test = (read_collection(paths[p]) for p in ("train", "val", "test"))
    assert {k[0] for k in train} == {"train"} and len(train) == 4 and len(val) == 2 and len(test) == 2
    assert next(iter(train.values()))["annotation"]["lane_centerline"][0]["points"].shape == (201, 3)
    assert next(iter(val.values()))["annotation"]["lane_centerline"][0]["points"].shape == (11, 3)
    assert all("annotation" not in frame for frame in test.values())
    assert next(iter(val.values()))["pose"]["rotation"].dtype == np.float64
    stamp = paths["train"].stat().st_mtime_ns
    again = collect_info_tree(layout, ("train",), tmp_path / "cache", "id-1", progress=False)
    assert again == {"train": paths["train"]}
    assert paths["train"].stat().st_mtime_ns == stamp
    collect_info_tree(layout, ("train",), tmp_path / "cache", "id-2", progress=False)
    assert paths["train"].stat().st_mtime_ns != stamp


def test_a_train_frame_without_annotation_is_named(tmp_path: Path) -> None:
    root = _release(tmp_path)
    info = next((root / "val" / "10000" / "info").glob("*.json"))
    doc = json.loads(info.read_text())
    del doc["annotation"]
    info.write_text(json.dumps(doc))
    with pytest.raises(OpenLaneFormatError, match=rf"{info}: field 'annotation' is missing .*every val frame"):
        collect_info_tree(detect_layout(root), ("val",), tmp_path / "cache", "id", progress=False)


def test_release_pickles_win_over_the_info_tree(tmp_path: Path) -> None:
    root = _release(tmp_path)
    for part in ("train", "val"):
        write_collection(root / f"data_dict_subset_A_{part}.pkl", {(part, "1", "2"): _frame("1", 2)})
    layout = detect_layout(root)
    assert layout.kind == "pickles"
    paths = release_collections(layout, ("train", "val", "test"), tmp_path / "cache", "id", progress=False)
    assert paths["train"] == root / "data_dict_subset_A_train.pkl"
    assert paths["test"] == tmp_path / "cache" / "data_dict_subset_A_test.pkl"


def _split_file(path: Path, assignment: dict[str, list[str]], root: Path) -> Path:
    frames = {seg: sorted(p.name for p in root.glob(f"*/{seg}/info/*.json")) for segs in assignment.values()
              for seg in segs}
    path.write_text(json.dumps({part: {seg: frames[seg] for seg in segs} for part, segs in assignment.items()},
                               indent=4))
    return path


def test_resplit_reassigns_whole_segments_across_release_parts(tmp_path: Path) -> None:
    root = _release(tmp_path, annotate_test=True)
    paths = collect_info_tree(detect_layout(root), ("train", "val", "test"), tmp_path / "cache", "id",
                              progress=False)
    split = _split_file(tmp_path / "farA.json", {"train": ["10000", "20000"], "val": ["00492"], "test": []}, root)
    collections, stats = resplit(paths, split, "farA")
    assert sorted(collections) == ["train", "val"]
    assert sorted({k[1] for k in collections["train"]}) == ["10000", "20000"]
    assert {k[:2] for k in collections["val"]} == {("val", "00492")}
    assert stats["parts"] == {"train": {"segments": 2, "frames": 4}, "val": {"segments": 1, "frames": 2}}
    assert stats["from_release"] == {"train": {"test": 2, "val": 2}, "val": {"train": 2}}
    val_lane = next(iter(collections["val"].values()))["annotation"]["lane_centerline"][0]["points"]
    assert val_lane.shape == (11, 3)  # a release train frame (201 points) evaluated at 11


def test_resplit_names_frames_the_release_lacks_or_without_annotation(tmp_path: Path) -> None:
    root = _release(tmp_path)
    paths = collect_info_tree(detect_layout(root), ("train", "val", "test"), tmp_path / "cache", "id",
                              progress=False)
    unannotated = _split_file(tmp_path / "near.json", {"train": ["00492", "20000"], "val": ["10000"]}, root)
    with pytest.raises(ReleaseSplitError, match=r"lists 2 frames without annotation \(first: \['train/20000/.*"
                                                r"release part test.*openlanev2_sA_test_anno.zip"):
        resplit(paths, unannotated, "near")
    doc = json.loads(unannotated.read_text())
    doc["train"] = {"00492": doc["train"]["00492"], "99999": ["315970276749927222.json"]}
    unannotated.write_text(json.dumps(doc))
    with pytest.raises(ReleaseSplitError, match=r"lists 1 frames the release lacks \(first: "
                                                r"\['train/99999/315970276749927222'\]\)"):
        resplit(paths, unannotated, "near")


def test_a_geographic_split_takes_its_file_from_the_split_folder_unless_one_is_given() -> None:
    assert split_file_for("farB", None, "/splits") == "/splits/data_dict_subset_A_farB.json"
    assert split_file_for("farB", "/mine.json", "/splits") == "/mine.json"
    assert split_file_for("original", None, "/splits") is None
    assert split_file_for("near", None, None) is None
