"""Lightning Trainer, callbacks and loggers built from the config for one training attempt.

The ModelCheckpoint folder is pinned to ``<job>/checkpoints`` (otherwise Lightning derives it from
the logger's auto-incremented version and ``last.ckpt`` is never found again, see
``../shared/notes/harness-and-style.md`` §3.1). Each attempt gets its own logger version
(``attempt_<n>``), because CSVLogger deletes ``metrics.csv`` in a reused folder (rf-detr#1321).
"""

from __future__ import annotations

from datetime import timedelta
from pathlib import Path
from typing import Any

import lightning.pytorch as pl
import torch
from hydra.errors import InstantiationException
from hydra.utils import instantiate
from lightning.pytorch.callbacks import ProgressBar
from omegaconf import DictConfig, OmegaConf

from topomask.harness.jobs import CHECKPOINT_DIR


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
    """Instantiate every ``cfg.logger`` entry under ``<job>/logs`` with version ``attempt_<n>``."""
    loggers = []
    for name, node in (cfg.get("logger") or {}).items():
        if node is None or "_target_" not in node:
            continue
        kwargs: dict[str, Any] = {}
        if "save_dir" in node:
            kwargs["save_dir"] = str(job_dir / "logs")
            kwargs["version"] = f"attempt_{attempt}"
        if "run_name" in node:
            kwargs["run_name"] = run_name
        try:
            logger = instantiate(node, **kwargs)
        except (ImportError, InstantiationException) as err:
            cause = err.__cause__ or err
            if isinstance(cause, ImportError) or "available" in str(cause) or "install" in str(cause).lower():
                raise ImportError(f"logger={name} needs an extra package (pip install {name}): {cause}") from err
            raise
        loggers.append(logger)
    return loggers


def log_config(loggers: list[Any], cfg: DictConfig) -> None:
    """Log a flattened, string-truncated hparam dict (MLflow limits value length, Lightning#5892)."""
    flat = _flatten(OmegaConf.to_container(cfg, resolve=True))
    params = {key: (str(value)[:250] if isinstance(value, (list, dict, str)) else value) for key, value in flat.items()}
    for logger in loggers:
        logger.log_hyperparams(params)


def _flatten(node: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(node, dict):
        out: dict[str, Any] = {}
        for key, value in node.items():
            out.update(_flatten(value, f"{prefix}{key}."))
        return out
    return {prefix[:-1]: node}


def build_trainer(cfg: DictConfig, job_dir: Path, attempt: int, run_name: str) -> pl.Trainer:
    """The configured Trainer with pinned checkpoints, per-attempt loggers and ``default_root_dir=job_dir``."""
    callbacks = build_callbacks(cfg, job_dir)
    loggers = build_loggers(cfg, job_dir, attempt, run_name)
    if cfg.extras.get("torch_threads"):
        torch.set_num_threads(int(cfg.extras.torch_threads))
    trainer: pl.Trainer = instantiate(
        cfg.trainer, callbacks=callbacks, logger=loggers or False, default_root_dir=str(job_dir)
    )
    if loggers:
        log_config(loggers, cfg)
    return trainer


def checkpoint_step(path: Path) -> int:
    """Global optimisation step stored in a Lightning checkpoint."""
    state = torch.load(path, map_location="cpu", weights_only=True)
    if "global_step" not in state:
        raise ValueError(f"{path}: not a Lightning checkpoint (no 'global_step'); delete it to restart the run")
    return int(state["global_step"])
