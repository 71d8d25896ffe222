"""Ranks > 0 (docs/cluster.md, "Multi-GPU DDP jobs"): a process that the environment makes a DDP rank > 0 trains but
writes no record, no attempts file and no prepared data; it waits for rank 0's data and gives up when rank 0's
prepare failed.

The rank comes from ``RANK`` or, under SLURM with several tasks, ``SLURM_PROCID``
(:func:`topomask.harness.tasks.global_rank`). On the toy pipeline (``toy_pipeline.py``): the harness logic under
test is the same as on topomask's own stack; the 2-process DDP run of the real stack is the ``ddp`` section of
``benchmarks/gpu_check.py``, run and asserted by ``tests/test_device_kit.py``.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from toy_cli import TOY, run_cli, run_in_process, toy_env

from topomask.harness.jobs import prepare_dir
from topomask.harness.raw_cache import RAW_DIR
from topomask.harness.records import FAILED_FILE, RECORD_FILE, RUNNING_FILE, mark_failed
from topomask.harness.sweeps import compose_cell, composer
from topomask.harness.tasks import ATTEMPTS_FILE, train

RANK_KEYS = ("RANK", "LOCAL_RANK", "NODE_RANK", "WORLD_SIZE", "SLURM_PROCID", "SLURM_NTASKS", "SLURM_NTASKS_PER_NODE",
             "SLURM_JOB_NAME")
#: rank 1 as ``torchrun`` / a DDP launcher states it, and as SLURM does for task 1 of 2 (job name ``interactive``:
#: Lightning then leaves SLURM alone and trains in one process, as the harness's rank logic is what is tested)
RANK_ONE = {"RANK": {"RANK": "1"},
            "SLURM_PROCID": {"SLURM_PROCID": "1", "SLURM_NTASKS": "2", "SLURM_NTASKS_PER_NODE": "2",
                             "SLURM_JOB_NAME": "interactive"}}


def _env(tmp_path: Path, rank: dict[str, str]) -> dict[str, str]:
    env = {k: v for k, v in toy_env(tmp_path).items() if k not in RANK_KEYS}
    return {**env, **rank}


def _files(root: Path) -> dict[str, tuple[int, int]]:
    """``{path relative to root: (size in bytes, mtime in ns)}`` of every file under ``root``."""
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*") if p.is_file()}


@pytest.mark.slow
@pytest.mark.parametrize("variable", list(RANK_ONE))
def test_rank_one_trains_but_writes_no_record_attempt_or_data(tmp_path: Path, variable: str,
                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    """Rank 0 prepares; then rank 1 runs the training command with every logger (CSV, MLflow, TensorBoard): it
    trains (action ``trained (rank > 0: no record)``) and leaves no train or eval record, no ``attempts.json``, no
    raw-output cache, no failure or running marker, no tracker store or log file, and the prepared data (records
    under ``runs/prepare``, everything under the cache) as it found it. Rank 0's prepare runs the CLI in this
    process (no interpreter start-up); rank 1's training is a process of its own, as Lightning reads the rank from
    the environment when it is imported."""
    run_in_process(["task=prepare", *TOY], tmp_path, monkeypatch, env=_env(tmp_path, {}))
    runs, cache = tmp_path / "runs", tmp_path / "cache"
    (prepared,) = runs.glob(f"prepare/*/{RECORD_FILE}")
    before = {"prepare": _files(runs / "prepare"), "cache": _files(cache) if cache.is_dir() else {},
              "job summaries": sorted(runs.glob("hydra/**/job.json"))}

    proc = run_cli([*TOY, "logger=[csv,mlflow,tensorboard]"], tmp_path, env=_env(tmp_path, RANK_ONE[variable]))

    assert "[topomask] trained (rank > 0: no record)" in proc.stdout, proc.stdout[-2000:]
    (train_job,) = runs.glob("train/*")
    written = {p.name for p in train_job.iterdir()}
    assert not written & {RECORD_FILE, ATTEMPTS_FILE, FAILED_FILE, RUNNING_FILE, RAW_DIR, "eval"}, written
    assert not list(runs.rglob(ATTEMPTS_FILE))
    assert list(runs.rglob(RECORD_FILE)) == [prepared]
    assert sorted(runs.glob("hydra/**/job.json")) == before["job summaries"]  # the job summary is rank 0's too
    assert _files(runs / "prepare") == before["prepare"]
    assert (_files(cache) if cache.is_dir() else {}) == before["cache"]
    logged = [p for p in tmp_path.rglob("*") if p.is_file() and ("logs" in p.parts or "mlflow" in p.name
                                                                 or "mlruns" in p.parts or "mlartifacts" in p.parts)]
    assert not logged, logged  # no tracker store, run file, event file or CSV: rank 0 alone logs


def test_rank_one_gives_up_when_rank_zeros_prepare_failed(
    tmp_path: Path, toy_runs: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Rank 1 never prepares: it waits for rank 0's prepare record, and stops with an error naming the prepare
    folder once rank 0 has marked it failed, having written nothing (no record, no attempts, no training folder)."""
    for key in RANK_KEYS:
        monkeypatch.delenv(key, raising=False)
    with composer():
        cell = compose_cell(TOY)
    job = prepare_dir(cell.cfg)
    mark_failed(job, RuntimeError("rank 0: world generation failed"))
    monkeypatch.setenv("RANK", "1")
    with pytest.raises(RuntimeError, match=re.escape(f"{job}: rank 0 did not finish preparing the data")):
        train(cell.cfg, list(cell.overrides))
    assert sorted(p.name for p in job.iterdir()) == [FAILED_FILE]
    assert not (toy_runs / "train").exists() and not list(toy_runs.rglob(ATTEMPTS_FILE))
