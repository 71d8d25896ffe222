"""Hand-computed cases for each rule of the OpenLane-V2 metrics (docs/reference/openlane-v2-metrics.md)."""

import numpy as np
import pytest

from tests.metrics.builders import gt_frame, pred_frame, straight_lane
from topomask.metrics import evaluate, evaluate_modes
from topomask.metrics.distances import lane_distance_matrices, relaxation_factors

TOKEN = ("val", "00000", "0")


def test_nearest_gt_only_matching_rule() -> None:
    """VectorMapNet rule: the second prediction's nearest GT is taken, so it is an FP although
    another free GT lies within the threshold (Hungarian matching would score 1.0)."""
    a, b = straight_lane(0.0), straight_lane(1.5)
    gt = {TOKEN: gt_frame([a, b])}
    pred = {TOKEN: pred_frame([straight_lane(0.0), straight_lane(0.7)], [0.9, 0.8])}
    m = evaluate(gt, pred)
    # PR points: (recall 0.5, precision 1), (0.5, 0.5): levels 0.0..0.5 reach precision 1 -> 6/11.
    for t in ("1.0", "2.0", "3.0"):
        assert m["DET_l_per_threshold"][t] == pytest.approx(6 / 11, abs=1e-7)


def test_recall_levels_compare_in_float32_like_numpy_1_23() -> None:
    """7 of 10 GT found with precision 1: the devkit under its NumPy 1.23 pin counts float32 recall 0.7
    as reaching level 0.7 (value-based casting compares in float32), so AP = 8/11, not 7/11."""
    lanes = [straight_lane(2.0 * k - 9) for k in range(10)]
    gt = {TOKEN: gt_frame(lanes)}
    pred = {TOKEN: pred_frame(lanes[:7], [0.9 - 0.01 * k for k in range(7)])}
    assert evaluate(gt, pred)["DET_l"] == pytest.approx(8 / 11, abs=1e-7)


def test_ego_relaxation_factor() -> None:
    near, far = straight_lane(0.0, 10, 30), straight_lane(0.0, 120, 140)
    np.testing.assert_allclose(relaxation_factors([near, far]), [1 - 0.005 * 10, 0.5])
    shifted = near + np.float32([0, 0.5, 0])
    chamfer, frechet = lane_distance_matrices([near], [shifted])
    assert chamfer[0, 0] == pytest.approx(0.5 * 0.95)
    assert frechet[0, 0] == pytest.approx(0.5 * 0.95)


def test_reversed_prediction_fails_frechet_but_not_chamfer() -> None:
    lane = straight_lane(0.0, 0, 20)
    gt = {TOKEN: gt_frame([lane])}
    pred = {TOKEN: pred_frame([lane[::-1].copy()], [1.0])}
    m = evaluate(gt, pred)
    assert m["DET_l"] == 0.0
    assert m["DET_l_ch"] == pytest.approx(1.0)


def test_closed_gt_curve_drops_its_last_point_for_chamfer() -> None:
    loop = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 0, 0]], np.float32)
    pred = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0]], np.float32)
    chamfer, _ = lane_distance_matrices([loop], [pred])
    assert chamfer[0, 0] == pytest.approx(0.0)


def test_dataset_level_empty_rules() -> None:
    empty_gt = {TOKEN: gt_frame([])}
    assert evaluate(empty_gt, {TOKEN: pred_frame([], [])})["DET_l"] == 1.0
    assert evaluate(empty_gt, {TOKEN: pred_frame([straight_lane(0)], [0.5])})["DET_l"] == 0.0
    assert evaluate({TOKEN: gt_frame([straight_lane(0)])}, {TOKEN: pred_frame([], [])})["DET_l"] == 0.0
    # no frame with GT lanes: TOP_ll is 0 by the devkit's rule
    assert evaluate(empty_gt, {TOKEN: pred_frame([], [])})["TOP_ll"] == 0.0


def test_topology_modes_rank_low_scores_differently() -> None:
    """Edge 0 -> 1 predicted at 0.3, and a spurious 1 -> 0 at 0.02."""
    lanes = [straight_lane(0.0, -40, 0), straight_lane(0.0, 0, 40)]
    gt = {TOKEN: gt_frame(lanes, [[0, 1], [0, 0]])}
    pred = {TOKEN: pred_frame(lanes, [0.9, 0.8], [[0, 0.3], [0.02, 0]])}
    m = evaluate_modes(gt, pred)
    # v1.1: 0.3 is invisible: out(0) and in(1) score 0, out(1) and in(0) have no GT and nothing ranked: 1.
    assert m["v1.1"]["TOP_ll"] == pytest.approx(0.5)
    # remapped: 0.3 -> 1.3 is ranked, 0.02 stays below 0.05: all four vertex APs are 1.
    assert m["remapped"]["TOP_ll"] == pytest.approx(1.0)
    # fixed: both are ranked (> 0.01): out(1) and in(0) now have a ranked FP with no GT: 0.
    assert m["fixed"]["TOP_ll"] == pytest.approx(0.5)
    assert m["v1.1"]["OLS_l"] == pytest.approx((1 + 1 + np.sqrt(0.5)) / 3)


def test_unmatched_gt_penalises_edge_free_rows() -> None:
    """One of three GT lanes has no prediction: every edge-free row/column of the frame scores 0."""
    lanes = [straight_lane(0.0, -40, -10), straight_lane(0.0, -10, 20), straight_lane(10.0, -40, 40)]
    gt = {TOKEN: gt_frame(lanes, [[0, 1, 0], [0, 0, 0], [0, 0, 0]])}
    pred = {TOKEN: pred_frame(lanes[:2], [0.9, 0.8], [[0, 0.9], [0, 0]])}
    m = evaluate(gt, pred)
    # out: v0 has its edge ranked first -> 1; v1, v2 (no GT edge) see penalty entries -> 0.
    # in:  v1 -> 1; v0, v2 -> 0.  Mean over 6 vertex-directions = 2/6.
    assert m["TOP_ll"] == pytest.approx(2 / 6)


def test_self_loop_above_threshold_is_a_false_positive() -> None:
    lanes = [straight_lane(0.0)]
    gt = {TOKEN: gt_frame(lanes)}
    assert evaluate(gt, {TOKEN: pred_frame(lanes, [1.0], [[0.9]])})["TOP_ll"] == 0.0
    assert evaluate(gt, {TOKEN: pred_frame(lanes, [1.0], [[0.4]])})["TOP_ll"] == 1.0


def test_traffic_elements_give_det_t_top_lt_and_ols() -> None:
    lanes = [straight_lane(0.0)]
    gt = {TOKEN: gt_frame(lanes)}
    box = np.array([[10, 10], [50, 60]], np.float32)
    gt[TOKEN]["annotation"]["traffic_element"] = [{"id": 100, "category": 1, "attribute": 1, "points": box}]
    gt[TOKEN]["annotation"]["topology_lcte"] = np.ones((1, 1), np.int8)
    pred = {TOKEN: pred_frame(lanes, [1.0])}
    pred[TOKEN]["predictions"]["traffic_element"] = [
        {"id": 100, "attribute": 1, "points": box + 1, "confidence": 0.7}
    ]
    pred[TOKEN]["predictions"]["topology_lcte"] = np.array([[0.8]])
    m = evaluate(gt, pred)
    assert m["DET_t"] == pytest.approx(1.0)  # every attribute: matched, or neither GT nor predictions
    assert m["TOP_lt"] == pytest.approx(1.0)
    assert m["OLS"] == pytest.approx((m["DET_l"] + 1 + np.sqrt(m["TOP_ll"]) + 1) / 4)
    assert "DET_t" not in evaluate({TOKEN: gt_frame(lanes)}, {TOKEN: pred_frame(lanes, [1.0])})


def test_workers_give_identical_results() -> None:
    rs = np.random.RandomState(0)
    gt, pred = {}, {}
    for f in range(24):
        lanes = [straight_lane(3.0 * k - 10, z=rs.uniform(-1, 1)) for k in range(6)]
        token = ("val", "00001", str(f))
        gt[token] = gt_frame(lanes, rs.randint(0, 2, (6, 6)))
        noisy = [lane + rs.normal(0, 0.5, lane.shape).astype(np.float32) for lane in lanes]
        pred[token] = pred_frame(noisy, rs.uniform(0, 1, 6), rs.uniform(0, 1, (6, 6)))
    assert evaluate_modes(gt, pred, workers=2) == evaluate_modes(gt, pred, workers=1)


def test_workers_keep_the_serial_tie_order_across_frames() -> None:
    """Confidences on a 0.25 grid tie across frames; the AP ranks the frames' concatenation, so the
    blocks the workers pool must come back in GT order for the tie order (and the score) to stay."""
    rs = np.random.RandomState(1)
    gt, pred = {}, {}
    for f in range(40):
        lanes = [straight_lane(3.0 * k - 10) for k in range(5)]
        token = ("val", "00002", str(f))
        gt[token] = gt_frame(lanes, rs.randint(0, 2, (5, 5)))
        noisy = [lane + rs.normal(0, 1.2, lane.shape).astype(np.float32) for lane in lanes]
        pred[token] = pred_frame(noisy, rs.randint(1, 4, 5) / 4.0, rs.randint(0, 5, (5, 5)) / 4.0)
    serial = evaluate_modes(gt, pred, workers=1)
    assert 0.0 < serial["v1.1"]["DET_l"] < 1.0
    for workers in (2, 3):
        assert evaluate_modes(gt, pred, workers=workers) == serial
