"""The paper preset end to end on CPU: ``recipe=paper data=openlane_v2 te=on bev.weights=null`` on a miniature
release at the real AV2 image sizes, with traffic elements in its ground truth, fp32, batch 1, 2 steps, through the
train job (training, raw outputs, evaluation) and ``task=predict``, as ``python -m topomask.run`` runs them.

It holds what a real paper-scale run must survive that only a real run shows: the peak resident memory of each job
under :data:`RSS_CEILING_GIB` (this machine has no swap and 24 GB: the train job measured 16.8 GiB), the checkpoint
cadence (one ``last.ckpt`` of the documented size, no step checkpoints), the raw outputs streamed into one cache
file, the traffic-element targets reaching the losses and the evaluation, and submissions the devkit's format check
accepts. A 2-step model's masks are about 0.5 everywhere, so every pixel passes the cache's ``min_prob`` and its
frames are dense: the 2 MiB-a-frame budget is a trained model's (``tests/harness/test_raw_cache.py``).

About 17 GiB resident: ``.ci/run`` runs it alone, after the suite (``pytest -m paper_scale -n 0``); the default run
deselects it (``tests/conftest.py``).
"""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.olv2_release import build_release
from topomask.harness.machine import peak_rss_bytes
from topomask.harness.records import read_record
from topomask.metrics.submission_check import load_submission

REPO = Path(__file__).resolve().parents[1]
RSS_CEILING_GIB = 20.0
CHECKPOINT_GB = 1.16  # docs/cluster.md, "Checkpoints": recipe=paper with the traffic-element branch
OVERRIDES = ("recipe=paper", "data=openlane_v2", "te=on", "bev.weights=null", "trainer=tiny_recipe",
             "trainer.precision=32-true", "trainer.max_steps=2", "data.global_batch_size=1", "data.num_workers=1",
             "trainer.enable_progress_bar=false", "trainer.log_every_n_steps=1")

pytestmark = pytest.mark.paper_scale


def _job(work: Path, *overrides: str, timeout_s: float) -> tuple[str, float]:
    """Run ``python -m topomask.run`` with :data:`OVERRIDES` and ``overrides`` from ``work``; returns its output and
    the job process's peak resident memory in GiB (its ``VmHWM``, read until it exits: ``ru_maxrss`` would count
    the pytest process it was forked from).

    ``THP_MEM_ALLOC_ENABLE=1`` backs torch's large CPU tensors with transparent huge pages: the train job's 2 steps
    at the real image sizes touched 30 M fresh 4 KiB pages (104 s of system time, 172 s wall); with it 3 M and
    150 s wall, at the same peak (17.3 vs 17.8 GiB). On a GPU those activations live on the device."""
    env = {**os.environ, "TOPOMASK_RUNS": str(work / "runs"), "TOPOMASK_CACHE": str(work / "cache"),
           "THP_MEM_ALLOC_ENABLE": "1"}
    log = work / f"job-{len(list(work.glob('job-*.log')))}.log"
    peak, deadline = 0, time.monotonic() + timeout_s
    with log.open("w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "topomask.run", *OVERRIDES, *overrides], cwd=work, env=env,
                                stdout=out, stderr=subprocess.STDOUT)
        while proc.poll() is None:
            peak = max(peak, peak_rss_bytes(proc.pid) or 0)
            if time.monotonic() > deadline:
                proc.kill()
            time.sleep(0.2)
    text = log.read_text()
    assert proc.returncode == 0, f"exit {proc.returncode} (killed after {timeout_s} s?):\n{text[-4000:]}"
    return text, peak / 2**30


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    work = tmp_path_factory.mktemp("paper_scale")
    release = build_release(work / "release", frames_per_segment=1, traffic_elements=3,
                            segments={"train": ["00492", "00556"], "val": ["10000"], "test": ["20000"]})
    data = f"data.root={release.root}"
    train_log, train_rss = _job(work, data, timeout_s=480)
    predict_log, predict_rss = _job(work, data, "task=predict", "predict.split=test", "submission.country=DE",
                                    timeout_s=240)
    (trained,) = (work / "runs" / "train").iterdir()
    print(f"\npaper-scale run: peak RSS train job {train_rss:.1f} GiB, predict job {predict_rss:.1f} GiB "
          f"(ceiling {RSS_CEILING_GIB} GiB)")
    return {"work": work, "trained": trained, "train_log": train_log, "train_rss": train_rss,
            "predict_log": predict_log, "predict_rss": predict_rss}


def test_each_job_stays_under_the_rss_ceiling(paper_run: dict) -> None:
    assert paper_run["train_rss"] <= RSS_CEILING_GIB, paper_run["train_rss"]
    assert paper_run["predict_rss"] <= RSS_CEILING_GIB, paper_run["predict_rss"]


def test_two_steps_write_one_last_checkpoint_of_the_documented_size(paper_run: dict) -> None:
    trained = paper_run["trained"]
    record = read_record(trained)
    assert record.steps == 2
    checkpoints = sorted(p.name for p in (trained / "checkpoints").iterdir())
    assert checkpoints == ["last.ckpt"], checkpoints  # by time and epoch: no 50-step saves
    size_gb = (trained / "checkpoints" / "last.ckpt").stat().st_size / 1e9
    assert abs(size_gb - CHECKPOINT_GB) <= 0.02, size_gb


def test_traffic_element_targets_reach_the_losses_and_the_evaluation(paper_run: dict) -> None:
    trained = paper_run["trained"]
    (metrics_csv,) = (trained / "logs").rglob("metrics.csv")
    rows = [row for row in csv.DictReader(metrics_csv.open()) if row.get("train/loss")]
    assert len(rows) == 2, rows
    for row in rows:  # the box terms are 0 without ground-truth boxes to match (the release wrote none before)
        for term in ("loss_te_cls", "loss_te_bbox", "loss_te_giou", "loss_te_dn_bbox", "loss_lcte"):
            value = float(row[f"train/{term}"])
            assert math.isfinite(value) and value > 0, (term, row)
    (eval_dir,) = (trained / "eval").iterdir()
    record = read_record(eval_dir)
    for output in ("bezier", "mask", "fusion"):
        scores = record.metrics[output]["v1.1"]
        assert all(math.isfinite(scores[k]) for k in ("DET_l", "DET_t", "TOP_lt", "OLS")), scores
    cache = trained / "raw_outputs" / f"{read_record(trained).extra['raw_cache_key']}.frames"
    assert cache.stat().st_size > 0  # the val frame's raw outputs, streamed into one file


def test_predict_writes_test_submissions_with_traffic_elements(paper_run: dict) -> None:
    """Every output type's submission passes the format check and carries the TE branch's 100 detections; the
    Bezier output always has its 100 lanes (a 2-step model's masks are about 0.5 everywhere, so the mask output
    may decode none)."""
    for output in ("bezier", "mask", "fusion"):
        submission = load_submission(paper_run["trained"] / "submissions" / f"test-{output}.pkl")
        assert {key[:2] for key in submission["results"]} == {("test", "20000")}
        for result in submission["results"].values():
            predictions = result["predictions"]
            assert len(predictions["traffic_element"]) == 100
            assert output != "bezier" or len(predictions["lane_centerline"]) == 100
