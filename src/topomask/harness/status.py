"""State and record of a sweep cell, read from the run folders (what ``report --status`` lists)."""

from __future__ import annotations

from pathlib import Path

from topomask.harness.hashing import eval_hash
from topomask.harness.jobs import JobState, JobStatus, data_key, eval_dir, job_status, prepare_dir, train_dir
from topomask.harness.records import RunRecord, read_record
from topomask.harness.sweeps import Cell


def cell_record_dir(cell: Cell) -> Path:
    """The folder whose ``final_metrics.json`` holds the cell's result."""
    if cell.cfg.task == "prepare":
        return prepare_dir(cell.cfg)
    trained = Path(cell.cfg.eval_run) if cell.cfg.get("eval_run") else train_dir(cell.cfg)
    return eval_dir(cell.cfg, trained)


def cell_record(cell: Cell) -> RunRecord | None:
    return read_record(cell_record_dir(cell))


def cell_status(cell: Cell) -> JobStatus:
    """done / running / failed / missing for one cell (with a detail string)."""
    cfg = cell.cfg
    if cfg.task == "prepare":
        return job_status(prepare_dir(cfg), data_key(cfg))
    trained = Path(cfg.eval_run) if cfg.get("eval_run") else train_dir(cfg)
    evaluation = job_status(eval_dir(cfg, trained), eval_hash(cfg, trained.name))
    if evaluation.state is not JobState.MISSING:
        return evaluation
    training = job_status(trained, trained.name)
    if training.state is JobState.DONE:
        return JobStatus(JobState.MISSING, f"trained ({trained.name}), not evaluated with these settings")
    if training.state is JobState.MISSING and not training.detail:
        return JobStatus(JobState.MISSING, f"training {trained.name} not started")
    return JobStatus(training.state, f"training {trained.name}: {training.detail}".rstrip(": "))


def count_done(cells: list[Cell]) -> int:
    """How many of ``cells`` have a finished record (what ``report --status`` counts as done)."""
    return sum(cell_status(c).state is JobState.DONE for c in cells)
