"""What the overfit benchmarks share: the stopping rule (stop once every target metric is reached), the trainer and
the optimiser options."""

from __future__ import annotations

import argparse
import time
from collections.abc import Mapping, Sequence
from typing import Any

import lightning.pytorch as pl


class StopWhenFitted(pl.Callback):
    """Stop once every ``targets`` metric (a validation key without ``val/``, e.g. ``mask/v1.1/DET_t``) reaches its
    value; prints ``shown`` (keys, or key suffixes such as ``/DET_l`` matched among the v1.1 keys) at each validation
    and keeps the history ``(step, seconds since start, metrics)``; ``reached_at`` is the first step that met them."""

    def __init__(self, targets: Mapping[str, float], shown: Sequence[str]) -> None:
        self.targets, self.shown = dict(targets), tuple(shown)
        self.history: list[tuple[int, float, dict[str, float]]] = []
        self.reached_at: int | None = None
        self.start = time.perf_counter()

    def _shown(self, metrics: Mapping[str, float]) -> dict[str, float]:
        exact = {k: round(metrics.get(k, float("nan")), 3) for k in self.shown if not k.startswith("/")}
        suffixes = tuple(k for k in self.shown if k.startswith("/"))
        matched = {k: round(v, 3) for k, v in metrics.items() if suffixes and k.endswith(suffixes) and "/v1.1/" in k}
        return {**exact, **matched}

    def on_validation_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        metrics = {k[4:]: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("val/")}
        step, elapsed = trainer.global_step, time.perf_counter() - self.start
        self.history.append((step, elapsed, metrics))
        print(f"step {step:5d}  {elapsed:7.1f} s  loss {float(trainer.callback_metrics.get('train/loss', 0)):.2f}  "
              f"{self._shown(metrics)}", flush=True)
        if self.reached_at is None and all(metrics.get(k, 0.0) >= v for k, v in self.targets.items()):
            self.reached_at = step
            trainer.should_stop = True


def overfit_trainer(max_steps: int, eval_every: int, stopper: StopWhenFitted) -> pl.Trainer:
    """The CPU trainer of an overfit run: validation (the scored predictions) every ``eval_every`` steps, no
    checkpoints, logger or progress bar, the paper's gradient clip 35, stopped by ``stopper``."""
    return pl.Trainer(accelerator="cpu", max_steps=max_steps, gradient_clip_val=35.0, logger=False,
                      enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
                      check_val_every_n_epoch=None, val_check_interval=eval_every, num_sanity_val_steps=0,
                      callbacks=[stopper])


def add_optim_arguments(parser: argparse.ArgumentParser) -> None:
    """``--lr``, ``--encoder-lr-mult`` and ``--warmup-steps``: override the model preset's ``optim`` (default: the
    preset's own values)."""
    parser.add_argument("--lr", type=float, default=None, help="base learning rate (default: the preset's)")
    parser.add_argument("--encoder-lr-mult", type=float, default=None,
                        help="PV + BEV backbone learning-rate multiplier (default: the preset's)")
    parser.add_argument("--warmup-steps", type=int, default=None, help="linear warm-up steps (default: the preset's)")


def apply_optim_arguments(model: dict[str, Any], args: argparse.Namespace) -> dict[str, Any]:
    """``model`` (a model preset as a dict) with the ``optim`` values that ``args`` sets replaced."""
    given = {"lr": args.lr, "encoder_lr_mult": args.encoder_lr_mult, "warmup_steps": args.warmup_steps}
    return {**model, "optim": {**model.get("optim", {}), **{k: v for k, v in given.items() if v is not None}}}
