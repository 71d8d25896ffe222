"""Periodic checkpoints: every 50 steps by default, by time and at each epoch's end with ``recipe=paper``.

At paper scale a checkpoint is ~1.2 GB (weights and both AdamW moments), so saving one every 50 steps would write
~2 TB over the 24 epochs; ``recipe=paper`` saves ``last.ckpt`` every 30 minutes of training and at each epoch's end
instead. The callbacks are built from the composed job config (as a training builds them) and driven by a real
Lightning fit of a small model, so the test checks when they save, not only how they are configured.
"""

from __future__ import annotations

from datetime import timedelta
from pathlib import Path

import lightning.pytorch as pl
import pytest
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.demos.boring_classes import BoringModel

from topomask.harness.jobs import CHECKPOINT_DIR
from topomask.harness.lightning_setup import build_callbacks
from topomask.harness.sweeps import compose_cell, composer
from topomask.harness.validate import ConfigError, validate


def _cell(*overrides: str):
    with composer():
        return compose_cell(list(overrides))


def _checkpoints(job: Path, *overrides: str) -> list[ModelCheckpoint]:
    cell = _cell("trainer.enable_progress_bar=false", *overrides)
    validate(cell.cfg, cell.choices)
    return [c for c in build_callbacks(cell.cfg, job) if isinstance(c, ModelCheckpoint)]


class SaveSteps(pl.Callback):
    """The global step of every checkpoint the trainer writes."""

    def __init__(self) -> None:
        self.steps: list[int] = []

    def on_save_checkpoint(self, trainer: pl.Trainer, pl_module: pl.LightningModule, checkpoint: dict) -> None:
        self.steps.append(trainer.global_step)


def _saves(callbacks: list[pl.Callback], max_steps: int) -> list[int]:
    """The steps at which ``callbacks`` saved during ``max_steps`` steps of Lightning's BoringModel on the CPU."""
    saves = SaveSteps()
    trainer = pl.Trainer(accelerator="cpu", max_steps=max_steps, callbacks=[*callbacks, saves], logger=False,
                         enable_progress_bar=False, enable_model_summary=False, num_sanity_val_steps=0,
                         limit_val_batches=0)
    trainer.fit(BoringModel())
    return saves.steps


EPOCH = len(BoringModel().train_dataloader())
"""Steps in one BoringModel epoch."""


def test_the_default_saves_last_every_50_steps(tmp_path: Path) -> None:
    (periodic,) = _checkpoints(tmp_path)
    assert (periodic._every_n_train_steps, periodic._train_time_interval) == (50, None)
    assert periodic.dirpath == str(tmp_path / CHECKPOINT_DIR)
    assert _saves([periodic], max_steps=120) == [50, 100]


def test_paper_recipe_saves_by_time_and_at_each_epoch_end(tmp_path: Path) -> None:
    timed, per_epoch = _checkpoints(tmp_path / "paper", "recipe=paper", "bev.weights=null")
    assert timed._train_time_interval == timedelta(minutes=30) and timed._every_n_train_steps == 0
    assert per_epoch._every_n_epochs == 1 and per_epoch._train_time_interval is None
    assert {timed.dirpath, per_epoch.dirpath} == {str(tmp_path / "paper" / CHECKPOINT_DIR)}
    # well inside 30 minutes: saved at the first epoch's end and where max_steps ends the second, never in between
    assert sorted(set(_saves([timed, per_epoch], max_steps=EPOCH + 3))) == [EPOCH, EPOCH + 3]
    assert sorted(p.name for p in (tmp_path / "paper" / CHECKPOINT_DIR).iterdir()) == ["epoch_01.ckpt", "last.ckpt"]

    (timed_alone, _) = _checkpoints(tmp_path / "timed", "recipe=paper", "bev.weights=null")
    assert _saves([timed_alone], max_steps=EPOCH + 3) == [EPOCH + 3]  # Lightning's save of last.ckpt at the end


def test_a_zero_minute_interval_saves_after_every_step(tmp_path: Path) -> None:
    (timed,) = _checkpoints(tmp_path, "checkpoint_every_n_steps=null", "checkpoint_every_minutes=0")
    assert _saves([timed], max_steps=3) == [1, 2, 3]


@pytest.mark.parametrize("overrides,message", [
    (("checkpoint_every_minutes=30",), r"checkpoint_every_n_steps=50 and checkpoint_every_minutes=30: set one"),
    (("checkpoint_every_n_steps=0",), r"checkpoint_every_n_steps=0: expected a positive number of steps"),
    (("checkpoint_every_n_steps=null", "checkpoint_every_minutes=-1"), r"checkpoint_every_minutes=-1: expected"),
    (("recipe=paper", "checkpoint_every_n_steps=100"), r"checkpoint_every_n_steps=100 and checkpoint_every_minutes=30"),
])
def test_a_cadence_lightning_would_refuse_fails_before_any_work(overrides: tuple[str, ...], message: str) -> None:
    cell = _cell(*overrides)
    with pytest.raises(ConfigError, match=message):
        validate(cell.cfg, cell.choices)
