"""Overfit acceptance: tiny TopoMaskV3 (BDA, the default) fits 2 synthetic keyframes.

Runs ``benchmarks/overfit_tiny.py`` end to end (synthetic world -> GT -> targets -> BEV -> decoder ->
raster decoding -> evaluator) and parses its ``OVERFIT_RESULT`` line (v1.1 metrics of every output and of the
constant baseline). Required, on the same two frames:

* mask output: DET_l >= 0.9 and OLS_l >= 0.8, beating the constant-prediction baseline (the union of both
  frames' GT lanes predicted for each: DET_l 0.636, OLS_l 0.758) by :data:`MARGIN` in DET_l and above it in OLS_l
  (the baseline carries the GT adjacency, so its TOP_ll is 1.0 and its OLS_l is high; the 0.8 target already
  exceeds it);
* Bezier output: DET_l >= :data:`BEZIER_DET` (0 before training; BDA's attention follows the Bezier head's control
  points, so that head must learn too). The test does not ask it to beat the constant baseline: the Bezier path
  converges more slowly (docs/model.md, "Overfit check"; 0.334 after 350 steps at the preset's learning rate).

The training runs at :data:`LR` with the PV + BEV backbones at the same rate (the tiny preset's 1e-3 with the
backbones at 0.1x needed 350-400 steps) and is scored every 25 steps; it stops at the first evaluation where every
target holds. Measured with one thread: reached at step 200 on a 2-core AVX2 AMD (mask DET_l 0.962, OLS_l 0.804,
Bezier DET_l 0.589; 311 s of training) and at step 225 on a 2-core AVX-512 AMD (0.963 / 0.834 / 0.768, with the
machine loaded by other jobs). It is part of the default run (and of CI). ``TOPOMASK_SKIP_OVERFIT=1`` leaves it out
of a quick local run.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "overfit_tiny.py"
RESULT_TAG = "OVERFIT_RESULT "
MARGIN = 0.2
BEZIER_DET = 0.3
#: the base learning rate of the run (the tiny preset's is 1e-3); the backbones train at the same rate
LR = 3e-3
#: the constant baseline's DET_l on the benchmark's two frames (the union of their GT lanes)
CONSTANT_DET = 0.636


def _result(stdout: str) -> dict:
    lines = [line for line in stdout.splitlines() if line.startswith(RESULT_TAG)]
    assert lines, f"no {RESULT_TAG.strip()} line in:\n{stdout[-3000:]}"
    return json.loads(lines[-1][len(RESULT_TAG):])


@pytest.mark.slow
@pytest.mark.training
@pytest.mark.skipif(os.environ.get("TOPOMASK_SKIP_OVERFIT") == "1",
                    reason="TOPOMASK_SKIP_OVERFIT=1: the ~4 min overfit training was left out on request")
def test_tiny_model_overfits_two_synthetic_keyframes(tmp_path) -> None:
    result = subprocess.run([sys.executable, str(SCRIPT), "--work", str(tmp_path), "--max-steps", "600",
                             "--eval-every", "25", "--lr", str(LR), "--encoder-lr-mult", "1.0",
                             "--bezier-det", str(BEZIER_DET)], capture_output=True, text=True, timeout=3600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    scores = _result(result.stdout)
    assert scores["reached"]
    mask, bezier, constant = (scores["v1.1"][name] for name in ("mask", "bezier", "constant"))
    assert constant["DET_l"] == pytest.approx(CONSTANT_DET, abs=5e-4)
    assert mask["DET_l"] >= 0.9 and mask["OLS_l"] >= 0.8
    assert mask["DET_l"] >= constant["DET_l"] + MARGIN and mask["OLS_l"] > constant["OLS_l"], scores
    assert bezier["DET_l"] >= BEZIER_DET, scores
