"""The miniature OpenLane-V2 release of ``tests/olv2_release.py``: its layout, field names and types against the
devkit's documented format, its calibration, its lanes, and the unmodified devkit reading it.

The devkit checks run in its side venv (``$TOPOMASK_DEVKIT_VENV``, default ``.cache/devkit-venv``), which
``tests.devkit.devkit_python`` builds where it is absent; they fail, never skip, where it cannot be built.
"""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests import olv2_release
from tests.devkit import devkit_python
from tests.olv2_release import (
    CAMERAS,
    DEFAULT_SEGMENTS,
    PARTS,
    ReleaseInfo,
    build_release,
    collect_pickles,
    made_up_timestamps,
    write_split_file,
)
from topomask.gt import read_collection

REAL_SIZES = {cam: ((1550, 2048) if cam == "ring_front_center" else (2048, 1550)) for cam in CAMERAS}  # (W, H)
UUID = re.compile(r"^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$")
FRAME_KEYS = ["version", "segment_id", "meta_data", "timestamp", "sensor", "pose", "annotation"]


@pytest.fixture(scope="module")
def release(tmp_path_factory: pytest.TempPathFactory) -> ReleaseInfo:
    """The default release at the real image sizes."""
    return build_release(tmp_path_factory.mktemp("olv2") / "OpenLane-V2")


def small_release(root: Path, seed: int, **kwargs) -> ReleaseInfo:
    return build_release(root, seed=seed, image_scale=0.05, **kwargs)


def frames(release: ReleaseInfo):
    """``(part, segment, timestamp, info JSON dict)`` of every frame of the release."""
    for part, segments in release.data_dict.items():
        for segment_id, stamps in segments.items():
            for ts in stamps:
                yield part, segment_id, ts, json.loads(release.info_path(part, segment_id, ts).read_text())


def is_matrix(value, rows: int, cols: int) -> bool:
    return (isinstance(value, list) and len(value) == rows
            and all(isinstance(r, list) and len(r) == cols and all(isinstance(v, float) for v in r) for r in value))


def is_vector(value, n: int) -> bool:
    return isinstance(value, list) and len(value) == n and all(isinstance(v, float) for v in value)


def test_layout_data_dict_and_real_image_sizes(release: ReleaseInfo) -> None:
    root = release.root
    assert release.cameras == tuple(REAL_SIZES) and release.image_sizes == REAL_SIZES
    assert {p: tuple(s) for p, s in release.data_dict.items()} == DEFAULT_SEGMENTS
    text = (root / "data_dict_subset_A.json").read_text()
    listing = json.loads(text)
    assert text == json.dumps(listing, indent=1)  # as upstream's data_dict_subset_A.json
    assert listing == {p: {s: [f"{ts}.json" for ts in stamps] for s, stamps in segs.items()}
                       for p, segs in release.data_dict.items()}
    assert sorted(p.name for p in root.iterdir()) == ["data_dict_subset_A.json", "test", "train", "val"]
    means = []
    for part, segments in release.data_dict.items():
        assert sorted(p.name for p in (root / part).iterdir()) == sorted(segments)
        for segment_id, stamps in segments.items():
            assert len(stamps) == 2 and all(len(ts) == 18 for ts in stamps)
            seg = root / part / segment_id
            assert sorted(p.name for p in seg.iterdir()) == ["image", "info"]
            assert sorted(p.name for p in (seg / "info").iterdir()) == sorted(f"{ts}.json" for ts in stamps)
            assert sorted(p.name for p in (seg / "image").iterdir()) == sorted(CAMERAS)
            for cam, (width, height) in REAL_SIZES.items():
                assert sorted(p.name for p in (seg / "image" / cam).iterdir()) == sorted(f"{t}.jpg" for t in stamps)
                image = cv2.imread(str(release.image_path(part, segment_id, cam, stamps[0])))
                assert image is not None and image.shape == (height, width, 3), (part, segment_id, cam)
                assert image.std() > 5.0  # not constant
                means.append(float(image.mean()))
    assert len(set(np.round(means, 3))) > len(means) // 2  # images differ between cameras and frames


def test_info_json_has_the_documented_fields_and_types(release: ReleaseInfo) -> None:
    for part, segment_id, ts, frame in frames(release):
        annotated = part in ("train", "val")
        assert list(frame) == (FRAME_KEYS if annotated else FRAME_KEYS[:-1]), (part, segment_id)
        assert isinstance(frame["version"], str) and frame["segment_id"] == segment_id
        assert frame["meta_data"] == {"source": "argoverse2", "source_id": release.log_ids[segment_id]}
        assert UUID.match(frame["meta_data"]["source_id"])
        assert isinstance(frame["timestamp"], int) and str(frame["timestamp"]) == ts
        assert list(frame["sensor"]) == list(CAMERAS)
        for cam, entry in frame["sensor"].items():
            assert list(entry) == ["image_path", "extrinsic", "intrinsic"]
            assert entry["image_path"] == f"{part}/{segment_id}/image/{cam}/{ts}.jpg"
            assert (release.root / entry["image_path"]).is_file()
            assert list(entry["extrinsic"]) == ["rotation", "translation"]
            assert is_matrix(entry["extrinsic"]["rotation"], 3, 3) and is_vector(entry["extrinsic"]["translation"], 3)
            assert list(entry["intrinsic"]) == ["K", "distortion"]
            assert is_matrix(entry["intrinsic"]["K"], 3, 3) and is_vector(entry["intrinsic"]["distortion"], 3)
        assert list(frame["pose"]) == ["rotation", "translation"]
        assert is_matrix(frame["pose"]["rotation"], 3, 3) and is_vector(frame["pose"]["translation"], 3)
        if not annotated:
            continue
        ann = frame["annotation"]
        assert list(ann) == ["lane_centerline", "traffic_element", "topology_lclc", "topology_lcte"]
        lanes = ann["lane_centerline"]
        assert len(lanes) >= 4 and ann["traffic_element"] == []
        assert len({lane["id"] for lane in lanes}) == len(lanes)
        for lane in lanes:
            assert list(lane) == ["id", "points", "is_intersection_or_connector"]
            assert isinstance(lane["id"], str) and isinstance(lane["is_intersection_or_connector"], bool)
            assert is_matrix(lane["points"], 201, 3)
            pts = np.array(lane["points"])
            assert (np.abs(pts[:, 0]) <= 50).all() and (np.abs(pts[:, 1]) <= 25).all()
        n = len(lanes)
        lclc = ann["topology_lclc"]
        assert len(lclc) == n and all(len(row) == n and set(row) <= {0, 1} for row in lclc)
        assert all(isinstance(v, int) for row in lclc for v in row)
        assert ann["topology_lcte"] == [[] for _ in range(n)]


def test_front_camera_carries_the_sample_frames_values(release: ReleaseInfo) -> None:
    _, _, _, frame = next(frames(release))
    front = frame["sensor"]["ring_front_center"]
    K = np.array(front["intrinsic"]["K"])
    assert K[0, 0] == pytest.approx(1777.5, abs=0.1) and K[1, 1] == K[0, 0]
    assert K[0, 2] == pytest.approx(777.8, abs=0.1) and K[1, 2] == pytest.approx(1016.3, abs=0.1)
    assert np.allclose(front["extrinsic"]["translation"], (1.63, 0.008, 1.38), atol=0.01)
    # the notebook's extrinsic rotation of the sample frame, to the printed digits' precision
    sample = [[-8.48589870e-04, 1.00005773e-02, 9.99949633e-01], [-9.99998983e-01, -1.15429954e-03, -8.37087508e-04],
              [1.14587004e-03, -9.99949327e-01, 1.00015467e-02]]
    assert np.allclose(front["extrinsic"]["rotation"], sample, atol=2e-4)


def test_calibration_and_poses_are_proper_and_cameras_look_outward(release: ReleaseInfo) -> None:
    for _, _, _, frame in frames(release):
        headings = []
        for cam, entry in frame["sensor"].items():
            width, height = release.image_sizes[cam]
            K = np.array(entry["intrinsic"]["K"])
            assert K[0, 0] > 1000 and K[1, 1] > 1000 and K[0, 1] == 0 and (K[1:, 0] == 0).all()
            assert (K[2] == [0, 0, 1]).all() and 0 < K[0, 2] < width and 0 < K[1, 2] < height
            rot, trans = np.array(entry["extrinsic"]["rotation"]), np.array(entry["extrinsic"]["translation"])
            assert np.allclose(rot.T @ rot, np.eye(3), atol=1e-8) and np.linalg.det(rot) == pytest.approx(1.0)
            forward, down = rot[:, 2], rot[:, 1]
            assert abs(forward[2]) < 0.1 and down[2] < -0.99  # optical axis near horizontal, image y points down
            assert 1.0 < trans[2] < 2.0 and np.linalg.norm(trans[:2] - (1.35, 0.0)) < 0.4  # on the roof
            assert forward[:2] @ (trans[:2] - (1.35, 0.0)) > 0, cam  # looking away from the roof's centre
            headings.append(np.degrees(np.arctan2(forward[1], forward[0])))
        gaps = np.diff(np.sort(headings), append=np.min(headings) + 360)
        assert gaps.min() > 20 and gaps.max() < 90  # a ring around the car
        pose = np.array(frame["pose"]["rotation"])
        assert np.allclose(pose.T @ pose, np.eye(3), atol=1e-6) and np.linalg.det(pose) == pytest.approx(1.0, abs=1e-6)


def test_successor_links_join_lane_ends_to_starts(release: ReleaseInfo) -> None:
    for part, segment_id, _, frame in frames(release):
        if part == "test":
            continue
        lanes = [np.array(lane["points"]) for lane in frame["annotation"]["lane_centerline"]]
        links = np.argwhere(np.array(frame["annotation"]["topology_lclc"]) == 1)
        assert len(links) >= 3, segment_id
        for i, j in links:
            assert np.linalg.norm(lanes[i][-1] - lanes[j][0]) < 0.01
        flags = np.array([lane["is_intersection_or_connector"] for lane in frame["annotation"]["lane_centerline"]])
        has_pred, has_succ = np.isin(np.arange(len(lanes)), links[:, 1]), np.isin(np.arange(len(lanes)), links[:, 0])
        assert flags[has_pred & has_succ].all() and not flags[~has_pred].any()  # pieces inside a junction only


def test_lanes_vary_with_seed_and_frame_and_repeat_with_the_same_seed(tmp_path: Path) -> None:
    one, again, other = (small_release(tmp_path / name, seed) for name, seed in (("a", 0), ("b", 0), ("c", 1)))

    def lanes(rel: ReleaseInfo) -> list:
        return [frame["annotation"] for part, _, _, frame in frames(rel) if part != "test"]

    assert lanes(one) == lanes(again)
    assert all(a != b for a, b in zip(lanes(one), lanes(other)))
    assert any(a["topology_lclc"] != b["topology_lclc"] for a, b in zip(lanes(one), lanes(other)))  # other roads
    first, second = lanes(one)[:2]  # two frames of segment 00492
    assert first != second
    image = one.image_path("train", "00492", "ring_front_center", one.data_dict["train"]["00492"][0])
    assert cv2.imread(str(image)).shape == (102, 78, 3)  # 0.05 of 2048 x 1550
    assert not np.array_equal(cv2.imread(str(image)), cv2.imread(str(other.root / image.relative_to(one.root))))
    K = json.loads(one.info_path("train", "00492", one.data_dict["train"]["00492"][0]).read_text())[
        "sensor"]["ring_front_center"]["intrinsic"]["K"]
    assert K[0][0] == pytest.approx(1777.54 * 78 / 1550) and K[0][2] == pytest.approx(777.76 * 78 / 1550, abs=0.01)


def test_annotation_only_in_the_asked_parts(tmp_path: Path) -> None:
    rel = small_release(tmp_path / "r", 0, with_annotation_in=("train",))
    assert rel.annotated == ("train",)
    for part, _, _, frame in frames(rel):
        assert ("annotation" in frame) == (part == "train")


def test_default_segments_take_their_real_timestamps(release: ReleaseInfo) -> None:
    shared = olv2_release.SHARED_SPLIT_DEFS
    if not (shared / "data_dict_sample.json").is_file() or not (shared / "data_dict_subset_A.json").is_file():
        pytest.skip(f"the OpenLane-V2 split definitions are not at {shared}: the builder used made-up timestamps")
    sample = json.loads((shared / "data_dict_sample.json").read_text())["train"]
    subset = json.loads((shared / "data_dict_subset_A.json").read_text())
    for part, segments in release.data_dict.items():
        listed = sample if part == "train" else subset[part]
        for segment_id, stamps in segments.items():
            assert list(stamps) == sorted(name.split(".")[0] for name in listed[segment_id])[:2]


def test_sample_segment_passes_through_the_sample_pose(tmp_path: Path) -> None:
    if not (olv2_release.SHARED_SPLIT_DEFS / "data_dict_sample.json").is_file():
        pytest.skip(f"no data_dict_sample.json under {olv2_release.SHARED_SPLIT_DEFS}: no real timestamps")
    rel = build_release(tmp_path / "r", {"train": ["00492"]}, frames_per_segment=32, image_scale=0.02)
    assert "315970276749927222" in rel.data_dict["train"]["00492"]
    pose = json.loads(rel.info_path("train", "00492", "315970276749927222").read_text())["pose"]
    assert np.allclose(pose["translation"], (6657.2, 1842.9, 59.9), atol=0.05)
    assert pose["rotation"][0][:2] == pytest.approx([-0.0316, 0.9993], abs=1e-4)


def test_made_up_timestamps_without_shared_or_for_other_segments(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(olv2_release, "SHARED_SPLIT_DEFS", tmp_path / "absent")
    rel = small_release(tmp_path / "r", 0, segments={"train": ["00492"], "val": ["custom"]}, frames_per_segment=3)
    for segment_id, stamps in (("00492", rel.data_dict["train"]["00492"]), ("custom", rel.data_dict["val"]["custom"])):
        assert list(stamps) == [str(t) for t in made_up_timestamps(segment_id, 3)]
        assert all(len(ts) == 18 for ts in stamps) and np.diff([int(t) for t in stamps]).tolist() == [500_000_000] * 2
    assert rel.data_dict["test"] == {} and rel.log_ids["00492"] != rel.log_ids["custom"]


def test_split_file_is_the_forks_format(release: ReleaseInfo, tmp_path: Path) -> None:
    path = write_split_file(tmp_path / "farA" / "data_dict_subset_A_farA.json",
                            {"train": ["00492", "10001", "20000"], "val": ["00556", "20001"]}, release)
    text = path.read_text()
    split = json.loads(text)
    assert text == json.dumps(split, indent=4)
    assert list(split) == list(PARTS) and split["test"] == {}
    assert list(split["train"]) == ["00492", "10001", "20000"] and list(split["val"]) == ["00556", "20001"]
    assert split["train"]["20000"] == [f"{ts}.json" for ts in release.data_dict["test"]["20000"]]
    with pytest.raises(ValueError, match="twice"):
        write_split_file(tmp_path / "x.json", {"train": ["00492"], "val": ["00492"]}, release)
    with pytest.raises(KeyError, match="99999"):
        write_split_file(tmp_path / "x.json", {"train": ["99999"]}, release)
    with pytest.raises(ValueError, match="unknown split parts"):
        write_split_file(tmp_path / "x.json", {"training": ["00492"]}, release)


#: run in the devkit's venv: its Collection / Frame on the collected pickles, every camera's image read by it
DEVKIT_READ = """
import json, sys
from openlanev2.centerline.dataset import Collection
root = sys.argv[1]
out = {}
for part in ("train", "val", "test"):
    collection = Collection(root, root, f"data_dict_subset_A_{part}")
    key, frame = collection.get_frame_via_index(0)
    lanes = frame.get_annotations_lane_centerlines()
    out[part] = {
        "frames": len(collection.keys), "key": list(key), "cameras": frame.get_camera_list(),
        "images": {cam: list(frame.get_rgb_image(cam).shape) for cam in frame.get_camera_list()},
        "K": [list(frame.get_intrinsic(cam)["K"].shape) + [str(frame.get_intrinsic(cam)["K"].dtype)]
              for cam in frame.get_camera_list()],
        "pose": str(frame.get_pose()["rotation"].dtype),
        "points": None if lanes is None else [list(lanes[0]["points"].shape), str(lanes[0]["points"].dtype)],
        "lclc": None if lanes is None else str(frame.get_annotations_topology_lclc().dtype)}
print(json.dumps(out))
"""


def test_devkit_collects_and_reads_the_release_and_we_read_its_pickles(release: ReleaseInfo) -> None:
    python = devkit_python()
    pickles = collect_pickles(release, python)
    assert sorted(pickles) == sorted(PARTS) and all(p.is_file() for p in pickles.values())
    run = subprocess.run([str(python), "-c", DEVKIT_READ, str(release.root)], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    seen = json.loads(run.stdout.strip().splitlines()[-1])
    for part, got in seen.items():
        assert got["frames"] == 4 and got["key"][0] == part and got["cameras"] == list(CAMERAS)
        assert got["images"] == {cam: [h, w, 3] for cam, (w, h) in REAL_SIZES.items()}
        assert got["K"] == [[3, 3, "float64"]] * 7 and got["pose"] == "float64"
        assert got["points"] == {"train": [[201, 3], "float32"], "val": [[11, 3], "float32"], "test": None}[part]
        assert got["lclc"] == (None if part == "test" else "int8")
    for part, path in pickles.items():
        collection = read_collection(path)
        assert sorted(collection) == sorted((part, s, ts) for s, stamps in release.data_dict[part].items()
                                            for ts in stamps)
        for frame in collection.values():
            assert frame["pose"]["rotation"].dtype == np.float64
            if part == "test":  # the devkit keeps frames without annotation, only their calibration converted
                assert "annotation" not in frame
                continue
            ann = frame["annotation"]
            assert {lane["points"].shape for lane in ann["lane_centerline"]} == {(201 if part == "train" else 11, 3)}
            assert ann["topology_lclc"].dtype == np.int8
            assert ann["topology_lcte"].shape == (len(ann["lane_centerline"]), 0)
