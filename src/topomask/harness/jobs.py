"""Deterministic job folders and job states.

Folders derive from config hashes, never from timestamps, so rerunning a sweep lands in the same
folders:

    <runs>/train/<train hash>/                 a training run (shared by every table that needs it)
        final_metrics.json                     its record (written last: the done marker)
        checkpoints/last.ckpt                  pinned ModelCheckpoint folder (resume point)
        raw_outputs/<data key>.frames          cached raw per-query network outputs (streamed, sparse)
        eval/<eval hash>/final_metrics.json    re-decoded / re-scored evaluations of this run
    <runs>/prepare/<data hash>/                a prepared dataset's record (split statistics)
    <runs>/hydra/<sweep name>/<overrides>/     Hydra's own per-job folder (.hydra/, logs, job.json)
"""

from __future__ import annotations

import json
import os
import socket
from dataclasses import dataclass
from enum import Enum, unique
from pathlib import Path

from omegaconf import DictConfig

from topomask.harness.hashing import digest, eval_hash, train_hash
from topomask.harness.pipeline import data_fingerprint
from topomask.harness.records import FAILED_FILE, RUNNING_FILE, RecordError, read_record

CHECKPOINT_DIR = "checkpoints"
LAST_CHECKPOINT = "last.ckpt"


@unique
class JobState(str, Enum):
    """What ``report --status`` shows for a cell."""

    DONE = "done"
    RUNNING = "running"
    FAILED = "failed"
    MISSING = "missing"


@dataclass(frozen=True)
class JobStatus:
    state: JobState
    detail: str = ""


def runs_dir(cfg: DictConfig) -> Path:
    return Path(cfg.paths.runs_dir)


def train_dir(cfg: DictConfig) -> Path:
    """``<runs>/train/<train hash>``: the folder of the training run ``cfg`` describes."""
    return runs_dir(cfg) / "train" / train_hash(cfg)


def eval_dir(cfg: DictConfig, trained_dir: Path) -> Path:
    """``<trained run>/eval/<eval hash>``: an evaluation of ``trained_dir`` under ``cfg``'s eval keys."""
    return trained_dir / "eval" / eval_hash(cfg, trained_dir.name)


def data_key(cfg: DictConfig) -> str:
    """Identity of the evaluation data (data, split, range, data fingerprint): keys the prepare record and
    the raw cache."""
    from omegaconf import OmegaConf

    view = {key: OmegaConf.to_container(cfg[key], resolve=True) for key in ("data", "split", "range") if key in cfg}
    excluded = set(cfg.hashing.data_exclude)
    view["data"] = {k: v for k, v in view.get("data", {}).items() if k not in excluded}
    view["fingerprint"] = data_fingerprint(cfg)
    return digest(view)


def prepare_dir(cfg: DictConfig) -> Path:
    return runs_dir(cfg) / "prepare" / data_key(cfg)


def last_checkpoint(job_dir: Path) -> Path | None:
    path = job_dir / CHECKPOINT_DIR / LAST_CHECKPOINT
    return path if path.is_file() else None


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def job_status(job_dir: Path, expected_hash: str) -> JobStatus:
    """State of the job in ``job_dir`` whose identity is ``expected_hash``.

    done: a record with that hash exists. running: a running marker from a live process (or from
    another host, which cannot be checked). failed: a failed marker. missing: none of these; a
    killed job with a checkpoint is missing but resumable, and the detail says from which step.
    """
    record = read_record(job_dir)
    if record is not None:
        if record.config_hash != expected_hash:
            raise RecordError(
                f"{job_dir}: record has config_hash {record.config_hash!r}, expected {expected_hash!r}"
            )
        return JobStatus(JobState.DONE)
    running = job_dir / RUNNING_FILE
    if running.is_file():
        marker = json.loads(running.read_text())
        if marker.get("host") != socket.gethostname() or _pid_alive(int(marker.get("pid", -1))):
            return JobStatus(JobState.RUNNING, f"pid {marker.get('pid')} on {marker.get('host')}")
    failed = job_dir / FAILED_FILE
    if failed.is_file():
        return JobStatus(JobState.FAILED, json.loads(failed.read_text()).get("error", ""))
    ckpt = last_checkpoint(job_dir)
    if ckpt is not None:
        return JobStatus(JobState.MISSING, f"interrupted, resumable from {ckpt}")
    return JobStatus(JobState.MISSING)
