"""Round trip through the unmodified official devkit (openlanev2 2.1.0 under NumPy 1.23) in its side venv.

The devkit cannot be installed in the project venv (it pins ``numpy<1.24``, ``shapely<2.1``); it runs in the
side venv of ``tests/devkit.py``, which is built where it is missing (a failed build fails the test; it never
skips). Our collected pickles must load there with the official dtypes, and our GT as a submission must pass
its ``check_results`` and score 1.0 (on the first ``SCORED_FRAMES`` frames of each part: the devkit's
pure-Python Frechet distance takes minutes for all 128). Our frames written as a release's info JSONs and
collected by the devkit's own ``collect`` give our collected lanes and topology.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.devkit import devkit_check, devkit_collect, devkit_describe, devkit_python, devkit_score
from topomask.gt import read_collection
from topomask.metrics import write_submission

SCORED_FRAMES = 3
COLLECTED_FRAMES = 2


def gt_as_submission(gt: dict) -> dict:
    """A submission whose predictions are the GT lanes (confidence 1) and topology."""
    results = {key: {"predictions": {
        "lane_centerline": [{"id": it["id"], "points": it["points"], "confidence": 1.0}
                            for it in frame["annotation"]["lane_centerline"]],
        "traffic_element": [],
        "topology_lclc": frame["annotation"]["topology_lclc"].astype(np.float32),
        "topology_lcte": frame["annotation"]["topology_lcte"].astype(np.float32)}} for key, frame in gt.items()}
    return {"method": "topomask GT", "e2e": True, "team": "topomask", "authors": ["topomask"], "e-mail": "-",
            "institution / company": "-", "country / region": "DE", "results": results}


@pytest.mark.slow
@pytest.mark.parametrize("real_gt", ["r50"], indirect=True)
def test_collections_load_check_and_score_one_in_the_official_devkit(real_gt, tmp_path: Path) -> None:
    devkit_python()  # builds the side venv before the GT is needed, and fails (never skips) if it cannot
    result, _ = real_gt
    for part, path in result.collections.items():
        gt = read_collection(path)
        loaded = devkit_describe(path)
        assert loaded["numpy"].startswith("1.") and loaded["frames"] == len(gt)
        assert loaded["points"] == [201 if part == "train" else 11, 3] and loaded["dtype"] == "float32"
        assert loaded["topology"] == "int8"
        pred_path = write_submission(tmp_path / f"pred_{part}.pkl", gt_as_submission(gt), gt_keys=gt)
        devkit_check(pred_path)
        scores = devkit_score(path, pred_path, frames=SCORED_FRAMES)
        assert scores["DET_l"] == pytest.approx(1.0) and scores["TOP_ll"] == pytest.approx(1.0), scores


def _json_ready(obj: Any) -> Any:
    """Arrays -> nested lists (exact for float32 values), recursively, as the release's info JSONs hold them."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, dict):
        return {k: _json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_ready(v) for v in obj]
    return obj.item() if isinstance(obj, np.generic) else obj


@pytest.mark.parametrize("real_gt", ["r50"], indirect=True)
def test_the_devkit_collects_our_frames_as_we_do(real_gt, tmp_path: Path) -> None:
    result, _ = real_gt
    ours = read_collection(result.collections["train"])  # every point kept
    keys = list(ours)[:COLLECTED_FRAMES]
    root, data_dict = tmp_path / "release", {"train": {}, "val": {}}
    for part, stamps in data_dict.items():
        for _, segment, timestamp in keys:
            info = root / part / segment / "info" / f"{timestamp}.json"
            info.parent.mkdir(parents=True, exist_ok=True)
            info.write_text(json.dumps(_json_ready(ours[("train", segment, timestamp)])))
            stamps.setdefault(segment, []).append(f"{timestamp}.json")
    (root / "data_dict_subset_A.json").write_text(json.dumps(data_dict))
    paths = devkit_collect(root, root / "data_dict_subset_A.json", tmp_path / "out")
    assert paths == {part: tmp_path / "out" / f"data_dict_subset_A_{part}.pkl" for part in data_dict}
    assert not list(root.glob("*.pkl"))  # the release is left as it was
    for part, interval in (("train", 1), ("val", 20)):
        theirs = read_collection(paths[part])
        assert list(theirs) == [(part, segment, timestamp) for _, segment, timestamp in keys]
        for _, segment, timestamp in keys:
            got = theirs[(part, segment, timestamp)]["annotation"]
            want = ours[("train", segment, timestamp)]["annotation"]
            assert len(got["lane_centerline"]) == len(want["lane_centerline"]) > 0
            for lane, expected in zip(got["lane_centerline"], want["lane_centerline"]):
                assert lane["points"].dtype == np.float32
                np.testing.assert_array_equal(lane["points"], expected["points"][::interval])
            assert got["topology_lclc"].dtype == np.int8
            np.testing.assert_array_equal(got["topology_lclc"], want["topology_lclc"])
