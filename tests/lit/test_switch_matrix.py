"""Every ablation switch combination trains: attention x matcher x sensor x offset/height heads.

Each valid combination runs two optimisation steps of the tiny preset (real BEV encoder with two
cameras and small random images, real raster targets); invalid combinations fail with a message
that names the keys.
"""

from __future__ import annotations

import itertools

import pytest
import torch

from tests.lit.builders import random_batch, tiny_config
from topomask.lit.factory import module_from_config
from topomask.lit.optim import build_optimizer, build_scheduler

COMBINATIONS = list(itertools.product(["ma", "bda"], ["mm", "ml1m"], [False, True], [True, False]))


def train_steps(module, batch, steps: int) -> list[float]:
    optimizer = build_optimizer(module.bev_encoder, module.decoder, module.optim)
    scheduler = build_scheduler(optimizer, 100, module.optim)
    history = []
    for _ in range(steps):
        _, losses = module.compute_losses(batch)
        optimizer.zero_grad()
        losses["loss"].backward()
        torch.nn.utils.clip_grad_norm_(module.parameters(), 35.0)
        optimizer.step()
        scheduler.step()
        history.append(float(losses["loss"].detach()))
    return history


@pytest.mark.parametrize("attention,matcher,lidar,dense", COMBINATIONS)
def test_every_combination_trains_two_steps(attention: str, matcher: str, lidar: bool, dense: bool) -> None:
    torch.manual_seed(0)
    bezier = attention == "bda" or matcher == "ml1m"
    cfg = tiny_config(attention, matcher, lidar=lidar, offset=dense, height=dense, bezier=bezier, cameras=2)
    module = module_from_config(cfg)
    assert module.bev_encoder.use_lidar == lidar
    batch = random_batch(2, lidar, cameras=2, image_hw=(64, 96))
    before = {n: p.detach().clone() for n, p in module.named_parameters()}
    history = train_steps(module, batch, 2)
    assert all(torch.isfinite(torch.tensor(history)))
    outputs = module(batch)
    assert ("pred_offsets" in outputs) == dense and ("pred_heights" in outputs) == dense
    assert ("pred_beziers" in outputs) == bezier
    changed = [n for n, p in module.named_parameters() if not torch.equal(before[n], p.detach())]
    assert any(n.startswith("bev_encoder.") for n in changed) and any(n.startswith("decoder.") for n in changed)
    if lidar:
        assert any(n.startswith("bev_encoder.lidar.") for n in changed)


@pytest.mark.parametrize("attention,matcher,key", [("bda", "mm", "attention=bda"), ("ma", "ml1m", "matcher=ml1m"),
                                                   ("bda", "ml1m", "attention=bda")])
def test_bezier_dependent_switches_without_the_bezier_head_fail_clearly(attention: str, matcher: str, key: str) -> None:
    with pytest.raises(ValueError, match=f"{key} .*needs the Bezier head"):
        module_from_config(tiny_config(attention, matcher, bezier=False, cameras=2))


def test_unset_bezier_switch_follows_attention() -> None:
    assert module_from_config(tiny_config("bda", "mm", bezier=None, cameras=2)).decoder.bezier_head
    assert not module_from_config(tiny_config("ma", "mm", bezier=None, cameras=2)).decoder.bezier_head
    with pytest.raises(ValueError, match="matcher=ml1m"):
        module_from_config(tiny_config("ma", "ml1m", bezier=None, cameras=2))


def test_lidar_batches_need_a_lidar_encoder() -> None:
    module = module_from_config(tiny_config(cameras=2, lidar=False))
    with pytest.raises(ValueError, match="camera-only encoder"):
        module(random_batch(1, True, cameras=2, image_hw=(64, 96)))


def test_bf16_mixed_precision_decoder_step_is_finite() -> None:
    """trainer.precision=bf16-mixed wraps the step in autocast; the decoder runs in bf16, the criterion and matcher
    in float32. (The BEV encoder runs in float32 here: its CPU sparse voxel pooling has no bf16 kernel.)"""
    torch.manual_seed(0)
    module = module_from_config(tiny_config("bda", "ml1m", cameras=2))
    batch = random_batch(2, False, cameras=2, image_hw=(64, 96))
    bev = module.bev_encoder(batch["images"], batch["intrinsics"], batch["cam_to_ego"], None)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        outputs = module.decoder(bev)
        losses = module.criterion(outputs, batch["targets"])
    assert outputs["pred_masks"].dtype == torch.bfloat16
    assert losses["loss"].dtype == torch.float32 and torch.isfinite(losses["loss"])
    losses["loss"].backward()
    grads = [p.grad for p in module.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)
