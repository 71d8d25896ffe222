"""Exact resume on the real stack: a training job of the default recipe (``recipe=cpu``: camera + LiDAR, bf16-mixed
autocast, AdamW with the per-step warm-up / poly schedule, shuffled and augmented batches) on the tiny synthetic
world, failed by an exception inside a step, stopped by SIGTERM and killed by SIGKILL, each mid-epoch, and rerun
after each, ends as the uninterrupted job does: the same batch keys, learning rates and torch RNG state at the start
of every step (replayed steps included), the same final weights and AdamW state, the same record. Evaluation from
the final checkpoint with the raw-output cache deleted runs the network and scores as the cached path.

Each attempt is ``python -m topomask.run``: those that get a signal in a process of their own, the others (the
reference, the failing attempt, the last one, the evaluation) in the test's process, on one torch thread as the
subprocesses (``OMP_NUM_THREADS=1``), which spares an interpreter start-up of ~7 s each. A test-only callback
(``resume_callbacks.BatchTrace``, added through the ``callbacks`` config group, not a training key) writes the
per-step trace. The jobs share one
tiny world (built by the first) and run on one thread each; the interrupted one differs from the reference only in
``checkpoint_every_n_steps`` and callbacks, so it trains under the reference's hash. The three interruptions are
attempts of one job to keep the default suite short.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import torch
from toy_cli import InProcessRun, run_in_process

HERE = Path(__file__).resolve().parent
MAX_STEPS = 16
"""Optimisation steps of every job: more than one epoch of the tiny world's training frames at batch 2."""
BASE = ["data=synthetic_tiny", f"trainer.max_steps={MAX_STEPS}", "trainer.enable_progress_bar=false",
        "baselines.types=[]"]
"""The default recipe on the tiny world; no baselines (they read no network output)."""
TIMEOUT_S = 600
JOB = "interrupted"


def _env(root: Path, job: str) -> dict[str, str]:
    return dict(os.environ, TOPOMASK_RUNS=str(root / job / "runs"), TOPOMASK_CACHE=str(root / "cache"),
                PYTHONPATH=os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")]), OMP_NUM_THREADS="1")


def _args(trace: Path, *extra: str) -> list[str]:
    return [*BASE, "+callbacks.trace._target_=resume_callbacks.BatchTrace", f"+callbacks.trace.path={trace}", *extra]


def _run(root: Path, job: str, args: list[str], check: bool = True) -> InProcessRun:
    """An attempt that gets no signal: ``python -m topomask.run`` in this process, on one torch thread."""
    (root / job).mkdir(parents=True, exist_ok=True)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with pytest.MonkeyPatch.context() as monkeypatch:
            proc = run_in_process(args, root / job, monkeypatch, env=_env(root, job), check=False)
    finally:
        torch.set_num_threads(threads)
    if check:
        assert proc.returncode == 0, f"stdout:\n{proc.stdout[-4000:]}\nstderr:\n{proc.stderr[-4000:]}"
    return proc


def _start(root: Path, job: str, args: list[str]) -> subprocess.Popen:
    (root / job).mkdir(parents=True, exist_ok=True)
    return subprocess.Popen([sys.executable, "-m", "topomask.run", *args], cwd=root / job, env=_env(root, job),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)


def _trace(path: Path) -> list[dict[str, Any]]:
    """The whole lines of a trace file (a SIGKILL may cut the last one)."""
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines(keepends=True) if line.endswith("\n")]


def _job_dir(root: Path, job: str) -> Path:
    (train,) = (root / job / "runs" / "train").iterdir()
    return train


def _checkpoint(job_dir: Path) -> dict[str, Any] | None:
    """``last.ckpt`` of ``job_dir``, or ``None`` while it is absent or being written."""
    try:
        return torch.load(job_dir / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)
    except (FileNotFoundError, RuntimeError, EOFError, ValueError):
        return None


def _wait(proc: subprocess.Popen, ready: Any, what: str) -> None:
    deadline = time.monotonic() + TIMEOUT_S
    while not ready():
        assert proc.poll() is None, f"the job ended before {what}"
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


@dataclass(frozen=True)
class Reference:
    """The uninterrupted job: its per-step trace, final checkpoint, record and folder."""

    root: Path
    steps: dict[int, dict[str, Any]]
    checkpoint: dict[str, Any]
    record: dict[str, Any]
    job_dir: Path

    @property
    def steps_per_epoch(self) -> int:
        return min(step for step, line in self.steps.items() if line["epoch"] == 1)


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Reference:
    root = tmp_path_factory.mktemp("resume-real")
    trace = root / "reference.jsonl"
    _run(root, "reference", _args(trace))
    job_dir = _job_dir(root, "reference")
    lines = _trace(trace)
    steps = {line["step"]: line for line in lines}
    assert sorted(steps) == list(range(MAX_STEPS)) and len(lines) == MAX_STEPS
    ckpt = _checkpoint(job_dir)
    assert ckpt is not None
    return Reference(root, steps, ckpt, json.loads((job_dir / "final_metrics.json").read_text()), job_dir)


def _assert_same_steps(ref: Reference, trace: Path) -> None:
    """Every step the job ran, in every attempt, began as the reference's did; every step was run."""
    lines = _trace(trace)
    assert {line["step"] for line in lines} == set(range(MAX_STEPS))
    for line in lines:
        expected = ref.steps[line["step"]]
        for field in ("epoch", "batch_idx", "keys", "lr", "rng"):
            assert line[field] == expected[field], (f"step {line['step']}: {field} {line[field]} "
                                                    f"!= uninterrupted {expected[field]}")


def _assert_close_tree(actual: Any, expected: Any, where: str) -> None:
    if isinstance(expected, torch.Tensor):
        torch.testing.assert_close(actual, expected, rtol=0.0, atol=1e-6, msg=lambda m: f"{where}: {m}")
    elif isinstance(expected, dict):
        assert set(actual) == set(expected), f"{where}: keys {sorted(actual)} != {sorted(expected)}"
        for key in expected:
            _assert_close_tree(actual[key], expected[key], f"{where}.{key}")
    elif isinstance(expected, (list, tuple)):
        assert len(actual) == len(expected), f"{where}: length {len(actual)} != {len(expected)}"
        for i, (a, e) in enumerate(zip(actual, expected)):
            _assert_close_tree(a, e, f"{where}[{i}]")
    else:
        assert actual == expected, f"{where}: {actual!r} != {expected!r}"


def _assert_same_result(ref: Reference, job_dir: Path, resumed_from: int) -> None:
    """The job's final checkpoint (weights, AdamW moments and steps, parameter groups' lr, scheduler, step) and its
    record (metrics, steps) are the reference's."""
    ckpt = _checkpoint(job_dir)
    assert ckpt is not None
    assert ckpt["global_step"] == ref.checkpoint["global_step"] == MAX_STEPS
    _assert_close_tree(ckpt["state_dict"], ref.checkpoint["state_dict"], "state_dict")
    _assert_close_tree(ckpt["optimizer_states"], ref.checkpoint["optimizer_states"], "optimizer_states")
    _assert_close_tree(ckpt["lr_schedulers"], ref.checkpoint["lr_schedulers"], "lr_schedulers")
    record = json.loads((job_dir / "final_metrics.json").read_text())
    assert record["config_hash"] == ref.record["config_hash"] == job_dir.name == ref.job_dir.name
    assert record["resumed_from_step"] == resumed_from and record["steps"] == MAX_STEPS
    assert record["metrics"] == ref.record["metrics"]


def _mid_epoch(ref: Reference, step: int) -> None:
    """``step`` is inside the first epoch, so the resumed run continues mid-epoch and crosses an epoch end."""
    assert 0 < step < ref.steps_per_epoch < MAX_STEPS, (step, ref.steps_per_epoch)


def _attempts(job_dir: Path) -> list[int | None]:
    return [entry["resumed_from_step"] for entry in json.loads((job_dir / "attempts.json").read_text())]


def _fail_inside_a_step(root: Path, args: list[str], step: int) -> Path:
    """Attempt 1 fails inside ``step``: recorded in failed.json, its on-exception checkpoint at that step."""
    failed = _run(root, JOB, [*args, "+callbacks.fail._target_=resume_callbacks.FailInStep",
                              f"+callbacks.fail.step={step}"], check=False)
    job_dir = _job_dir(root, JOB)
    error = json.loads((job_dir / "failed.json").read_text())["error"]
    assert f"failure requested inside step {step}" in error, failed.stdout[-3000:] + failed.stderr[-3000:]
    assert _checkpoint(job_dir)["global_step"] == step
    return job_dir


def _terminate_after(root: Path, args: list[str], trace: Path, step: int) -> int:
    """An attempt without periodic checkpoints gets SIGTERM once it has begun ``step``: it saves the step reached
    and records no failure (the earlier attempt's failed.json stays until the record is written); returns that
    step."""
    job_dir = _job_dir(root, JOB)
    earlier_failure = (job_dir / "failed.json").read_text()
    proc = _start(root, JOB, [*args, "checkpoint_every_n_steps=100"])
    try:
        _wait(proc, lambda: any(line["step"] >= step for line in _trace(trace)), f"step {step}")
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=TIMEOUT_S)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert (job_dir / "failed.json").read_text() == earlier_failure and not (job_dir / "running.json").exists()
    return int(_checkpoint(job_dir)["global_step"])


def _kill_after_checkpoint(root: Path, args: list[str], trace: Path, after: int) -> int:
    """An attempt checkpointing every 3 steps is SIGKILLed (with its process group) as soon as it begins the step
    after its first periodic checkpoint past step ``after`` (written at the end of the step before); returns the
    step of ``last.ckpt`` then, which must be that checkpoint's (ModelCheckpoint overwrites the ``last.ckpt`` an
    earlier attempt's on-exception save left)."""
    checkpoint_step = (after // 3 + 1) * 3
    proc = _start(root, JOB, [*args, "checkpoint_every_n_steps=3"])
    try:
        _wait(proc, lambda: any(line["step"] >= checkpoint_step for line in _trace(trace)), f"step {checkpoint_step}")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    killed_at = int(_checkpoint(_job_dir(root, JOB))["global_step"])
    assert killed_at == checkpoint_step
    return killed_at


@pytest.mark.slow
def test_a_job_failed_terminated_and_killed_mid_epoch_ends_as_if_never_stopped(reference: Reference) -> None:
    """One job, four attempts: it fails inside step 3 (exception, on-exception checkpoint mid-step), is retried and
    stopped by SIGTERM after step 5 (checkpoint at the step reached), rerun and SIGKILLed after its next periodic
    checkpoint (the steps after it are run twice), rerun to the end across the epoch boundary. Each attempt
    begins every step as the uninterrupted job did; the job ends with its weights, AdamW state and metrics."""
    root, trace = reference.root, reference.root / "job.jsonl"
    args = _args(trace)
    job_dir = _fail_inside_a_step(root, args, step=3)
    stopped_at = _terminate_after(root, args, trace, step=5)
    killed_at = _kill_after_checkpoint(root, args, trace, after=stopped_at)
    assert 3 < stopped_at < killed_at and killed_at % 3 == 0
    _mid_epoch(reference, killed_at)
    assert not (job_dir / "final_metrics.json").exists()

    _run(root, JOB, args)
    assert not (job_dir / "failed.json").exists()
    assert _attempts(job_dir) == [None, 3, stopped_at, killed_at]
    assert [line["step"] for line in _trace(trace)].count(3) == 2  # the failed step ran again, from its start
    _assert_same_steps(reference, trace)
    _assert_same_result(reference, job_dir, resumed_from=killed_at)


@pytest.mark.slow
def test_eval_from_the_checkpoint_without_the_raw_cache_scores_as_the_cached_path(reference: Reference) -> None:
    root, job_dir = reference.root, reference.job_dir
    (eval_dir,) = (job_dir / "eval").iterdir()
    cached = json.loads((eval_dir / "final_metrics.json").read_text())
    assert cached["metrics"] == reference.record["metrics"]
    shutil.rmtree(job_dir / "raw_outputs")
    shutil.rmtree(eval_dir)

    _run(root, "reference", [*BASE, "task=eval"])
    fresh = json.loads((eval_dir / "final_metrics.json").read_text())
    assert fresh["network_batches"] > 0
    assert fresh["metrics"] == cached["metrics"]
    assert any((job_dir / "raw_outputs").iterdir())
