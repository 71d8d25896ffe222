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


def test_representation_is_exact_and_single_polynomial_is_the_limit(synth: dict) -> None:
    assert len(synth) >= 6
    multi = ORACLE_CONFIGS[2]
    arc = oracle_table(synth, GRID, DecodeOptions(variant="arc", fit_axis="principal"), configs=(multi,))[0]
    assert arc["DET_l_ch"] >= 0.99 and arc["chamfer_max_cm"] < 50.0  # exact proposals, sorted: no fit needed
    baseline = oracle_table(synth, GRID, configs=(ORACLE_CONFIGS[0],))[0]
    assert arc["chamfer_mean_cm"] < baseline["chamfer_mean_cm"] / 5
    _, chamfers = oracle_submission(synth, GRID, multi, DecodeOptions(fit_axis="principal"))
    lanes = [lane for frame in synth.values() for lane in gt_lanes(frame)]
    for i in np.flatnonzero(chamfers >= 0.5):  # only lanes that turn a corner miss with one P4 fit
        step = np.diff(lanes[i][:, :2], axis=0)
        assert np.degrees(np.ptp(np.unwrap(np.arctan2(step[:, 1], step[:, 0])))) > 60.0
