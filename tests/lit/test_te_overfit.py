"""Overfit acceptance of the traffic-element branch (issue 16): tiny TopoMaskV3 with ``te=on`` fits 2 keyframes.

Runs ``benchmarks/overfit_te_tiny.py`` end to end (tiny synthetic world with traffic elements -> GT -> targets ->
lane + TE branches -> predictions written by ``topomask.lit.predictions`` -> ``topomask.metrics``) on the two
consecutive keyframes of the seed-4 tiny world with 12 centerlines and 2 traffic elements each, 2 of them linked
to lanes, and parses its ``OVERFIT_TE_RESULT`` line. Required (v1.1, mask output): DET_t >= 0.9 and
TOP_lt >= 0.8. DET_t averages the AP of all 13 attributes and scores 1.0 an attribute with neither GT nor
predictions (the devkit's rule, ../shared/specs/metrics.md), so on these frames, whose GT holds 2 attributes,
an untrained branch starts at 11/13 = 0.846 (measured after 4 steps); DET_t >= 0.9 needs the two present
attributes' APs to sum to 0.7 or more (measured at the stop: 1.0, both at AP 1). TOP_lt needs the controlled
lanes detected too, so the lanes must fit as in
``tests/lit/test_overfit.py``. ``TOPOMASK_SKIP_OVERFIT=1`` leaves it out of a quick local run.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "overfit_te_tiny.py"
RESULT_TAG = "OVERFIT_TE_RESULT "


@pytest.mark.slow
@pytest.mark.training
@pytest.mark.skipif(os.environ.get("TOPOMASK_SKIP_OVERFIT") == "1",
                    reason="TOPOMASK_SKIP_OVERFIT=1: the overfit training was left out on request")
def test_te_branch_overfits_two_synthetic_keyframes(tmp_path) -> None:
    result = subprocess.run([sys.executable, str(SCRIPT), "--work", str(tmp_path), "--max-steps", "600"],
                            capture_output=True, text=True, timeout=3600)
    lines = [line for line in result.stdout.splitlines() if line.startswith(RESULT_TAG)]
    assert lines, result.stdout[-3000:] + result.stderr[-3000:]
    scores = json.loads(lines[-1][len(RESULT_TAG):])
    mask = scores["v1.1"]["mask"]
    assert result.returncode == 0 and scores["reached"], scores
    assert mask["DET_t"] >= 0.9 and mask["TOP_lt"] >= 0.8, scores
