"""A bf16-mixed Lightning training step of the tiny model, BEV encoder (voxel pooling) included."""

from __future__ import annotations

import lightning.pytorch as pl
import pytest
import torch

from tests.lit.builders import tiny_config, write_frames
from topomask.lit.datamodule import OpenLaneV2DataModule
from topomask.lit.factory import module_from_config
from topomask.model.bev import IMAGE_PREPROCESS
from topomask.model.bev.presets import RING_CAMERAS, TINY_GRID


class Losses(pl.Callback):
    def __init__(self) -> None:
        self.losses: list[float] = []

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        self.losses.append(float(outputs["loss"]))


@pytest.mark.parametrize("lidar", [False, True], ids=["camera", "camera_lidar"])
def test_bf16_mixed_training_steps_update_encoder_and_decoder(tmp_path, lidar: bool) -> None:
    frames = write_frames(tmp_path, 2, lidar=lidar)
    pl.seed_everything(0, verbose=False)
    module = module_from_config(tiny_config("bda", "ml1m", lidar=lidar, cameras=2))
    before = {name: p.detach().clone() for name, p in module.named_parameters()}
    dm = OpenLaneV2DataModule(frames, frames, tmp_path, TINY_GRID, IMAGE_PREPROCESS["tiny"], cameras=RING_CAMERAS[:2],
                              use_lidar=lidar, batch_size=2)
    losses = Losses()
    trainer = pl.Trainer(accelerator="cpu", precision="bf16-mixed", max_steps=2, gradient_clip_val=35.0,
                         logger=False, enable_checkpointing=False, enable_progress_bar=False,
                         enable_model_summary=False, limit_val_batches=0, callbacks=[losses])
    trainer.fit(module, datamodule=dm)
    assert len(losses.losses) == 2 and all(torch.isfinite(torch.tensor(losses.losses)))
    changed = {name for name, p in module.named_parameters() if not torch.equal(p.detach(), before[name])}
    # gradients reached the encoder through the pooling (lift head and backbone) and the decoder
    assert any(n.startswith("bev_encoder.lift.") for n in changed)
    assert any(n.startswith("bev_encoder.backbone.") for n in changed)
    assert any(n.startswith("decoder.") for n in changed)
    if lidar:  # the LiDAR voxel encoder trains under autocast too (its max-pooled volume takes the bf16 dtype)
        assert any(n.startswith("bev_encoder.lidar.") for n in changed)
    assert all(p.dtype == torch.float32 for p in module.parameters())  # mixed: fp32 master weights
