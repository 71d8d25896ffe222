"""Run records: ``final_metrics.json`` (written atomically and last: it is the done marker) and
the ``running.json`` / ``failed.json`` markers that ``report --status`` reads.

Metrics are nested ``metrics[output_type][topology_mode][metric] = value`` with values as the
evaluator returns them (fractions in [0, 1]); reports scale them x100. The records, not logger
files, feed the tables (``docs/reference/peer-codebases.md``, "Run records are the source of truth").
"""

from __future__ import annotations

import json
import os
import platform
import socket
import subprocess
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Final

from topomask.harness.machine import cpu_kind
from topomask.io import write_json_atomic

RECORD_FILE: Final[str] = "final_metrics.json"
RUNNING_FILE: Final[str] = "running.json"
FAILED_FILE: Final[str] = "failed.json"
SCHEMA_VERSION: Final[int] = 1
RECORD_KINDS: Final[tuple[str, ...]] = ("train", "eval", "prepare")

Metrics = dict[str, dict[str, dict[str, float]]]


class RecordError(ValueError):
    """A record file exists but is not a valid topomask run record."""


@dataclass(frozen=True)
class RunRecord:
    """One finished job.

    Attributes:
        kind: ``train`` | ``eval`` | ``prepare``.
        config_hash: the job's identity (training hash, eval hash or data hash).
        config: the resolved config the job ran with.
        seed: the global seed.
        git: ``{"commit": sha | None, "dirty": bool | None}`` of the source tree.
        metrics: ``metrics[output_type][topology_mode][metric]`` (train / eval), or per-split
            statistics ``metrics[split]["stats"][name]`` (prepare).
        timings_s: wall-clock seconds per phase (``fit``, ``raw_outputs``, ``evaluate``, ``total``).
        hardware: host, platform, torch / CUDA versions and device names.
        overrides: the Hydra overrides of the invocation that produced the record.
        train_hash: for eval records, the training run they re-scored.
        resumed_from_step: global step of the checkpoint training resumed from (None = fresh).
        steps: optimisation steps completed.
        network_batches: batches pushed through the network by this job (0 = raw-output cache hit).
        extra: task-specific details (checkpoint path, cache key, split sizes, ...).
    """

    kind: str
    config_hash: str
    config: dict[str, Any]
    seed: int | None
    git: dict[str, Any]
    metrics: dict[str, Any]
    timings_s: dict[str, float]
    hardware: dict[str, Any]
    overrides: list[str] = field(default_factory=list)
    train_hash: str | None = None
    resumed_from_step: int | None = None
    steps: int | None = None
    network_batches: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    schema_version: int = SCHEMA_VERSION
    finished_at: float = field(default_factory=time.time)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<record>") -> RunRecord:
        required = ("kind", "config_hash", "config", "metrics")
        missing = [key for key in required if key not in data]
        if missing:
            raise RecordError(f"{source}: missing field(s) {missing}; expected a topomask run record")
        if data["kind"] not in RECORD_KINDS:
            raise RecordError(f"{source}: field 'kind' is {data['kind']!r}, expected one of {list(RECORD_KINDS)}")
        known = {f for f in cls.__dataclass_fields__}
        return cls(**{k: v for k, v in data.items() if k in known})


def write_record(job_dir: Path, record: RunRecord) -> Path:
    """Write ``job_dir/final_metrics.json`` atomically, then drop the running / failed markers."""
    path = write_json_atomic(job_dir / RECORD_FILE, record.to_dict())
    for marker in (RUNNING_FILE, FAILED_FILE):
        (job_dir / marker).unlink(missing_ok=True)
    return path


def read_record(job_dir: Path) -> RunRecord | None:
    """The record in ``job_dir``, or None when the job has not finished."""
    path = job_dir / RECORD_FILE
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise RecordError(f"{path}: not valid JSON ({err})") from err
    return RunRecord.from_dict(data, source=str(path))


def mark_running(job_dir: Path, description: str) -> None:
    """Write ``running.json`` (host, pid, start time) so ``report --status`` can show the job."""
    write_json_atomic(
        job_dir / RUNNING_FILE,
        {"host": socket.gethostname(), "pid": os.getpid(), "started_at": time.time(), "job": description},
    )


def mark_failed(job_dir: Path, error: BaseException) -> Path:
    """Write ``failed.json`` with the error and its traceback; the running marker is removed."""
    path = write_json_atomic(
        job_dir / FAILED_FILE,
        {
            "error": f"{type(error).__name__}: {error}",
            "traceback": "".join(traceback.format_exception(error)),
            "failed_at": time.time(),
            "host": socket.gethostname(),
        },
    )
    (job_dir / RUNNING_FILE).unlink(missing_ok=True)
    return path


def git_state(repo: Path) -> dict[str, Any]:
    """``{"commit": sha, "dirty": bool}`` of ``repo``; None values outside a git checkout."""
    try:
        commit = subprocess.run(
            ["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True, check=True, timeout=10
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
            timeout=10,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit, "dirty": bool(status.strip())}


def hardware_info() -> dict[str, Any]:
    """Host, OS, CPU kind (:func:`topomask.harness.machine.cpu_kind`: the kernels a CPU run used), Python / torch /
    numpy / CUDA versions, CPU count, torch threads and GPU names."""
    import numpy
    import torch

    info: dict[str, Any] = {
        "host": socket.gethostname(),
        "platform": platform.platform(),
        "cpu_kind": cpu_kind(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "numpy": numpy.__version__,
        "cpu_count": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "cuda": torch.version.cuda,
        "gpus": [],
    }
    if torch.cuda.is_available():
        info["gpus"] = [torch.cuda.get_device_name(i) for i in range(torch.cuda.device_count())]
    return info
