"""Bad input fails fast with a message naming the frame, the instance and what was expected."""

import json
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.metrics.builders import gt_frame, pred_frame, straight_lane
from topomask.metrics import EvaluationInputError, evaluate

TOKEN = ("val", "00000", "0")


def _valid() -> tuple[dict, dict]:
    lanes = [straight_lane(0.0), straight_lane(3.0)]
    return {TOKEN: gt_frame(lanes)}, {"results": {TOKEN: pred_frame(lanes, [0.9, 0.8])}}


def _lane(pred: dict, k: int = 1) -> dict:
    return pred["results"][TOKEN]["predictions"]["lane_centerline"][k]


def test_frame_sets_differ() -> None:
    gt, pred = _valid()
    pred["results"][("val", "00000", "1")] = pred["results"][TOKEN]
    with pytest.raises(EvaluationInputError, match=r"frame sets differ.*'00000', '1'"):
        evaluate(gt, pred)
    del pred["results"][TOKEN]
    with pytest.raises(EvaluationInputError, match="have no prediction"):
        evaluate(gt, pred)


@pytest.mark.parametrize(
    ("points", "message"),
    [
        (np.zeros((11, 2), np.float32), r"shape \(K >= 1, 3\), got \(11, 2\)"),
        (np.zeros((0, 3), np.float32), r"shape \(K >= 1, 3\), got \(0, 3\)"),
        (np.full((11, 3), np.nan, np.float32), "NaN/inf"),
        (np.full((11, 3), np.inf, np.float32), "NaN/inf"),
        ([[0, 0, 0]], "must be a numpy array"),
    ],
)
def test_bad_prediction_points(points: object, message: str) -> None:
    gt, pred = _valid()
    _lane(pred)["points"] = points
    where = r"frame \('val', '00000', '0'\), lane_centerline id 1: "
    with pytest.raises(EvaluationInputError, match=where + f".*{message}"):
        evaluate(gt, pred)


def test_single_point_gt_lane_is_rejected() -> None:
    gt, pred = _valid()
    gt[TOKEN]["annotation"]["lane_centerline"][0]["points"] = np.zeros((1, 3), np.float32)
    with pytest.raises(EvaluationInputError, match=r"lane_centerline id 0: 'points' must have shape \(K >= 2"):
        evaluate(gt, pred)


def test_duplicate_ids() -> None:
    gt, pred = _valid()
    _lane(pred)["id"] = 0
    with pytest.raises(EvaluationInputError, match="lane_centerline id 0: duplicate id"):
        evaluate(gt, pred)


@pytest.mark.parametrize(
    ("matrix", "message"),
    [
        (np.zeros((2, 3)), r"'topology_lclc' must have shape \(2, 2\)"),
        (np.full((2, 2), 1.5), r"'topology_lclc' must hold confidences in \[0, 1\]"),
        (np.full((2, 2), np.nan), r"'topology_lclc' must hold confidences in \[0, 1\]"),
        ([[0, 0], [0, 0]], "'topology_lclc' must be a numpy array"),
    ],
)
def test_bad_topology(matrix: object, message: str) -> None:
    gt, pred = _valid()
    pred["results"][TOKEN]["predictions"]["topology_lclc"] = matrix
    with pytest.raises(EvaluationInputError, match=message):
        evaluate(gt, pred)


@pytest.mark.parametrize("key", ["confidence", "points", "id"])
def test_missing_instance_key(key: str) -> None:
    gt, pred = _valid()
    del _lane(pred)[key]
    with pytest.raises(EvaluationInputError, match=f"missing key '{key}'"):
        evaluate(gt, pred)


def test_missing_frame_keys() -> None:
    gt, pred = _valid()
    del pred["results"][TOKEN]["predictions"]["topology_lcte"]
    with pytest.raises(EvaluationInputError, match="missing key 'topology_lcte'"):
        evaluate(gt, pred)
    gt, pred = _valid()
    del gt[TOKEN]["annotation"]
    with pytest.raises(EvaluationInputError, match="missing key 'annotation'"):
        evaluate(gt, pred)


def test_bad_confidence() -> None:
    gt, pred = _valid()
    _lane(pred)["confidence"] = float("nan")
    with pytest.raises(EvaluationInputError, match="'confidence' must be finite"):
        evaluate(gt, pred)


def test_bad_files(tmp_path: Path) -> None:
    gt, pred = _valid()
    not_pickle = tmp_path / "pred.pkl"
    not_pickle.write_text("not a pickle")
    with pytest.raises(EvaluationInputError, match=rf"{not_pickle} is not a readable pickle"):
        evaluate(gt, not_pickle)
    wrong_structure = tmp_path / "list.pkl"
    wrong_structure.write_bytes(pickle.dumps([1, 2]))
    with pytest.raises(EvaluationInputError, match=rf"{wrong_structure}: expected a submission dict, got list"):
        evaluate(gt, wrong_structure)
    with pytest.raises(EvaluationInputError, match="does not exist"):
        evaluate(tmp_path / "missing.pkl", pred)


def _run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "topomask.evaluate", *args], capture_output=True, text=True)


def test_cli_json_and_table(tmp_path: Path) -> None:
    gt, pred = _valid()
    (tmp_path / "gt.pkl").write_bytes(pickle.dumps(gt))
    (tmp_path / "pred.pkl").write_bytes(pickle.dumps(pred))
    out = _run_cli(str(tmp_path / "gt.pkl"), str(tmp_path / "pred.pkl"), "--json", "--topology", "fixed")
    assert out.returncode == 0, out.stderr
    metrics = json.loads(out.stdout)
    assert {"DET_l", "DET_l_ch", "TOP_ll", "OLS_l", "DET_l_per_threshold"} <= set(metrics)
    assert metrics["topology"] == "fixed" and metrics["DET_l"] == 1.0
    table = _run_cli(str(tmp_path / "gt.pkl"), str(tmp_path / "pred.pkl"))
    assert table.returncode == 0 and "OLS_l" in table.stdout and "100.00" in table.stdout


def test_cli_reports_bad_input_with_status_2(tmp_path: Path) -> None:
    gt, pred = _valid()
    _lane(pred)["points"] = np.zeros((11, 2), np.float32)
    (tmp_path / "gt.pkl").write_bytes(pickle.dumps(gt))
    (tmp_path / "pred.pkl").write_bytes(pickle.dumps(pred))
    out = _run_cli(str(tmp_path / "gt.pkl"), str(tmp_path / "pred.pkl"))
    assert out.returncode == 2
    assert "pred.pkl: frame ('val', '00000', '0'), lane_centerline id 1" in out.stderr
