"""Overfit acceptance: tiny TopoMaskV3 (BDA, the default) with the traffic-element branch fits 2 synthetic keyframes.

One training serves both tests: ``benchmarks/overfit_tiny.py --te on`` end to end (tiny synthetic world with traffic
elements -> GT -> targets -> lane + TE branches -> raster decoding and the written predictions -> evaluator), run
once per session by :func:`overfit_run` (shared between pytest-xdist workers through a file lock), and its
``OVERFIT_RESULT`` line (v1.1 metrics of every output and of the constant baseline). The frames are the seed-4 tiny
world's two consecutive training keyframes with 12 centerlines and 2 traffic elements each, 2 of them linked to
lanes. Required, on those two frames:

* lanes, mask output: DET_l >= 0.9 and OLS_l >= 0.8, beating the constant-prediction baseline (the union of both
  frames' GT lanes predicted for each) by :data:`MARGIN` in DET_l and above it in OLS_l (the baseline carries the GT
  adjacency, so its TOP_ll is 1.0 and its OLS_l is high);
* lanes, Bezier output: DET_l >= :data:`BEZIER_DET` (0 before training; BDA's attention follows the Bezier head's
  control points, so that head must learn too). It is not asked to beat the constant baseline: the Bezier path
  converges more slowly (docs/model.md, "Overfit check");
* traffic elements, mask output: DET_t >= 0.9 and TOP_lt >= 0.8. DET_t averages the AP of all 13 attributes and
  scores 1.0 an attribute with neither GT nor predictions (the devkit's rule, docs/traffic-elements.md), so on these
  frames, whose GT holds 2 attributes, an untrained branch starts at 11/13 = 0.846; DET_t >= 0.9 needs the two
  present attributes' APs to sum to 0.7 or more. TOP_lt needs the controlled lanes detected too.

The training runs at :data:`LR` with the PV + BEV backbones at the same rate, the traffic-element detector at
:data:`TE_LR_MULT` of it, and is scored every
:data:`EVAL_EVERY` steps; it stops at the first evaluation where every target holds (docs/model.md, "Overfit check",
has the steps and times measured). ``TOPOMASK_SKIP_OVERFIT=1`` leaves it out of a quick local run.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from filelock import FileLock

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "overfit_tiny.py"
RESULT_TAG = "OVERFIT_RESULT "
MARGIN = 0.2
BEZIER_DET = 0.3
#: the base learning rate of the run (the tiny preset's is 1e-3); the backbones train at the same rate
LR = 3e-3
#: the traffic-element detector's rate relative to LR (``te.lr_mult``): at 3e-3 the detector stalls
TE_LR_MULT = 0.3333
#: the constant baseline's DET_l on the two frames (the union of their GT lanes)
CONSTANT_DET = 0.636
EVAL_EVERY = 25
MAX_STEPS = 600

pytestmark = [pytest.mark.slow, pytest.mark.training,
              pytest.mark.skipif(os.environ.get("TOPOMASK_SKIP_OVERFIT") == "1",
                                 reason="TOPOMASK_SKIP_OVERFIT=1: the overfit training was left out on request")]


def _train(work: Path) -> dict:
    """Run the benchmark in ``work``: its ``OVERFIT_RESULT`` (``reached`` False and no metrics when it printed none)
    with the exit status and the output's tail."""
    args = ["--te", "on", "--work", str(work), "--max-steps", str(MAX_STEPS), "--eval-every", str(EVAL_EVERY),
            "--lr", str(LR), "--encoder-lr-mult", "1.0", "--te-lr-mult", str(TE_LR_MULT), "--bezier-det",
            str(BEZIER_DET)]
    proc = subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=3600)
    lines = [line for line in proc.stdout.splitlines() if line.startswith(RESULT_TAG)]
    result = json.loads(lines[-1][len(RESULT_TAG):]) if lines else {"reached": False, "v1.1": None}
    return {"returncode": proc.returncode, "tail": proc.stdout[-3000:] + proc.stderr[-3000:], **result}


@pytest.fixture(scope="session")
def overfit_run(tmp_path_factory: pytest.TempPathFactory, worker_id: str) -> dict:
    """The one overfit training of the session: the first xdist worker to ask trains, the others read its result
    (pytest-xdist's pattern for a session fixture shared by workers: the workers' base folders share a parent that
    is new in every session)."""
    base = tmp_path_factory.getbasetemp()
    shared = base if worker_id == "master" else base.parent
    result = shared / "overfit_te_on.json"
    with FileLock(str(result) + ".lock"):
        if not result.is_file():
            result.write_text(json.dumps(_train(shared / "overfit_te_on")))
    return json.loads(result.read_text())


def test_lanes_overfit_two_synthetic_keyframes(overfit_run: dict) -> None:
    assert overfit_run["returncode"] == 0 and overfit_run["reached"], overfit_run["tail"]
    mask, bezier, constant = (overfit_run["v1.1"][name] for name in ("mask", "bezier", "constant"))
    assert constant["DET_l"] == pytest.approx(CONSTANT_DET, abs=5e-4)
    assert mask["DET_l"] >= 0.9 and mask["OLS_l"] >= 0.8, overfit_run
    assert mask["DET_l"] >= constant["DET_l"] + MARGIN and mask["OLS_l"] > constant["OLS_l"], overfit_run
    assert bezier["DET_l"] >= BEZIER_DET, overfit_run


def test_traffic_elements_overfit_two_synthetic_keyframes(overfit_run: dict) -> None:
    assert overfit_run["returncode"] == 0 and overfit_run["reached"], overfit_run["tail"]
    mask = overfit_run["v1.1"]["mask"]
    assert mask["DET_t"] >= 0.9 and mask["TOP_lt"] >= 0.8, overfit_run
