"""Parity with the unmodified official devkit on cases that contain traffic elements (DET_t, TOP_lt, OLS).

The cases are ours: ``benchmarks/make_te_fixtures.py`` builds them and has the devkit (in its side venv) score
them in the three topology modes; both are committed under ``tests/fixtures/olv2-te`` (its README). The
tolerance is that of the lane parity test (tests/metrics/test_parity.py): detection scores (``DET_*``, per
threshold too) bit for bit, topology scores and the OLS built on them within 1e-9.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from tests.devkit import devkit_check, devkit_score
from topomask.metrics import evaluate_modes, evaluator
from topomask.metrics.distances import iou_distance_matrix

REPO = Path(__file__).resolve().parents[2]
FIXTURES = REPO / "tests" / "fixtures" / "olv2-te"
SCRIPT = REPO / "benchmarks" / "make_te_fixtures.py"
CASES = ("te_mixed", "te_edges", "te_perfect", "te_float16", "te_float64")
MODE_FILES = {"v1.1": "official_v11.json", "remapped": "official_remap.json", "fixed": "official_fixed.json"}
METRICS = ("DET_l", "DET_l_ch", "DET_t", "TOP_ll", "TOP_lt", "OLS", "OLS_l")
TOPOLOGY_ABS = 1e-9


def _script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("topomask_benchmark_make_te_fixtures", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _reference(case: str, mode: str) -> dict:
    return json.loads((FIXTURES / case / MODE_FILES[mode]).read_text())


@pytest.fixture(scope="module", params=CASES)
def case(request: pytest.FixtureRequest) -> tuple[str, dict]:
    path = FIXTURES / request.param
    return request.param, evaluate_modes(path / "gt.pkl", path / "pred.pkl")


def test_the_committed_cases_are_the_ones_the_script_defines() -> None:
    assert tuple(_script().CASES) == CASES
    assert sorted(p.name for p in FIXTURES.iterdir() if p.is_dir()) == sorted(CASES)


@pytest.mark.parametrize("mode", list(MODE_FILES))
def test_every_metric_matches_official(case: tuple[str, dict], mode: str) -> None:
    name, ours = case
    reference = _reference(name, mode)
    for key in METRICS:
        if key.startswith("DET_"):
            assert ours[mode][key] == reference[key], (name, mode, key)
        else:
            assert ours[mode][key] == pytest.approx(reference[key], abs=TOPOLOGY_ABS), (name, mode, key)
    assert ours[mode]["DET_l_per_threshold"] == reference["DET_l_per_threshold"]
    assert ours[mode]["frames"] == reference["frames"]


def test_the_cases_are_informative() -> None:
    """Scores strictly between 0 and 1 (except the GT-as-predictions case, at exactly 1 in every metric and
    mode), and the three topology modes give different TOP_lt somewhere."""
    for name in ("te_mixed", "te_edges", "te_float16"):
        reference = _reference(name, "v1.1")
        assert all(0.0 < reference[k] < 1.0 for k in METRICS), (name, reference)
    for mode in MODE_FILES:
        assert all(_reference("te_perfect", mode)[k] == 1.0 for k in METRICS), mode
    assert len({_reference("te_edges", mode)["TOP_lt"] for mode in MODE_FILES}) >= 2


def test_the_iou_threshold_is_strict_on_the_edge_case(monkeypatch: pytest.MonkeyPatch) -> None:
    """te_edges holds a predicted box at IoU exactly 0.25 with its GT (distance 0.75): matching it (a ``<=``
    threshold) changes DET_t away from the devkit's, so the fixture can catch that mistake."""
    path = FIXTURES / "te_edges"
    official = _reference("te_edges", "v1.1")["DET_t"]
    monkeypatch.setattr(evaluator, "IOU_THRESHOLD", evaluator.IOU_THRESHOLD + 1e-7)
    loose = evaluate_modes(path / "gt.pkl", path / "pred.pkl", ("v1.1",))["v1.1"]["DET_t"]
    assert loose > official


def test_mixed_dtype_boxes_follow_the_devkits_scalar_dtypes(monkeypatch: pytest.MonkeyPatch) -> None:
    """te_float64 has float64 predicted boxes at IoU distance 0.75 from float32 GT: promoting both sides to float64
    before the arithmetic (instead of the devkit's per-scalar dtypes) decides some matches differently."""
    path = FIXTURES / "te_float64"
    official = _reference("te_float64", "v1.1")["DET_t"]
    assert evaluate_modes(path / "gt.pkl", path / "pred.pkl", ("v1.1",))["v1.1"]["DET_t"] == official
    monkeypatch.setattr(evaluator, "iou_distance_matrix",
                        lambda g, p: iou_distance_matrix(np.asarray(g, np.float64), np.asarray(p, np.float64)))
    promoted = evaluate_modes(path / "gt.pkl", path / "pred.pkl", ("v1.1",))["v1.1"]["DET_t"]
    assert abs(promoted - official) > 0.01


def test_the_case_builder_is_deterministic(tmp_path: Path) -> None:
    """Rebuilding every case (no devkit) gives the committed gt.pkl, pred.pkl and case.json byte for byte."""
    script = _script()
    for name in CASES:
        script.write_case(name, tmp_path / name)
        for file_name in ("gt.pkl", "pred.pkl", "case.json"):
            rebuilt = (tmp_path / name / file_name).read_bytes()
            assert rebuilt == (FIXTURES / name / file_name).read_bytes(), (name, file_name)


def test_the_devkit_still_gives_the_committed_numbers() -> None:
    """The devkit in its side venv accepts the committed te_edges submission and scores it as recorded."""
    path = FIXTURES / "te_edges"
    devkit_check(path / "pred.pkl")
    theirs = devkit_score(path / "gt.pkl", path / "pred.pkl")
    reference = _reference("te_edges", "v1.1")
    for key in ("DET_l", "DET_t", "TOP_ll", "TOP_lt", "DET_l_ch"):
        assert theirs[key] == reference[key], key
