"""Optimiser and learning-rate schedule of TopoMaskV3 (supplementary "Optimization Parameters").

AdamW with base lr 3e-4 and weight decay 1e-2; the image backbone and the BEV encoder train at
0.1 x the base lr; a polynomial decay (power 0.9) over the run, preceded by a linear warm-up of
1000 iterations (mmcv's ``PolyLrUpdaterHook`` with ``warmup='linear'``; the start factor
``warmup_ratio`` = 1/3 is the mmdetection default, the paper does not give it). Gradient-norm
clipping at 35 is the Trainer's ``gradient_clip_val``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class OptimSettings:
    """Optimiser hyper-parameters (paper defaults)."""

    lr: float = 3e-4
    weight_decay: float = 1e-2
    encoder_lr_mult: float = 0.1
    warmup_steps: int = 1000
    warmup_ratio: float = 1.0 / 3.0
    poly_power: float = 0.9
    betas: tuple[float, float] = (0.9, 0.999)


def lr_factor(step: int, total_steps: int, settings: OptimSettings) -> float:
    """Multiplier of the base lr at optimisation step ``step`` (0-based) of ``total_steps``.

    ``(1 - step / total_steps) ** power`` times the linear warm-up factor, which rises from
    ``warmup_ratio`` at step 0 to 1 at ``warmup_steps``.
    """
    total = max(int(total_steps), 1)
    poly = max(0.0, 1.0 - min(step, total) / total) ** settings.poly_power
    if settings.warmup_steps > 0 and step < settings.warmup_steps:
        k = (1.0 - step / settings.warmup_steps) * (1.0 - settings.warmup_ratio)
        return poly * (1.0 - k)
    return poly


def build_optimizer(encoder: nn.Module, decoder: nn.Module, settings: OptimSettings,
                    fused: bool = True) -> torch.optim.AdamW:
    """AdamW with two groups: ``encoder`` (backbone + BEV) at ``lr * encoder_lr_mult``, ``decoder`` at ``lr``.

    ``fused``: PyTorch's fused kernel (CPU and CUDA), the same update as the per-parameter loop up to float
    rounding and on CPU about 5x cheaper (that loop was the largest non-convolution part of a tiny step,
    ``docs/model.md``); otherwise the multi-tensor (``foreach``) loop. A fused AdamW unscales fp16 gradients
    itself, so it must not be used with a gradient scaler whose gradients are clipped before the step
    (``TopoMaskModule`` picks it for fp32 and bf16 only)."""
    groups = [
        {"params": [p for p in decoder.parameters() if p.requires_grad], "lr": settings.lr, "name": "decoder"},
        {"params": [p for p in encoder.parameters() if p.requires_grad],
         "lr": settings.lr * settings.encoder_lr_mult, "name": "encoder"},
    ]
    groups = [g for g in groups if g["params"]]
    kind = {"fused": True} if fused else {"foreach": True}
    return torch.optim.AdamW(groups, lr=settings.lr, weight_decay=settings.weight_decay, betas=settings.betas, **kind)


def build_scheduler(optimizer: torch.optim.Optimizer, total_steps: int,
                    settings: OptimSettings) -> torch.optim.lr_scheduler.LambdaLR:
    """Per-step warm-up + poly schedule applied to every parameter group."""
    return torch.optim.lr_scheduler.LambdaLR(optimizer, lambda step: lr_factor(step, total_steps, settings))
