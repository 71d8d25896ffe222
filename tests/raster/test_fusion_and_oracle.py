"""Output fusion, Bezier sampling, and the oracle round trip through topomask's evaluator."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from topomask.raster import BevGrid, DecodeOptions, bezier_sample, fuse
from topomask.raster.oracle import ORACLE_CONFIGS, hand_built_gt, oracle_submission, oracle_table
from topomask.raster.polyline import resample_arc

GRID = BevGrid.paper()


def _line(a: np.ndarray, b: np.ndarray, n: int = 11) -> np.ndarray:
    return a + np.linspace(0, 1, n)[:, None] * (b - a)


def test_fusion_is_mean_of_aligned_equidistant_paths() -> None:
    mask = _line(np.array([0.0, 0.0, 0.0]), np.array([20.0, 0.0, 0.0]))[None]
    bez = _line(np.array([0.0, 2.0, 1.0]), np.array([20.0, 2.0, 1.0]))[None]
    np.testing.assert_allclose(fuse(mask, bez)[0], mask[0] + [0.0, 1.0, 0.5])
    # A Bezier path running the other way is reversed to the mask path's direction.
    np.testing.assert_allclose(fuse(mask, bez[:, ::-1].copy())[0], mask[0] + [0.0, 1.0, 0.5])
    # Uniform-t Bezier samples are not equidistant; they are resampled by arc length first.
    ctrl = np.array([[[0.0, 2.0, 1.0], [1.0, 2.0, 1.0], [2.0, 2.0, 1.0], [20.0, 2.0, 1.0]]])
    uneven = bezier_sample(ctrl, 11)
    assert np.ptp(np.diff(uneven[0, :, 0])) > 1.0
    np.testing.assert_allclose(fuse(mask, uneven)[0], mask[0] + [0.0, 1.0, 0.5], atol=1e-9)
    # An invalid mask path keeps the Bezier path; torch gives the same as numpy.
    fused = fuse(np.concatenate([mask, mask]), np.concatenate([bez, bez]), np.array([True, False]))
    np.testing.assert_allclose(fused[1], bez[0])
    fused_t = fuse(torch.from_numpy(np.concatenate([mask, mask])), torch.from_numpy(np.concatenate([bez, bez])),
                   torch.tensor([True, False]))
    np.testing.assert_allclose(fused_t.numpy(), fused)
    with pytest.raises(ValueError, match="must both have shape"):
        fuse(mask, bez[:, :5])


def test_bezier_sample_numpy_and_torch() -> None:
    ctrl = np.random.default_rng(1).normal(size=(3, 4, 3))
    pts = bezier_sample(ctrl, 11)
    np.testing.assert_allclose(pts[:, 0], ctrl[:, 0])
    np.testing.assert_allclose(pts[:, -1], ctrl[:, 3])
    np.testing.assert_allclose(bezier_sample(torch.from_numpy(ctrl), 11).numpy(), pts)
    with pytest.raises(ValueError, match=r"\(\.\.\., 4, 3\)"):
        bezier_sample(ctrl[:, :3], 11)


@pytest.fixture(scope="module")
def hand_gt() -> dict:
    return hand_built_gt()


def test_hand_built_frames_are_valid_openlane_gt(hand_gt: dict) -> None:
    from topomask.metrics import evaluate

    for frame in hand_gt.values():
        for lane in frame["annotation"]["lane_centerline"]:
            pts = lane["points"]
            assert pts.shape == (11, 3) and pts.dtype == np.float32
            assert (np.abs(pts[:, 0]) <= 50).all() and (np.abs(pts[:, 1]) <= 25).all()
            np.testing.assert_allclose(resample_arc(pts, 11), pts, atol=5e-3)  # equidistant, as the val GT
    identity = {tok: {"predictions": {
        "lane_centerline": [{"id": ln["id"], "points": ln["points"], "confidence": 1.0}
                            for ln in f["annotation"]["lane_centerline"]],
        "traffic_element": [], "topology_lclc": f["annotation"]["topology_lclc"].astype(np.float32),
        "topology_lcte": f["annotation"]["topology_lcte"]}} for tok, f in hand_gt.items()}
    assert evaluate(hand_gt, identity)["DET_l"] == 1.0


def test_oracle_round_trip_meets_acceptance_on_hand_built_frames(hand_gt: dict) -> None:
    principal = oracle_table(hand_gt, GRID, DecodeOptions(fit_axis="principal"), configs=(ORACLE_CONFIGS[2],))[0]
    assert principal["DET_l"] >= 0.99 and principal["DET_l_ch"] >= 0.99
    rows = {r["config"]: r for r in oracle_table(hand_gt, GRID)}  # the paper's label-axis fit
    baseline, single, multi = (rows[c.name] for c in ORACLE_CONFIGS[:3])
    assert multi["DET_l"] >= 0.99
    # The proposal table's ordering holds for the oracle: multi < single < baseline in Chamfer error.
    assert multi["chamfer_mean_cm"] < single["chamfer_mean_cm"] < baseline["chamfer_mean_cm"]
    assert baseline["DET_l"] < 0.9


def test_oracle_arc_resampling_without_fit_recovers_lanes(hand_gt: dict) -> None:
    _, chamfers = oracle_submission(hand_gt, GRID, ORACLE_CONFIGS[2], DecodeOptions(variant="arc"))
    # Exact proposals on the curve: only the half-cell lost at the x edges of the grid (0.25 m) remains.
    assert chamfers.max() < 0.15
