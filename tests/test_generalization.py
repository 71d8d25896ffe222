"""Generalisation: the CPU recipe, trained on the tiny world's training drives, places lanes on held-out
keyframes of another drive better than the best constant lane set does.

The first test of generalisation (the overfit test only shows memorisation). The default job
(``recipe=cpu``) trains on the tiny synthetic world's ``original`` split through the harness, as
``python -m topomask.run data=synthetic_tiny`` does, and the record's held-out val scores are compared with the
baselines scored by the harness on the same frames. It trains :data:`STEPS` steps of :data:`BATCH` frame at a
base learning rate of :data:`LR` (the recipe's 2e-3 over 500 steps gave mask IoU 0.303) in fp32, the precision
named on the command line so that every CPU kind runs the same kind of kernels. At this budget every OpenLane-V2
detection score is still 0 for the model and the baselines alike (a lane counts only within 1-3 m Fréchet
distance), so the test reads the graded lane-raster IoU (``IoU_lane``, :mod:`topomask.metrics.raster_iou`).

Measured with one thread against the constant baseline's 0.194 (retrieval 0.164), two trainings at a time on a
2-core AVX-512 AMD as under xdist: 240 steps of 1 frame gave mask IoU 0.443 / 0.343 / 0.374 / 0.322 (seeds 0 / 1
/ 2 / 3) in 138-146 s; 200 steps of 1 frame 0.344 / 0.317 / 0.294 / 0.265 in about 120 s, too close to the bar for
seed 3. The recipe's batch of 2 costs twice a step for no better score: 200 steps of 2 frames gave 0.314 / 0.340 /
0.305 (seeds 0 / 1 / 2; about 200 s in the suite), 0.471 (seed 0) on a 2-core AVX2 AMD. Fewer steps at a higher
rate fell short: 150 steps of 2 at 6e-3 gave 0.350 / 0.263, 120 steps at 6e-3 with 20 warm-up steps 0.253 / 0.147
(seeds 0 / 1), 100 steps at 4e-3 0.145 / 0.139 (AVX2). The assertion asks for a ``MARGIN`` of 0.05 (0.244).
``TOPOMASK_SKIP_GENERALIZATION=1`` leaves it out of a quick local run.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from topomask.gt import read_collection

STEPS = 240
BATCH = 1
LR = 4e-3
MARGIN = 0.05


@pytest.mark.slow
@pytest.mark.training
@pytest.mark.skipif(os.environ.get("TOPOMASK_SKIP_GENERALIZATION") == "1",
                    reason="TOPOMASK_SKIP_GENERALIZATION=1: the ~2 min training was left out on request")
def test_cpu_recipe_beats_the_constant_baseline_on_held_out_drives(tmp_path: Path) -> None:
    env = dict(os.environ, TOPOMASK_RUNS=str(tmp_path / "runs"), TOPOMASK_CACHE=str(tmp_path / "cache"))
    args = ["data=synthetic_tiny", f"trainer.max_steps={STEPS}", f"data.global_batch_size={BATCH}",
            f"model.optim.lr={LR}", "trainer.precision=32-true", "trainer.enable_progress_bar=false"]
    proc = subprocess.run([sys.executable, "-m", "topomask.run", *args], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=1800)
    assert proc.returncode == 0, f"stdout:\n{proc.stdout[-4000:]}\nstderr:\n{proc.stderr[-4000:]}"
    (record_path,) = (tmp_path / "runs").glob("train/*/final_metrics.json")
    record = json.loads(record_path.read_text())
    assert record["steps"] == STEPS and record["config"]["model"]["name"] == "cpu"

    # the scored keyframes belong to drives (segments) that were never trained on
    (train_pkl,) = (tmp_path / "cache").glob("gt/*/r50/data_dict_original_train.pkl")
    (val_pkl,) = (tmp_path / "cache").glob("gt/*/r50/data_dict_original_val.pkl")
    train_segments = {key[1] for key in read_collection(train_pkl)}
    val_segments = {key[1] for key in read_collection(val_pkl)}
    assert val_segments and not val_segments & train_segments

    metrics = record["metrics"]
    learned, constant = metrics["mask"]["v1.1"]["IoU_lane"], metrics["constant"]["v1.1"]["IoU_lane"]
    assert metrics["empty"]["v1.1"]["IoU_lane"] == 0.0
    assert learned >= constant + MARGIN, (
        f"mask IoU_lane {learned:.3f} on held-out drives is not {MARGIN} above the constant baseline's "
        f"{constant:.3f}:\n{proc.stdout[-3000:]}")
