"""The trackers carry the records' numbers (:mod:`topomask.harness.tracking`), read back through their own APIs.

One 2-cell sweep on the tiny world (``sweeps=threshold decode.tau=0.3,0.5``: one 2-step training, two evals) with
``logger=[csv,mlflow,tensorboard]``, then its report with the same overrides: MLflow
(:class:`mlflow.tracking.MlflowClient` on the SQLite store) and TensorBoard (its event reader) must hold one run per
training with the training curves and the learning rate, one run per eval nested under it with the eval's switches,
every metric of every record (MLflow to the last digit, TensorBoard to float32), and the report files. A training
SIGKILLed after a checkpoint and rerun continues its one MLflow run and its one TensorBoard folder.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from toy_cli import run_in_process

from topomask.harness.lightning_setup import checkpoint_step
from topomask.harness.records import RECORD_FILE
from topomask.harness.tracking import MLFLOW_RUN_FILE, flat_metrics

HERE = Path(__file__).resolve().parent

mlflow = pytest.importorskip("mlflow", reason="the tracking extra: pip install -e '.[tracking]'")
event_accumulator = pytest.importorskip("tensorboard.backend.event_processing.event_accumulator",
                                        reason="the tracking extra: pip install -e '.[tracking]'")

TRACKERS = "logger=[csv,mlflow,tensorboard]"
SWEEP = ["sweeps=threshold", "decode.tau=0.3,0.5", "data=synthetic_tiny", "trainer.max_steps=2",
         "trainer.log_every_n_steps=1", TRACKERS, "trainer.enable_progress_bar=false"]


def _env(root: Path, cache: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MLFLOW_")}
    return {**env, "TOPOMASK_RUNS": str(root / "runs"), "TOPOMASK_CACHE": str(cache), "OMP_NUM_THREADS": "1"}


def _in_process(args: list[str], root: Path, cache: Path) -> str:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with pytest.MonkeyPatch.context() as monkeypatch:
            proc = run_in_process(args, root, monkeypatch, env=_env(root, cache), check=False)
    finally:
        torch.set_num_threads(threads)
    assert proc.returncode == 0, f"stdout:\n{proc.stdout[-3000:]}\nstderr:\n{proc.stderr[-3000:]}"
    return proc.stdout


def _report(args: list[str], root: Path, cache: Path) -> None:
    from topomask import report

    with pytest.MonkeyPatch.context() as monkeypatch:
        for key, value in _env(root, cache).items():
            monkeypatch.setenv(key, value)
        monkeypatch.chdir(root)
        assert report.main([*args, "--out", str(root / "reports"), "--figures", "0"]) == 0


def _client(root: Path) -> Any:
    return mlflow.tracking.MlflowClient(f"sqlite:///{root / 'runs' / 'mlflow.db'}")


def _runs(client: Any) -> list[Any]:
    (experiment,) = [e for e in client.search_experiments() if e.name == "topomask"]
    return client.search_runs([experiment.experiment_id])


def _records(runs: Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    (train,) = [json.loads(p.read_text()) for p in runs.glob(f"train/*/{RECORD_FILE}")]
    evals = [json.loads(p.read_text()) for p in runs.glob(f"train/*/eval/*/{RECORD_FILE}")]
    return train, evals


def _scalars(folder: Path) -> dict[str, list[tuple[int, float]]]:
    accumulator = event_accumulator.EventAccumulator(str(folder), size_guidance={event_accumulator.SCALARS: 0})
    accumulator.Reload()
    return {tag: [(e.step, e.value) for e in accumulator.Scalars(tag)] for tag in accumulator.Tags()["scalars"]}


@pytest.fixture(scope="module")
def tracked_sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The folder of the 2-cell sweep and its report, both with the three loggers."""
    root, cache = tmp_path_factory.mktemp("tracked"), tmp_path_factory.mktemp("tracked_cache")
    _in_process(SWEEP, root, cache)
    _report([a for a in SWEEP if a != "trainer.enable_progress_bar=false"], root, cache)
    return root


@pytest.mark.slow
def test_mlflow_holds_one_training_run_its_nested_evals_and_the_records_numbers(tracked_sweep: Path) -> None:
    runs = _runs(_client(tracked_sweep))
    train_record, eval_records = _records(tracked_sweep / "runs")
    (training,) = [r for r in runs if "topomask.train_hash" in r.data.tags and "mlflow.parentRunId" not in r.data.tags]
    assert training.info.run_name == train_record["config_hash"] and training.info.status == "FINISHED"
    assert {k: training.data.metrics[k] for k in flat_metrics(train_record["metrics"])} == \
        flat_metrics(train_record["metrics"])
    assert training.data.params["train_hash"] == train_record["config_hash"]
    assert training.data.params["override/data"] == "synthetic_tiny"
    client = _client(tracked_sweep)
    for curve in ("train/loss", "train/loss_mask", "lr-AdamW/decoder"):
        assert [m.step for m in client.get_metric_history(training.info.run_id, curve)] == [0, 1], curve

    children = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == training.info.run_id]
    assert len(children) == len(eval_records) == 2
    for record in eval_records:
        (child,) = [r for r in children if r.data.tags["topomask.eval_hash"] == record["config_hash"]]
        expected = flat_metrics(record["metrics"])
        assert {k: child.data.metrics[k] for k in expected} == expected  # to the last digit
        assert {"mask/v1.1/DET_l", "constant/v1.1/DET_l", "retrieval/fixed/IoU_lane"} <= set(expected)
        tau = str(record["config"]["decode"]["tau"])
        assert child.data.params["decode.tau"] == tau and child.data.params["override/decode.tau"] == tau
        assert child.data.params["train_hash"] == train_record["config_hash"]
        assert child.data.params["record"].endswith(f"{record['config_hash']}/{RECORD_FILE}")

    (sweep,) = [r for r in runs if r.info.run_name == "sweep:threshold"]
    artifacts = sorted(a.path for a in client.list_artifacts(sweep.info.run_id, "report"))
    assert artifacts == [f"report/threshold.{ext}" for ext in ("csv", "md", "png", "tex")]
    assert sweep.data.params["override/decode.tau"] == "0.3,0.5"
    assert len(runs) == 4  # the training, its two evals, the sweep


@pytest.mark.slow
def test_tensorboard_holds_the_training_curves_and_each_eval_in_its_folder(tracked_sweep: Path) -> None:
    train_record, eval_records = _records(tracked_sweep / "runs")
    (job,) = (tracked_sweep / "runs" / "train").iterdir()
    board = job / "logs" / "tensorboard"
    training = _scalars(board / "train")
    assert [step for step, _ in training["train/loss"]] == [0, 1]
    assert [step for step, _ in training["lr-AdamW/decoder"]] == [0, 1]
    for key, value in flat_metrics(train_record["metrics"]).items():
        if np.isfinite(value):
            assert training[key] == [(2, np.float32(value))], key
    assert sorted(p.name for p in (board / "eval").iterdir()) == sorted(r["config_hash"] for r in eval_records)
    for record in eval_records:
        scalars = _scalars(board / "eval" / record["config_hash"])
        expected = {k: v for k, v in flat_metrics(record["metrics"]).items() if np.isfinite(v)}
        assert {k: scalars[k][-1][1] for k in expected} == {k: np.float32(v) for k, v in expected.items()}
        hparams = (board / "eval" / record["config_hash"] / "hparams.yaml").read_text()
        assert f"decode.tau: {record['config']['decode']['tau']}" in hparams
    assert list((tracked_sweep / "runs" / "tensorboard_sweeps" / "threshold").glob("events.out.tfevents.*"))


def _checkpoint_step(job_dir: Path) -> int | None:
    """The global step of ``job_dir``'s ``last.ckpt``, or ``None`` while it is absent or being written."""
    try:
        return checkpoint_step(job_dir / "checkpoints" / "last.ckpt")
    except (FileNotFoundError, RuntimeError, EOFError, ValueError):
        return None


@pytest.mark.slow
def test_a_sigkilled_and_resumed_training_continues_its_one_tracker_run(tmp_path: Path) -> None:
    """Killed in step 5, after its step-3 checkpoint, the job's rerun resumes from it: MLflow has the one run whose
    id the first attempt wrote, its curves reach the last step (the steps re-run after the checkpoint appear twice in
    the history), and TensorBoard has one folder, an event file per attempt, its steps continuing from the
    checkpoint. The first attempt holds at step 5 (``resume_callbacks.HoldAtStep``, not a training key) until it is
    killed."""
    cache, marker = tmp_path / "cache", tmp_path / "holding"
    args = ["data=synthetic_tiny", "trainer.max_steps=10", "checkpoint_every_n_steps=3",
            "trainer.log_every_n_steps=1", "logger=[mlflow,tensorboard]", "trainer.enable_progress_bar=false",
            "baselines.types=[]", "output=mask", "topology=v1.1"]
    hold = ["+callbacks.hold._target_=resume_callbacks.HoldAtStep", "+callbacks.hold.step=5",
            f"+callbacks.hold.marker={marker}"]
    env = {**_env(tmp_path, cache), "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-m", "topomask.run", *args, *hold], cwd=tmp_path, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None and not marker.exists():
            time.sleep(0.2)
        assert proc.poll() is None and marker.exists(), "the job ended (or never reached step 5) before the kill"
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    (job,) = (tmp_path / "runs" / "train").iterdir()
    killed_at = _checkpoint_step(job)
    assert killed_at == 3 and not (job / RECORD_FILE).exists()
    first_run = json.loads((job / "logs" / MLFLOW_RUN_FILE).read_text())["run_id"]

    stdout = _in_process(args, tmp_path, cache)

    assert f"resuming {job} from step {killed_at}" in stdout
    runs = _runs(_client(tmp_path))
    (training,) = [r for r in runs if "mlflow.parentRunId" not in r.data.tags]
    assert training.info.run_id == first_run and training.info.status == "FINISHED"
    steps = [m.step for m in _client(tmp_path).get_metric_history(first_run, "train/loss")]
    assert sorted(set(steps)) == list(range(10)) and steps.count(killed_at) >= 1
    assert len([r for r in runs if r.data.tags.get("mlflow.parentRunId") == first_run]) == 1  # its eval
    board = job / "logs" / "tensorboard"
    assert sorted(p.name for p in board.iterdir()) == ["eval", "train"]
    assert len(list((board / "train").glob("events.out.tfevents.*"))) >= 3  # two attempts + the record's scalars
    loss_steps = [step for step, _ in _scalars(board / "train")["train/loss"]]
    assert set(loss_steps) == set(range(10)) and max(loss_steps) == 9
