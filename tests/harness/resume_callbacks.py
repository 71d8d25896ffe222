"""Test-only Lightning callbacks for the exact-resume tests (tests/harness/test_resume_real.py), put into a real
training run through the config's ``callbacks`` group, e.g.
``+callbacks.trace._target_=resume_callbacks.BatchTrace +callbacks.trace.path=trace.jsonl``
(this folder on ``PYTHONPATH``; also the tracking test's killed run). Callbacks are not training keys: adding them
leaves the run's hash as it is."""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Any

import lightning.pytorch as pl
import torch


def rng_digest() -> str:
    """A short digest of the global torch CPU RNG state."""
    return hashlib.sha1(torch.get_rng_state().numpy().tobytes()).hexdigest()[:16]


class BatchTrace(pl.Callback):
    """Appends one JSON line per training step, at its start: ``step`` (optimisation steps done), ``epoch``,
    ``batch_idx`` (in the epoch), the batch's frame ``keys``, every parameter group's ``lr`` and the torch RNG
    state's digest (``rng``). A line is written and closed at once, so a SIGKILLed run leaves whole lines."""

    def __init__(self, path: str) -> None:
        self.path = Path(path)

    def on_train_batch_start(self, trainer: pl.Trainer, pl_module: pl.LightningModule, batch: Any,
                             batch_idx: int) -> None:
        line = {
            "step": int(trainer.global_step),
            "epoch": int(trainer.current_epoch),
            "batch_idx": int(batch_idx),
            "keys": [list(key) for key in batch["keys"]],
            "lr": [float(group["lr"]) for group in trainer.optimizers[0].param_groups],
            "rng": rng_digest(),
        }
        with self.path.open("a") as fh:
            fh.write(json.dumps(line) + "\n")


class FailInStep(pl.Callback):
    """Raises inside optimisation step ``step`` (0-based), after its backward pass and before the optimiser
    step: a failure in the middle of a step, after the batch was fetched, as a NaN check or an OOM would."""

    def __init__(self, step: int) -> None:
        self.step = int(step)

    def on_before_optimizer_step(self, trainer: pl.Trainer, pl_module: pl.LightningModule,
                                 optimizer: torch.optim.Optimizer) -> None:
        if trainer.global_step == self.step:
            raise RuntimeError(f"failure requested inside step {self.step}")


class HoldAtStep(pl.Callback):
    """At the start of optimisation step ``step`` (0-based), writes ``marker`` and sleeps ``seconds`` (default 600):
    a test that waits for the marker kills the run at a known step, its checkpoints before it written, however
    busy the machine (polling a running job's checkpoint could read it only after the last one)."""

    def __init__(self, step: int, marker: str, seconds: float = 600.0) -> None:
        self.step, self.marker, self.seconds = int(step), Path(marker), float(seconds)

    def on_train_batch_start(self, trainer: pl.Trainer, pl_module: pl.LightningModule, batch: Any,
                             batch_idx: int) -> None:
        if trainer.global_step == self.step:
            self.marker.write_text(str(self.step))
            time.sleep(self.seconds)
