"""Overfit acceptance: tiny TopoMaskV3 fits 2 synthetic keyframes (mask path DET_l >= 0.9, OLS_l >= 0.8).

Runs ``benchmarks/overfit_tiny.py`` end to end (synthetic world -> GT -> targets -> BEV -> decoder ->
raster decoding -> evaluator). On the generator-v4 tiny world it reaches the targets after 350 steps,
about 5 minutes on one core of the 2-core project machine; it is part of the default run (and of CI).
``TOPOMASK_SKIP_OVERFIT=1`` leaves it out of a quick local run.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "overfit_tiny.py"


@pytest.mark.slow
@pytest.mark.skipif(os.environ.get("TOPOMASK_SKIP_OVERFIT") == "1",
                    reason="TOPOMASK_SKIP_OVERFIT=1: the ~5 min overfit training was left out on request")
def test_tiny_model_overfits_two_synthetic_keyframes(tmp_path) -> None:
    result = subprocess.run([sys.executable, str(SCRIPT), "--work", str(tmp_path), "--max-steps", "600"],
                            capture_output=True, text=True, timeout=3600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "REACHED mask DET_l >= 0.9 and OLS_l >= 0.8" in result.stdout
