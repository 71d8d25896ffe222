"""Lightning Trainer, callbacks and loggers built from the config for one training attempt.

The ModelCheckpoint folder is pinned to ``<job>/checkpoints`` (otherwise Lightning derives it from
the logger's auto-incremented version and ``last.ckpt`` is never found again). Each attempt gets its own CSV
version (``attempt_<n>``), because CSVLogger deletes ``metrics.csv`` in a reused folder (rf-detr#1321); TensorBoard
and MLflow keep one run per training (:mod:`topomask.harness.tracking`).
"""

from __future__ import annotations

from datetime import timedelta
from pathlib import Path
from typing import Any

import lightning.pytorch as pl
import torch
from hydra.errors import InstantiationException
from hydra.utils import instantiate
from lightning.pytorch.callbacks import LearningRateMonitor, ProgressBar
from omegaconf import DictConfig

from topomask.harness.jobs import CHECKPOINT_DIR
from topomask.harness.tracking import (
    TRACKER_TARGETS,
    log_training_params,
    rank_zero,
    remember_training_runs,
    training_logger_kwargs,
)


def build_callbacks(cfg: DictConfig, job_dir: Path) -> list[pl.Callback]:
    """Instantiate every non-null ``cfg.callbacks`` entry; entries with a ``dirpath`` key get the pinned folder.

    A number under ``train_time_interval`` (ModelCheckpoint's, a ``timedelta``) is read as minutes
    (``checkpoint_every_minutes``). Progress-bar callbacks are dropped when ``trainer.enable_progress_bar`` is false.
    """
    callbacks: list[pl.Callback] = []
    for name, node in (cfg.get("callbacks") or {}).items():
        if node is None or "_target_" not in node:
            continue
        pinned: dict[str, Any] = {"dirpath": str(job_dir / CHECKPOINT_DIR)} if "dirpath" in node else {}
        if node.get("train_time_interval") is not None:
            pinned["train_time_interval"] = timedelta(minutes=float(node.train_time_interval))
        callback = instantiate(node, **pinned)
        if isinstance(callback, ProgressBar) and not cfg.trainer.get("enable_progress_bar", True):
            continue
        if not isinstance(callback, pl.Callback):
            raise TypeError(f"callbacks.{name}: {node._target_} is not a lightning Callback")
        callbacks.append(callback)
    return callbacks


def build_loggers(cfg: DictConfig, job_dir: Path, attempt: int, run_name: str) -> list[Any]:
    """Instantiate every ``cfg.logger`` entry under ``<job>/logs`` (CSV: a version per attempt; TensorBoard and
    MLflow: one run per training, continued by each attempt, :mod:`topomask.harness.tracking`; on rank 0 only)."""
    loggers = []
    for name, node in (cfg.get("logger") or {}).items():
        if node is None or "_target_" not in node:
            continue
        if node._target_ in TRACKER_TARGETS and not rank_zero():
            continue  # MLflow's client opens (and creates) its store when built; Lightning logs on rank 0 only
        try:
            logger = instantiate(node, **training_logger_kwargs(node, job_dir, attempt, run_name))
        except (ImportError, InstantiationException) as err:
            cause = err.__cause__ or err
            if isinstance(cause, ImportError) or "available" in str(cause) or "install" in str(cause).lower():
                raise ImportError(f"logger={name} needs an extra package (pip install -e '.[tracking]', or pip "
                                  f"install {name}): {cause}") from err
            raise
        loggers.append(logger)
    return loggers


def build_trainer(cfg: DictConfig, job_dir: Path, attempt: int, run_name: str,
                  overrides: list[str] | None = None) -> pl.Trainer:
    """The configured Trainer with pinned checkpoints, per-attempt loggers and ``default_root_dir=job_dir``; with a
    logger, a :class:`LearningRateMonitor` (each parameter group's rate, every logged step) and the config, the
    overrides and the training hash (``run_name``) as its parameters."""
    callbacks = build_callbacks(cfg, job_dir)
    loggers = build_loggers(cfg, job_dir, attempt, run_name)
    if loggers:
        callbacks.append(LearningRateMonitor(logging_interval="step"))
    if cfg.extras.get("torch_threads"):
        torch.set_num_threads(int(cfg.extras.torch_threads))
    trainer: pl.Trainer = instantiate(
        cfg.trainer, callbacks=callbacks, logger=loggers or False, default_root_dir=str(job_dir)
    )
    if loggers:
        remember_training_runs(loggers, job_dir)
        log_training_params(loggers, cfg, overrides or [], run_name)
    return trainer


def checkpoint_step(path: Path) -> int:
    """Global optimisation step stored in a Lightning checkpoint."""
    state = torch.load(path, map_location="cpu", weights_only=True)
    if "global_step" not in state:
        raise ValueError(f"{path}: not a Lightning checkpoint (no 'global_step'); delete it to restart the run")
    return int(state["global_step"])
