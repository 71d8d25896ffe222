"""The extent diagnosis (:mod:`topomask.metrics.extent`) on frames whose answer is known by construction."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from topomask.metrics.extent import diagnose, point_to_polyline


def _lane(x0: float, x1: float, y: float, n: int = 11) -> np.ndarray:
    """A straight lane (n, 3) from x0 to x1 at lateral offset y, on the ego z=0 plane (metres)."""
    return np.stack([np.linspace(x0, x1, n), np.full(n, y), np.zeros(n)], axis=1)


GT_LANES = [_lane(-40.0, -10.0, 0.0), _lane(5.0, 35.0, 3.5), _lane(-30.0, 30.0, -7.0)]


def _frames(predicted: list[list[tuple[np.ndarray, float]]]) -> tuple[dict, dict]:
    gt = {("val", "s", i): {"annotation": {"lane_centerline": [{"points": p} for p in GT_LANES]}}
          for i in range(len(predicted))}
    pred = {("val", "s", i): {"predictions": {"lane_centerline": [{"points": p, "confidence": c} for p, c in lanes]}}
            for i, lanes in enumerate(predicted)}
    return gt, pred


def test_the_gt_itself_is_one_whole_piece_per_lane() -> None:
    d = diagnose(*_frames([[(lane, 0.9) for lane in GT_LANES]] * 2))
    assert (d.frames, d.gt_lanes, d.predictions, d.along_no_gt_lane) == (2, 6, 6, 0)
    assert d.pieces_per_gt_lane == 1.0 and d.share_one_piece == 1.0 and d.coverage == 1.0
    assert d.ceiling == {"1": 1.0, "2": 1.0, "3": 1.0}
    assert d.nearest["start_m"] == d.nearest["end_m"] == d.nearest["lateral_m"] == 0.0
    assert d.nearest["gt_length_m"] == d.nearest["pred_length_m"] == 30.0


def test_three_short_pieces_cover_a_lane_but_none_is_within_a_frechet_threshold() -> None:
    thirds = [_lane(x, x + 10.0, 0.0) for x in (-40.0, -30.0, -20.0)]
    d = diagnose(*_frames([[(p, 0.8) for p in thirds]]))
    assert d.predictions == 3 and d.along_no_gt_lane == 0
    assert d.share_three_or_more == pytest.approx(1 / 3) and d.share_without_piece == pytest.approx(2 / 3)
    assert d.pieces_per_gt_lane == 1.0  # 3 on the first lane, 0 on the others
    assert d.coverage == pytest.approx((1.0 + 0 + 0) / 3)
    assert d.ceiling == {"1": 0.0, "2": 0.0, "3": 0.0}  # a whole lane's ends are 20 m from any third's
    assert d.nearest["lanes"] == 1.0 and d.nearest["lateral_m"] == 0.0 and d.nearest["start_m"] >= 10.0
    assert d.nearest["share_ends_over_twice_lateral"] == 1.0


def test_a_lateral_shift_is_a_path_error_and_the_ends_move_with_it() -> None:
    d = diagnose(*_frames([[(lane + np.array([0.0, 0.4, 0.0]), 0.9) for lane in GT_LANES]]))
    assert d.pieces_per_gt_lane == 1.0 and d.ceiling["1"] == 1.0
    assert d.nearest["lateral_m"] == pytest.approx(0.4) and d.nearest["start_m"] == pytest.approx(0.4)
    assert d.nearest["share_ends_over_twice_lateral"] == 0.0


def test_predictions_under_the_confidence_and_far_from_every_lane_are_told_apart() -> None:
    far = _lane(-40.0, -10.0, 20.0)
    d = diagnose(*_frames([[(GT_LANES[0], 0.2), (far, 0.9)]]), min_confidence=0.5)
    assert d.predictions == 1 and d.along_no_gt_lane == 1 and d.share_without_piece == 1.0
    assert diagnose(*_frames([[(GT_LANES[0], 0.2)]]), min_confidence=0.1).share_one_piece == pytest.approx(1 / 3)


def test_a_gt_frame_without_predictions_is_named() -> None:
    gt, _ = _frames([[]])
    with pytest.raises(KeyError, match="has no predictions"):
        diagnose(gt, {})


coordinates = st.floats(-50.0, 50.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(coordinates, coordinates), min_size=2, max_size=8),
       st.lists(st.tuples(coordinates, coordinates), min_size=1, max_size=8), st.floats(0.0, 1.0))
def test_point_to_polyline_is_the_nearest_point_of_any_segment(vertices: list, points: list, t: float) -> None:
    polyline, query = np.asarray(vertices), np.asarray(points)
    d = point_to_polyline(query, polyline)
    vertex = np.linalg.norm(query[:, None] - polyline[None], axis=2).min(axis=1)
    assert np.all(d >= 0) and np.all(d <= vertex + 1e-9)  # never further than the nearest vertex
    on_segment = polyline[0] + t * (polyline[1] - polyline[0])
    assert point_to_polyline(on_segment[None], polyline)[0] == pytest.approx(0.0, abs=1e-9)
    dense = np.concatenate([np.linspace(a, b, 2001) for a, b in itertools.pairwise(polyline)])
    brute = np.linalg.norm(query[:, None] - dense[None], axis=2).min(axis=1)
    spacing = max(np.linalg.norm(np.diff(polyline, axis=0), axis=1)) / 2000
    assert np.all(d <= brute + 1e-9) and np.all(brute <= d + spacing)
