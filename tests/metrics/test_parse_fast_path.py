"""The frame parser's fast path (:func:`topomask.metrics.schema._parse_frame_fast`) gives exactly the frame of the
checked path on well-formed frames, and declines (None) every frame the checked path rejects, so the checked path
still names the file, frame, instance and field."""

from __future__ import annotations

import copy
import importlib.util
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from topomask.metrics.schema import EvaluationInputError, Frame, _parse_frame_checked, _parse_frame_fast

_SPEC = importlib.util.spec_from_file_location(
    "topomask_benchmark_evaluate_speed", Path(__file__).resolve().parents[2] / "benchmarks" / "evaluate_speed.py")
_BENCHMARK = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(_BENCHMARK)
make_case = _BENCHMARK.make_case  # the benchmark's Subset-A-like frames: ~45 GT lanes, ~150 predictions, TEs

TOKEN = ("val", "00000", "0")


def _assert_same(a: Frame, b: Frame) -> None:
    assert a.token == b.token and a.lane_ids == b.lane_ids
    assert len(a.lanes) == len(b.lanes)
    assert all(x.dtype == y.dtype and np.array_equal(x, y) for x, y in zip(a.lanes, b.lanes))
    for name in ("lane_confidence", "traffic_boxes", "traffic_attribute", "traffic_confidence", "topology_lclc",
                 "topology_lcte"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y), name


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**16), frames=st.integers(1, 3))
def test_fast_path_gives_the_checked_frame(seed: int, frames: int) -> None:
    gt, pred = make_case(frames, seed=seed)
    for token in gt:
        for content, is_prediction in ((gt[token]["annotation"], False), (pred["results"][token]["predictions"], True)):
            fast = _parse_frame_fast(token, content, is_prediction)
            assert fast is not None
            _assert_same(fast, _parse_frame_checked(token, content, is_prediction, "file.pkl"))


def _frame() -> dict:
    """A predicted frame with lanes and traffic elements."""
    _, pred = make_case(1, seed=3)
    frame = next(iter(pred["results"].values()))["predictions"]
    assert len(frame["lane_centerline"]) >= 2 and frame["traffic_element"]
    return frame


def _lane(frame: dict) -> dict:
    return frame["lane_centerline"][1]


BREAKS = {
    "nan point": lambda f: _lane(f)["points"].__setitem__((0, 0), np.nan),
    "2-D points": lambda f: _lane(f).__setitem__("points", _lane(f)["points"][:, :2]),
    "list points": lambda f: _lane(f).__setitem__("points", _lane(f)["points"].tolist()),
    "string points": lambda f: _lane(f).__setitem__("points", _lane(f)["points"].astype(str)),
    "no id": lambda f: _lane(f).pop("id"),
    "duplicate id": lambda f: _lane(f).__setitem__("id", f["lane_centerline"][0]["id"]),
    "lane id reused by a traffic element": lambda f: f["traffic_element"][0].__setitem__("id", _lane(f)["id"]),
    "no confidence": lambda f: _lane(f).pop("confidence"),
    "inf confidence": lambda f: _lane(f).__setitem__("confidence", float("inf")),
    "string confidence": lambda f: _lane(f).__setitem__("confidence", "high"),
    "attribute 13": lambda f: f["traffic_element"][0].__setitem__("attribute", 13),
    "3-corner box": lambda f: f["traffic_element"][0].__setitem__("points", np.zeros((3, 2), np.float32)),
    "lclc shape": lambda f: f.__setitem__("topology_lclc", f["topology_lclc"][:-1]),
    "lclc above 1": lambda f: f["topology_lclc"].__setitem__((0, 0), 1.5),
    "no lcte": lambda f: f.pop("topology_lcte"),
    "no traffic elements key": lambda f: f.pop("traffic_element"),
}


@pytest.mark.parametrize("name", sorted(BREAKS))
def test_fast_path_declines_what_the_checked_path_rejects(name: str) -> None:
    frame = copy.deepcopy(_frame())
    BREAKS[name](frame)
    assert _parse_frame_fast(TOKEN, frame, True) is None
    with pytest.raises(EvaluationInputError, match=r"file\.pkl: frame \('val', '00000', '0'\)"):
        _parse_frame_checked(TOKEN, frame, True, "file.pkl")


def test_fast_path_declines_what_it_does_not_know_and_the_checked_path_accepts() -> None:
    """An integer confidence and a NumPy-integer attribute are valid; the fast path leaves them to the checked
    path, which gives the same frame as for a float / int."""
    frame = _frame()
    changed = copy.deepcopy(frame)
    _lane(changed)["confidence"] = 1
    changed["traffic_element"][0]["attribute"] = np.int64(changed["traffic_element"][0]["attribute"])
    assert _parse_frame_fast(TOKEN, changed, True) is None
    reference = copy.deepcopy(frame)
    _lane(reference)["confidence"] = 1.0
    checked = _parse_frame_checked(TOKEN, changed, True, None)
    _assert_same(checked, _parse_frame_checked(TOKEN, reference, True, None))
    assert _parse_frame_fast(TOKEN, reference, True) is not None
