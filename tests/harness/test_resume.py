"""Acceptance: a 3-job sweep killed with SIGKILL mid second job resumes exactly on rerun.

The interrupted runs are processes of their own (they get the signal), slowed by ``TOPOMASK_TOY_STEP_SLEEP_S``
(not a config key: the same hashes as unslowed runs) so the signal lands mid-job; the reruns and the clean
reference sweep run the CLI in this process (no interpreter start-up), unslowed."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from toy_cli import TOY, run_in_process, toy_env

from topomask.harness.jobs import train_dir
from topomask.harness.sweeps import sweep_cells

# 8 batches per epoch; checkpoints at epoch ends, so a resumed run replays nothing.
SWEEP = ["-m", "seed=0,1,2", *TOY, "trainer.max_steps=32", "checkpoint_every_n_steps=8"]


def _slowed(tmp_path: Path, seconds: float) -> dict[str, str]:
    """The toy environment with every optimisation step ``seconds`` longer."""
    return toy_env(tmp_path) | {"TOPOMASK_TOY_STEP_SLEEP_S": str(seconds)}


def _records(runs: Path) -> dict[str, dict]:
    return {p.parent.name: json.loads(p.read_text()) for p in sorted((runs / "train").glob("*/final_metrics.json"))}


def _step(ckpt: Path) -> int:
    return int(torch.load(ckpt, map_location="cpu", weights_only=False)["global_step"])


@pytest.mark.slow
def test_sigkill_mid_second_job_then_rerun_skips_resumes_and_runs(
    tmp_path: Path, toy_runs: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cells = sweep_cells(None, SWEEP[1:])
    dirs = [train_dir(cell.cfg) for cell in cells]
    assert len(set(dirs)) == 3

    proc = subprocess.Popen(
        [sys.executable, "-m", "topomask.run", *SWEEP],
        cwd=tmp_path, env=_slowed(tmp_path, 0.08), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    ckpt = dirs[1] / "checkpoints" / "last.ckpt"
    deadline = time.monotonic() + 240
    try:
        while not (ckpt.is_file() and _step(ckpt) >= 8 and (dirs[0] / "final_metrics.json").is_file()):
            assert proc.poll() is None, "the sweep ended before it could be killed"
            assert time.monotonic() < deadline, "the second job never checkpointed"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    killed_at = _step(ckpt)
    assert 8 <= killed_at < 32
    assert not (dirs[1] / "final_metrics.json").exists()
    assert not dirs[2].exists() or not (dirs[2] / "final_metrics.json").exists()

    rerun = run_in_process(SWEEP, tmp_path, monkeypatch)
    records = _records(toy_runs)
    assert sorted(records) == sorted(d.name for d in dirs)  # no lost, no duplicate records
    first, second, third = (records[d.name] for d in dirs)
    assert "SKIP training" in rerun.stdout and str(dirs[0]) in rerun.stdout
    assert first["resumed_from_step"] is None
    assert second["resumed_from_step"] == killed_at
    assert third["resumed_from_step"] is None
    assert [r["steps"] for r in (first, second, third)] == [32, 32, 32]
    attempts = [json.loads((d / "attempts.json").read_text()) for d in dirs]
    assert [len(a) for a in attempts] == [1, 2, 1]
    assert len(list(toy_runs.glob("train/*/eval/*/final_metrics.json"))) == 3

    clean = tmp_path / "clean"
    clean.mkdir()
    run_in_process(SWEEP, clean, monkeypatch)
    reference = _records(clean / "runs")
    assert sorted(reference) == sorted(records)  # same config hashes in both sweeps
    for key, record in records.items():
        for output_type, modes in record["metrics"].items():
            for mode, values in modes.items():
                for metric, value in values.items():
                    expected = reference[key]["metrics"][output_type][mode][metric]
                    assert value == pytest.approx(expected, abs=1e-6), (key, output_type, mode, metric)


@pytest.mark.slow
def test_sigterm_saves_last_checkpoint_and_the_rerun_resumes_from_it(
    tmp_path: Path, toy_runs: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Preemption: SIGTERM between periodic checkpoints still leaves a resumable last.ckpt."""
    args = [*TOY, "trainer.max_steps=32", "checkpoint_every_n_steps=100"]
    (cell,) = sweep_cells(None, args)
    job = train_dir(cell.cfg)
    proc = subprocess.Popen([sys.executable, "-m", "topomask.run", *args], cwd=tmp_path, env=_slowed(tmp_path, 0.1),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    metrics_csv = job / "logs" / "csv" / "attempt_1" / "metrics.csv"
    deadline = time.monotonic() + 240
    try:
        while not (job / "attempts.json").is_file():
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        time.sleep(1.5)  # some steps in, long before the first periodic checkpoint (step 100)
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert metrics_csv.parent.is_dir()
    ckpt = job / "checkpoints" / "last.ckpt"
    stopped_at = _step(ckpt)
    assert 0 < stopped_at < 32
    assert not (job / "failed.json").exists() and not (job / "running.json").exists()
    assert not (job / "final_metrics.json").exists()

    run_in_process(args, tmp_path, monkeypatch)
    record = json.loads((job / "final_metrics.json").read_text())
    assert record["resumed_from_step"] == stopped_at and record["steps"] == 32
