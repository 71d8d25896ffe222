"""Lightning training of the tiny preset on frames written to disk: loss goes down, checkpoints restore exactly."""

from __future__ import annotations

import lightning.pytorch as pl
import pytest
import torch

from tests.lit.builders import tiny_config, write_frames
from topomask.lit.checkpoint import CheckpointError, load_checkpoint, restore_weights
from topomask.lit.datamodule import OpenLaneV2DataModule
from topomask.lit.factory import module_from_config
from topomask.lit.optim import OptimSettings, lr_factor
from topomask.model.bev import IMAGE_PREPROCESS
from topomask.model.bev.presets import RING_CAMERAS, TINY_GRID

STEPS = 20


class LossHistory(pl.Callback):
    def __init__(self) -> None:
        self.losses: list[float] = []
        self.lrs: list[list[float]] = []

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        self.lrs.append([g["lr"] for g in trainer.optimizers[0].param_groups])  # the lr this batch steps with

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        self.losses.append(float(outputs["loss"]))


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    root = tmp_path_factory.mktemp("frames")
    frames = write_frames(root, 2, lidar=False)
    pl.seed_everything(0, workers=True, verbose=False)
    module = module_from_config(tiny_config("bda", "ml1m", cameras=2))
    dm = OpenLaneV2DataModule(frames, frames, root, TINY_GRID, IMAGE_PREPROCESS["tiny"], cameras=RING_CAMERAS[:2],
                              batch_size=2)
    history = LossHistory()
    trainer = pl.Trainer(accelerator="cpu", max_steps=STEPS, gradient_clip_val=35.0, logger=False,
                         enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
                         limit_val_batches=0, callbacks=[history])
    trainer.fit(module, datamodule=dm)
    ckpt = root / "last.ckpt"
    trainer.save_checkpoint(ckpt)
    return module, history, ckpt, dm


def test_loss_is_finite_and_decreasing_over_twenty_steps(fitted) -> None:
    _, history, _, _ = fitted
    losses = torch.tensor(history.losses)
    assert len(losses) == STEPS and torch.isfinite(losses).all()
    assert losses[-5:].mean() < 0.7 * losses[:5].mean()


def test_learning_rates_follow_warmup_and_encoder_multiplier(fitted) -> None:
    module, history, _, _ = fitted
    settings = module.optim
    decoder_lr, pv_backbone_lr, bev_backbone_lr, encoder_other_lr = history.lrs[0]
    assert decoder_lr == pytest.approx(settings.lr * lr_factor(0, STEPS, settings))
    assert pv_backbone_lr == bev_backbone_lr == pytest.approx(0.1 * decoder_lr)
    assert encoder_other_lr == decoder_lr
    peak = settings.warmup_steps
    assert history.lrs[peak][0] == pytest.approx(settings.lr * (1 - peak / STEPS) ** 0.9)


def test_lr_factor_shape() -> None:
    s = OptimSettings(warmup_steps=1000, warmup_ratio=1 / 3)
    assert lr_factor(0, 24000, s) == pytest.approx(1 / 3)
    assert lr_factor(500, 24000, s) == pytest.approx((2 / 3) * (1 - 500 / 24000) ** 0.9)
    assert lr_factor(12000, 24000, s) == pytest.approx(0.5**0.9)
    assert lr_factor(24000, 24000, s) == 0.0


def test_checkpoint_restores_weights_exactly(fitted) -> None:
    module, _, ckpt, _ = fitted
    state = torch.load(ckpt, map_location="cpu", weights_only=True)  # plain tensors and values only
    assert "state_dict" in state
    fresh = module_from_config(tiny_config("bda", "ml1m", cameras=2))
    restore_weights(fresh, ckpt)
    trained, restored = module.state_dict(), fresh.state_dict()
    assert trained.keys() == restored.keys()
    assert all(torch.equal(trained[k], restored[k]) for k in trained)


def test_checkpoint_of_other_switches_is_a_clear_error(fitted) -> None:
    _, _, ckpt, _ = fitted
    with pytest.raises(CheckpointError, match="does not fit this model"):
        restore_weights(module_from_config(tiny_config("ma", "mm", bezier=False, cameras=2)), ckpt)


def test_corrupt_truncated_and_missing_checkpoints_are_clear_errors(fitted, tmp_path) -> None:
    _, _, ckpt, _ = fitted
    data = ckpt.read_bytes()
    truncated = tmp_path / "truncated.ckpt"
    truncated.write_bytes(data[: len(data) // 2])
    garbage = tmp_path / "garbage.ckpt"
    garbage.write_bytes(b"not a checkpoint" * 100)
    for path in (truncated, garbage):
        with pytest.raises(CheckpointError, match=f"{path.name} is corrupt or truncated"):
            load_checkpoint(path)
    with pytest.raises(CheckpointError, match="no such file"):
        load_checkpoint(tmp_path / "missing.ckpt")
    plain = tmp_path / "plain.ckpt"
    torch.save({"weights": torch.zeros(2)}, plain)
    with pytest.raises(CheckpointError, match="'state_dict'"):
        load_checkpoint(plain)


def test_predict_returns_raw_outputs_per_frame(fitted) -> None:
    module, _, _, dm = fitted
    trainer = pl.Trainer(accelerator="cpu", logger=False, enable_progress_bar=False, enable_model_summary=False)
    raw = {key: frame for batch in trainer.predict(module, datamodule=dm) for key, frame in batch.items()}
    assert sorted(raw) == sorted(dm.datasets["val"].keys)
    frame = next(iter(raw.values()))
    q = module.decoder.decoder.query_feat.num_embeddings
    assert frame["masks"].shape == (q, TINY_GRID.height, TINY_GRID.width)
    assert frame["beziers"].shape == (q, 4, 3) and frame["topology"].shape == (q, q)
    assert ((frame["masks"] >= 0) & (frame["masks"] <= 1)).all()
