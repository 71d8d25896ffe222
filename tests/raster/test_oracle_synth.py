"""Oracle round trip on frames of a small synthetic world (``topomask.synth``, written as AV2 logs)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from topomask.raster import BevGrid, DecodeOptions
from topomask.raster.oracle import ORACLE_CONFIGS, gt_lanes, oracle_submission, oracle_table
from topomask.raster.report import synth_gt

GRID = BevGrid.paper()


@pytest.fixture(scope="module")
def synth(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return synth_gt(Path(tmp_path_factory.mktemp("synth")) / "world")


def _heading_change_deg(points: np.ndarray) -> float:
    step = np.diff(points[:, :2], axis=0)
    return float(np.degrees(np.ptp(np.unwrap(np.arctan2(step[:, 1], step[:, 0])))))


def test_mid_block_lines_turn_no_more_than_real_ones(synth: dict) -> None:
    """Real AV2 r50 mid-block centre lines turn < 50 degrees (``benchmarks/lane_shape_stats.py``); so do ours,
    while intersection lines still carry the 90-degree turns."""
    lines = [lane for frame in synth.values() for lane in frame["annotation"]["lane_centerline"]]
    turns = {flag: [_heading_change_deg(np.asarray(x["points"])) for x in lines
                    if x["is_intersection_or_connector"] == flag] for flag in (False, True)}
    assert len(turns[False]) > 50 and len(turns[True]) > 50
    assert max(turns[False]) < 50.0
    assert max(turns[True]) > 60.0


def test_principal_axis_oracle_meets_acceptance(synth: dict) -> None:
    assert len(synth) >= 6
    multi = ORACLE_CONFIGS[2]
    row = oracle_table(synth, GRID, DecodeOptions(fit_axis="principal"), configs=(multi,))[0]
    assert row["lanes"] > 100
    assert row["DET_l"] >= 0.99 and row["DET_l_ch"] >= 0.99
    assert row["chamfer_mean_cm"] < 5.0
    _, chamfers = oracle_submission(synth, GRID, multi, DecodeOptions(fit_axis="principal"))
    assert np.all(chamfers < 0.5)  # one P4 fit per lane follows every synthetic lane


def test_representation_is_exact_and_beats_the_baseline(synth: dict) -> None:
    multi = ORACLE_CONFIGS[2]
    arc = oracle_table(synth, GRID, DecodeOptions(variant="arc", fit_axis="principal"), configs=(multi,))[0]
    assert arc["DET_l_ch"] >= 0.99 and arc["chamfer_max_cm"] < 50.0  # exact proposals, sorted: no fit needed
    baseline = oracle_table(synth, GRID, configs=(ORACLE_CONFIGS[0],))[0]
    assert arc["chamfer_mean_cm"] < baseline["chamfer_mean_cm"] / 5
    lanes = [lane for frame in synth.values() for lane in gt_lanes(frame)]
    assert arc["lanes"] == len(lanes)
