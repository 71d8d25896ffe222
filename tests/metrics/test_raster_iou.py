"""Lane-raster IoU (topomask.metrics.raster_iou): exact cases, properties, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from topomask.metrics.raster_iou import lane_raster_iou, raster_iou_grid

GRID = raster_iou_grid("r50")


def gt_frames(*frames: list[np.ndarray]) -> dict:
    return {("val", "seg", str(i)): {"annotation": {"lane_centerline": [{"points": p} for p in lanes]}}
            for i, lanes in enumerate(frames)}


def submission(*frames: list[np.ndarray]) -> dict:
    return {"results": {("val", "seg", str(i)): {"predictions": {"lane_centerline": [
        {"id": j, "points": p, "confidence": 1.0} for j, p in enumerate(lanes)]}} for i, lanes in enumerate(frames)}}


def straight(y: float, x0: float = -40.0, x1: float = 40.0) -> np.ndarray:
    xs = np.linspace(x0, x1, 11)
    return np.stack([xs, np.full_like(xs, y), np.zeros_like(xs)], 1)


def test_exact_values_of_simple_layouts() -> None:
    gt = gt_frames([straight(0.0)], [straight(5.0)], [])
    assert lane_raster_iou(gt, submission([straight(0.0)], [straight(5.0)], [])) == 1.0
    # disjoint lanes 10 m apart share no pixel; an empty frame predicted empty scores 1
    assert lane_raster_iou(gt, submission([straight(10.0)], [], [])) == pytest.approx(1.0 / 3.0)
    # half the length, same line: the predicted band lies inside the GT band, IoU about 1/2
    half = lane_raster_iou(gt_frames([straight(0.0)]), submission([straight(0.0, -40.0, 0.0)]))
    assert 0.45 < half < 0.55


def test_width_is_in_metres() -> None:
    gt, pred = gt_frames([straight(0.0)]), submission([straight(1.5)])
    # 1.5 m apart: 2 m bands overlap by 0.5 m of a 3.5 m union (~0.14-0.25 after pixel rounding), 4 m bands
    # by 2.5 m of 5.5 m (~0.45)
    narrow, wide = lane_raster_iou(gt, pred, GRID, width_m=2.0), lane_raster_iou(gt, pred, GRID, width_m=4.0)
    assert 0.1 < narrow < 0.3 and 0.4 < wide < 0.55


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.floats(-45, 45), st.floats(-20, 20), st.floats(-45, 45), st.floats(-20, 20)),
                min_size=1, max_size=5),
       st.lists(st.tuples(st.floats(-45, 45), st.floats(-20, 20), st.floats(-45, 45), st.floats(-20, 20)),
                max_size=5))
def test_properties(gt_segments, pred_segments) -> None:
    to_lanes = lambda segs: [np.array([[a, b, 0.0], [c, d, 0.0]]) for a, b, c, d in segs]  # noqa: E731
    gt_lanes, pred_lanes = to_lanes(gt_segments), to_lanes(pred_segments)
    value = lane_raster_iou(gt_frames(gt_lanes), submission(pred_lanes))
    assert 0.0 <= value <= 1.0
    # symmetric in GT and prediction, 1 for itself, monotone: adding the GT lanes to a prediction never lowers it
    assert value == pytest.approx(lane_raster_iou(gt_frames(pred_lanes), submission(gt_lanes)))
    assert lane_raster_iou(gt_frames(gt_lanes), submission(gt_lanes)) == 1.0
    assert lane_raster_iou(gt_frames(gt_lanes), submission(pred_lanes + gt_lanes)) >= value - 1e-12


def test_bad_input_names_the_problem() -> None:
    with pytest.raises(KeyError, match="has no entry"):
        lane_raster_iou(gt_frames([straight(0.0)]), {"results": {}})
    with pytest.raises(ValueError, match="no GT frames"):
        lane_raster_iou({}, submission())
    with pytest.raises(ValueError, match="unknown range"):
        raster_iou_grid("r75")
