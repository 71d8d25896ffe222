"""Oracle round trip on real AV2 frames (``topomask.gt`` on ../shared/data/av2-api-testdata), +-50 m."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from topomask.raster import BevGrid, DecodeOptions, build_targets, decode_masks
from topomask.raster.oracle import ORACLE_CONFIGS, gt_lanes, oracle_submission, oracle_table, real_av2_gt

AV2_TESTDATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "av2-api-testdata"
GRID = BevGrid.paper()


@pytest.fixture(scope="module")
def real_gt() -> dict:
    if not AV2_TESTDATA.is_dir():
        pytest.skip(f"real AV2 test logs not found at {AV2_TESTDATA}")
    gt = real_av2_gt(AV2_TESTDATA, frames_per_log=4)
    assert len(gt) == 16
    return gt


def _heading_change_deg(points: np.ndarray) -> float:
    step = np.diff(points[:, :2], axis=0)
    return float(np.degrees(np.ptp(np.unwrap(np.arctan2(step[:, 1], step[:, 0])))))


def test_principal_axis_oracle_meets_acceptance(real_gt: dict) -> None:
    row = oracle_table(real_gt, GRID, DecodeOptions(fit_axis="principal"), configs=(ORACLE_CONFIGS[2],))[0]
    assert row["lanes"] > 500
    assert row["DET_l"] >= 0.99 and row["DET_l_ch"] >= 0.99
    assert row["chamfer_mean_cm"] < 5.0


def test_paper_fit_loses_only_turning_lanes(real_gt: dict) -> None:
    rows = {r["config"]: r for r in oracle_table(real_gt, GRID, configs=ORACLE_CONFIGS[:3])}
    baseline, single, multi = (rows[c.name] for c in ORACLE_CONFIGS[:3])
    assert multi["DET_l"] > single["DET_l"] > baseline["DET_l"]
    assert multi["chamfer_mean_cm"] < single["chamfer_mean_cm"] < baseline["chamfer_mean_cm"]
    _, chamfers = oracle_submission(real_gt, GRID, ORACLE_CONFIGS[2], DecodeOptions())
    lanes = [lane for frame in real_gt.values() for lane in gt_lanes(frame)]
    failing = np.flatnonzero(chamfers >= 0.5)
    assert len(failing) > 0  # the documented shortfall of y = f(x) on intersection connectors
    assert all(_heading_change_deg(lanes[i]) > 45.0 for i in failing)


def test_real_targets_and_torch_decoder(real_gt: dict) -> None:
    frame = next(iter(real_gt.values()))
    lanes = gt_lanes(frame)
    t = build_targets(lanes, GRID)
    assert not (t.masks & ~t.fg).any()
    for i, lane in enumerate(lanes[:10]):
        rc = GRID.world_to_grid(lane[:, :2])
        ii, jj = np.nonzero(t.fg[i])
        landed = np.stack([ii, jj], 1) + t.offsets[i][:, ii, jj].T
        a, b = rc[:-1], rc[1:]
        ab = b - a
        s = np.clip(((landed[:, None] - a) * ab).sum(-1) / np.maximum((ab**2).sum(-1), 1e-12), 0, 1)
        d = np.linalg.norm(a + s[..., None] * ab - landed[:, None], axis=-1).min(axis=1)
        assert d.max() < 1e-4
    prob = t.masks.astype(np.float32)
    ours, valid = decode_masks(prob, t.labels, t.offsets, t.heights, GRID, fit_axis="principal")
    tch, tch_valid = decode_masks(torch.from_numpy(prob), torch.from_numpy(t.labels), torch.from_numpy(t.offsets),
                                  torch.from_numpy(t.heights), GRID, fit_axis="principal")
    assert np.array_equal(valid, tch_valid.numpy())
    np.testing.assert_allclose(tch.numpy(), ours, atol=2e-5)
