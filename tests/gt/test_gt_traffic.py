"""Traffic-element GT from a synthetic world's side files: format, lane association, pixels, devkit and evaluator.

One tiny world with ``traffic_elements`` on and its r50 GT are built per module (~25 s on 2 cores).
"""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.devkit import devkit_check, devkit_collect, devkit_score
from tests.gt.test_gt_devkit import gt_as_submission
from topomask.av2 import Av2FormatError, SensorLog
from topomask.gt import build_dataset, read_collection
from topomask.gt.formats import validate_frame, write_collection
from topomask.gt.traffic import SIDE_FILE, FrameElement, frame_traffic, read_traffic_log
from topomask.metrics import evaluate, write_submission
from topomask.synth import generate_world, make_config

RANGE_HALF = (50.0, 25.0)
CONTRAST_THRESHOLD = 12.0
"""Mean absolute colour difference (0-255, mean over RGB) between a box's pixels and a 2-px ring around it."""
SCORED_FRAMES = 6


@pytest.fixture(scope="module")
def te_world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    cfg = make_config("tiny", seed=3, workers=2, traffic_elements=True)
    return generate_world(cfg, tmp_path_factory.mktemp("gt-te") / "world", progress=False)


@pytest.fixture(scope="module")
def te_gt(te_world: Path, tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("gt-te-out")
    result = build_dataset(te_world, out, "r50", workers=1, progress=False)
    frames = {}
    for log_id in result.logs:
        with (out / "logs" / log_id / "frames.pkl").open("rb") as fh:
            frames[log_id] = pickle.load(fh)
    return result, frames


def _te_frames(result) -> dict:
    """Collected frames (all parts) that carry traffic elements, those controlling lanes first."""
    frames = {k: f for path in result.collections.values() for k, f in read_collection(path).items()
              if f["annotation"]["traffic_element"]}
    return dict(sorted(frames.items(), key=lambda kv: -int(kv[1]["annotation"]["topology_lcte"].sum() > 0)))


def test_frames_carry_the_side_files_elements_with_unique_ids_and_lcte_shapes(te_world: Path, te_gt) -> None:
    _, frames = te_gt
    n_elements = n_linked = 0
    for log_id, log_frames in frames.items():
        side = json.loads((te_world / "logs" / log_id / SIDE_FILE).read_text())
        for f in log_frames:
            validate_frame((log_id, f["timestamp"]), f, points_per_line=201)
            ann = f["annotation"]
            tes, lanes = ann["traffic_element"], ann["lane_centerline"]
            want = side["frames"][str(f["timestamp"])]
            assert [(t["category"], t["attribute"]) for t in tes] == [(e["category"], e["attribute"]) for e in want]
            for t, e in zip(tes, want):
                assert t["points"].dtype == np.float32 and t["points"].shape == (2, 2)
                np.testing.assert_allclose(t["points"], np.asarray(e["points"], np.float32))
            ids = [it["id"] for key in ("lane_centerline", "lane_divider", "traffic_element") for it in ann[key]]
            assert len(ids) == len(set(ids))
            assert ann["topology_lcte"].dtype == np.int8 and ann["topology_lcte"].shape == (len(lanes), len(tes))
            n_elements += len(tes)
            n_linked += int((ann["topology_lcte"].sum(axis=0) > 0).sum())
    assert n_elements >= 15 and n_linked >= 5


def test_each_element_controls_the_frame_lanes_that_end_at_its_stop_line(te_world: Path, te_gt) -> None:
    """Independent of the GT code: an element whose controlled lane ends inside the box (1 m margin) controls a
    frame centerline, and every linked centerline ends where one of its controlled lanes ends."""
    _, frames = te_gt
    checked = 0
    for log_id, log_frames in frames.items():
        log = SensorLog(te_world / "logs" / log_id)
        side = json.loads((te_world / "logs" / log_id / SIDE_FILE).read_text())
        controls = {e["id"]: e["controls"] for e in side["elements"]}
        for f in log_frames:
            ann = f["annotation"]
            ego_SE3_city = log.poses.at(f["timestamp"]).inverse()
            for t, entry in enumerate(side["frames"][str(f["timestamp"])]):
                ends = []
                for lid in controls[entry["id"]]:
                    lane = log.map.lane_segments.get(lid)
                    if lane is not None:
                        end = 0.5 * (lane.left_boundary[-1] + lane.right_boundary[-1])
                        ends.append(ego_SE3_city.transform_points(end[None])[0])
                inside = [e for e in ends if abs(e[0]) < RANGE_HALF[0] - 1 and abs(e[1]) < RANGE_HALF[1] - 1]
                linked = np.flatnonzero(ann["topology_lcte"][:, t])
                if inside:
                    assert len(linked) >= 1, (log_id, f["timestamp"], entry)
                    checked += 1
                for i in linked:
                    last = ann["lane_centerline"][i]["points"][-1]
                    assert min(np.linalg.norm(last[:2] - e[:2]) for e in ends) < 0.5
    assert checked >= 5


def test_boxes_lie_on_the_rendered_lights_and_signs(te_gt) -> None:
    """Reads only the written files (collections, manifest, front images): a box's pixels differ from a ring
    around it, far more than the same boxes moved 12 px away do."""
    result, _ = te_gt
    data_root = Path(json.loads((result.out_dir / "manifest.json").read_text())["data_root"])

    def contrast(img: np.ndarray, x1: float, y1: float, x2: float, y2: float) -> float:
        a0, a1, b0, b1 = int(np.floor(x1)), int(np.ceil(x2)), int(np.floor(y1)), int(np.ceil(y2))
        ring = np.zeros(img.shape[:2], bool)
        ring[max(0, b0 - 2):b1 + 2, max(0, a0 - 2):a1 + 2] = True
        ring[b0:b1, a0:a1] = False
        return float(np.abs(img[b0:b1, a0:a1].reshape(-1, 3).mean(0) - img[ring].mean(0)).mean())

    on_box, moved = [], []
    for path in result.collections.values():
        for frame in read_collection(path).values():
            tes = frame["annotation"]["traffic_element"]
            if not tes:
                continue
            img = cv2.imread(str(data_root / frame["sensor"]["ring_front_center"]["image_path"])).astype(np.float64)
            h, w = img.shape[:2]
            for t in tes:
                (x1, y1), (x2, y2) = t["points"]
                on_box.append(contrast(img, x1, y1, x2, y2))
                for dx, dy in ((-12, 0), (12, 0), (0, -12), (0, 12)):
                    if min(x1 + dx, y1 + dy) >= 2 and x2 + dx <= w - 2 and y2 + dy <= h - 2:
                        moved.append(contrast(img, x1 + dx, y1 + dy, x2 + dx, y2 + dy))
    on_box_a, moved_a = np.array(on_box), np.array(moved)
    assert len(on_box_a) >= 15
    assert np.mean(on_box_a > CONTRAST_THRESHOLD) >= 0.85, np.sort(on_box_a)
    assert np.median(on_box_a) > 2.0 * np.median(moved_a), (np.median(on_box_a), np.median(moved_a))


def test_lane_gt_is_that_of_the_world_without_side_files(te_world: Path, te_gt, tmp_path: Path) -> None:
    _, frames = te_gt
    bare = tmp_path / "world"
    shutil.copytree(te_world, bare, symlinks=True)
    for side in bare.glob(f"logs/*/{SIDE_FILE}"):
        side.unlink()
    build_dataset(bare, tmp_path / "gt", "r50", workers=1, progress=False)
    for log_id, log_frames in frames.items():
        with (tmp_path / "gt" / "logs" / log_id / "frames.pkl").open("rb") as fh:
            plain = pickle.load(fh)
        for f, g in zip(log_frames, plain, strict=True):
            a, b = f["annotation"], g["annotation"]
            assert b["traffic_element"] == [] and b["topology_lcte"].shape == (len(b["lane_centerline"]), 0)
            np.testing.assert_array_equal(a["topology_lclc"], b["topology_lclc"])
            for key in ("lane_centerline", "lane_divider"):
                assert [it["id"] for it in a[key]] == [it["id"] for it in b[key]]
                for x, y in zip(a[key], b[key]):
                    np.testing.assert_array_equal(x["points"], y["points"])


def _submission(gt: dict) -> dict:
    """The GT as a submission, traffic elements included (confidence 1)."""
    sub = gt_as_submission(gt)
    for key, frame in gt.items():
        sub["results"][key]["predictions"]["traffic_element"] = [
            {"id": t["id"], "category": t["category"], "attribute": t["attribute"], "points": t["points"],
             "confidence": 1.0} for t in frame["annotation"]["traffic_element"]]
    return sub


@pytest.mark.slow
def test_the_devkit_and_our_evaluator_score_the_te_gt_as_predictions_at_one(te_gt, tmp_path: Path) -> None:
    result, _ = te_gt
    frames = _te_frames(result)
    subset = dict(list(frames.items())[:SCORED_FRAMES])
    assert sum(int(f["annotation"]["topology_lcte"].sum() > 0) for f in subset.values()) >= 3
    gt_path = write_collection(tmp_path / "gt.pkl", subset)
    sub = _submission(subset)
    pred_path = write_submission(tmp_path / "pred.pkl", sub, gt_keys=subset)
    devkit_check(pred_path)
    theirs = devkit_score(gt_path, pred_path)
    ours = evaluate(subset, sub)
    for scores in (theirs, ours):
        assert scores["DET_t"] == pytest.approx(1.0) and scores["TOP_lt"] == pytest.approx(1.0), scores
        assert scores["DET_l"] == pytest.approx(1.0) and scores["TOP_ll"] == pytest.approx(1.0), scores


def test_a_malformed_side_file_fails_naming_the_file_and_field(tmp_path: Path) -> None:
    log_dir = tmp_path / "log-1"
    log_dir.mkdir()
    assert read_traffic_log(log_dir) is None
    good = {"format": "topomask-traffic-elements", "version": 1,
            "elements": [{"id": 7, "category": 2, "controls": [11, 12]}],
            "frames": {"100": [{"id": 7, "category": 2, "attribute": 5, "points": [[1.0, 2.0], [3.0, 5.0]]}]}}
    (log_dir / SIDE_FILE).write_text(json.dumps(good))
    log = read_traffic_log(log_dir)
    assert log.controls == {7: frozenset({11, 12})} and log.at(100)[0].attribute == 5 and log.at(200) == []
    bad_points = json.loads(json.dumps(good))
    bad_points["frames"]["100"][0]["points"] = [[3.0, 2.0], [1.0, 5.0]]
    (log_dir / SIDE_FILE).write_text(json.dumps(bad_points))
    with pytest.raises(Av2FormatError, match=r"topomask_traffic_elements.json: frames\[100\]\[0\].points"):
        read_traffic_log(log_dir)
    bad_id = json.loads(json.dumps(good))
    bad_id["frames"]["100"][0]["id"] = 8
    (log_dir / SIDE_FILE).write_text(json.dumps(bad_id))
    with pytest.raises(Av2FormatError, match=r"frames\[100\]\[0\].id: 8 is not in elements"):
        read_traffic_log(log_dir)


def test_lcte_links_only_pieces_that_reach_a_controlled_chain_end() -> None:
    elements = [FrameElement(7, 1, 2, np.array([[0, 0], [2, 3]], np.float32)),
                FrameElement(9, 2, 5, np.array([[4, 4], [6, 8]], np.float32))]
    controls = {7: frozenset({11, 12}), 9: frozenset({12})}
    items, lcte = frame_traffic(elements, controls, [11, None, 12, 13], first_id=10)
    assert [it["id"] for it in items] == [10, 11]
    np.testing.assert_array_equal(lcte, [[1, 0], [0, 0], [1, 1], [0, 0]])


def test_the_devkit_collects_our_te_release_as_we_do(te_world: Path, tmp_path: Path) -> None:
    """Our frames written as an official-layout release (info JSONs) and collected by the devkit's own collect
    keep their traffic elements and topology_lcte."""
    result = build_dataset(te_world, tmp_path / "gt", "r50", workers=1, progress=False, info_json=True)
    ours = {k: f for path in result.collections.values() for k, f in read_collection(path).items()
            if f["annotation"]["topology_lcte"].sum() > 0}
    keys = list(ours)[:3]
    root, data_dict = tmp_path / "release", {"train": {}}
    for part, segment, timestamp in keys:
        src = result.out_dir / "release" / "original" / part / segment / "info" / f"{timestamp}.json"
        dst = root / "train" / segment / "info" / f"{timestamp}.json"
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(src, dst)
        data_dict["train"].setdefault(segment, []).append(f"{timestamp}.json")
    (root / "data_dict_subset_A.json").write_text(json.dumps(data_dict))
    theirs = read_collection(devkit_collect(root, root / "data_dict_subset_A.json", tmp_path / "out")["train"])
    assert len(theirs) == len(keys) == 3
    for part, segment, timestamp in keys:
        got, want = theirs[("train", segment, timestamp)]["annotation"], ours[(part, segment, timestamp)]["annotation"]
        assert [(t["id"], t["category"], t["attribute"]) for t in got["traffic_element"]] == \
            [(t["id"], t["category"], t["attribute"]) for t in want["traffic_element"]]
        for t, u in zip(got["traffic_element"], want["traffic_element"]):
            assert t["points"].dtype == np.float32
            np.testing.assert_array_equal(t["points"], u["points"])
        assert got["topology_lcte"].dtype == np.int8
        np.testing.assert_array_equal(got["topology_lcte"], want["topology_lcte"])
