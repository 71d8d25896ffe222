"""Property tests (hypothesis) on the distances and the AP."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.metrics.builders import as_perfect_submission, gt_frame, pred_frame
from topomask.metrics import evaluate
from topomask.metrics.distances import lane_distance_matrices


@st.composite
def polylines(draw: st.DrawFn, n_points: int | None = None) -> np.ndarray:
    """A smooth random (K, 3) lane inside the +-50 x +-25 m box."""
    k = n_points or draw(st.integers(2, 15))
    rs = np.random.RandomState(draw(st.integers(0, 2**31 - 1)))
    start = rs.uniform([-45, -22, -2], [45, 22, 2])
    heading = rs.uniform(-np.pi, np.pi)
    length = rs.uniform(2, 40)
    curvature = rs.uniform(-0.05, 0.05)
    s = np.linspace(0, length, k)
    theta = heading + curvature * s
    xy = start[:2] + np.cumsum(np.stack([np.cos(theta), np.sin(theta)], 1) * (length / max(k - 1, 1)), 0)
    z = start[2] + rs.uniform(-0.05, 0.05) * s
    return np.concatenate([xy, z[:, None]], 1).astype(np.float32)


@settings(max_examples=150, deadline=None)
@given(polylines(), polylines())
def test_frechet_is_at_least_chamfer(gt: np.ndarray, pred: np.ndarray) -> None:
    chamfer, frechet = lane_distance_matrices([gt], [pred])
    if chamfer[0, 0] < 1024:
        assert frechet[0, 0] >= chamfer[0, 0] - 1e-12


@settings(max_examples=150, deadline=None)
@given(polylines(), polylines())
def test_reversing_a_polyline_keeps_chamfer(gt: np.ndarray, pred: np.ndarray) -> None:
    forward, _ = lane_distance_matrices([gt], [pred])
    backward, _ = lane_distance_matrices([gt], [pred[::-1].copy()])
    np.testing.assert_allclose(backward, forward, rtol=1e-12, atol=1e-12)


def _frames(draw: st.DrawFn, n_frames: int) -> dict:
    gt = {}
    for f in range(n_frames):
        n = draw(st.integers(0, 6))
        lanes = [draw(polylines(11)) for _ in range(n)]
        lanes = [lane + np.float32([0, 0, 5 * k]) for k, lane in enumerate(lanes)]  # keep lanes apart in z
        lclc = np.array(draw(st.lists(st.integers(0, 1), min_size=n * n, max_size=n * n)), np.int8).reshape(n, n)
        gt[("val", "00000", str(f))] = gt_frame(lanes, lclc)
    return gt


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_perfect_submission_scores_one(data: st.DataObject) -> None:
    gt = _frames(data.draw, data.draw(st.integers(1, 4)))
    for mode in ("v1.1", "remapped", "fixed"):
        m = evaluate(gt, as_perfect_submission(gt), mode)
        assert m["DET_l"] == 1.0 and m["DET_l_ch"] == 1.0
        if any(len(f["annotation"]["lane_centerline"]) for f in gt.values()):
            assert m["TOP_ll"] == 1.0 and m["OLS_l"] == 1.0


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_permuting_instances_keeps_scores_on_tie_free_data(data: st.DataObject) -> None:
    gt = _frames(data.draw, 3)
    rs = np.random.RandomState(data.draw(st.integers(0, 2**31 - 1)))
    pred = {"results": {}}
    permuted_gt, permuted_pred = {}, {"results": {}}
    for token, frame in gt.items():
        lanes = [lane["points"] for lane in frame["annotation"]["lane_centerline"]]
        n_pred = len(lanes) + 3
        pts = [lane + rs.normal(0, 0.6, lane.shape).astype(np.float32) for lane in lanes]
        pts += [data.draw(polylines(11)) for _ in range(n_pred - len(lanes))]
        conf = rs.permutation(n_pred) / n_pred + rs.uniform(0, 1e-3, n_pred)  # distinct
        topo = rs.uniform(0, 1, (n_pred, n_pred))
        pred["results"][token] = _pred(pts, conf, topo)
        p_perm = rs.permutation(n_pred)
        permuted_pred["results"][token] = _pred([pts[i] for i in p_perm], conf[p_perm], topo[np.ix_(p_perm, p_perm)])
        g_perm = rs.permutation(len(lanes))
        lclc = frame["annotation"]["topology_lclc"]
        permuted_gt[token] = gt_frame([lanes[i] for i in g_perm], lclc[np.ix_(g_perm, g_perm)])
    for mode in ("v1.1", "remapped", "fixed"):
        a = evaluate(gt, pred, mode)
        b = evaluate(permuted_gt, permuted_pred, mode)
        for key in ("DET_l", "DET_l_ch", "TOP_ll", "OLS_l"):
            assert abs(a[key] - b[key]) < 1e-6, (mode, key)


def _pred(points: list, conf: np.ndarray, topo: np.ndarray) -> dict:
    return pred_frame(points, conf.tolist(), topo)
