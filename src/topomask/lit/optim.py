"""Optimiser and learning-rate schedule of TopoMaskV3 (supplementary "Optimization Parameters").

AdamW with base lr 3e-4 and weight decay 1e-2; "the learning rates for both the PV and BEV backbones were
scaled by 0.1"; a polynomial decay (power 0.9) over the run, preceded by a linear warm-up of 1000 iterations
(mmcv's ``PolyLrUpdaterHook`` with ``warmup='linear'``; the start factor ``warmup_ratio`` = 1/3 is the
mmdetection default, the paper does not give it). Gradient-norm clipping at 35 is the Trainer's
``gradient_clip_val``.

Which parameters are the "PV and BEV backbones" (the paper does not list them). Following TopoNet's and
BEVFormer's ``paramwise_cfg=dict(custom_keys={'img_backbone': dict(lr_mult=0.1)})``, the PV backbone is the
ResNet trunk only (``BevEncoder.backbone.body``, the ImageNet-pretrained part); the FPN is mmdet's
``img_neck``, randomly initialised, and trains at the full rate. The BEV backbone is :class:`BevNeck`
(``BevEncoder.neck``, the strided residual stages on ``F_BEV``: BEVDet's ``img_bev_encoder_backbone``). The
other randomly initialised encoder parts (FPN, depth / context head, LiDAR encoder, Z x C collapse conv) and
the decoder + criterion train at the base lr. The groups are named (:data:`GROUP_NAMES`) so a test can check
that every parameter is in exactly one of them.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class OptimSettings:
    """Optimiser hyper-parameters (paper defaults). ``encoder_lr_mult`` is the PV + BEV backbone multiplier."""

    lr: float = 3e-4
    weight_decay: float = 1e-2
    encoder_lr_mult: float = 0.1
    warmup_steps: int = 1000
    warmup_ratio: float = 1.0 / 3.0
    poly_power: float = 0.9
    betas: tuple[float, float] = (0.9, 0.999)


#: parameter groups in optimiser order (the decoder stays group 0): the two backbones at ``lr * encoder_lr_mult``,
#: the rest at ``lr``.
GROUP_NAMES = ("decoder", "pv_backbone", "bev_backbone", "encoder_other")
#: where each scaled group lives in the encoder (submodule paths of :class:`~topomask.model.bev.BevEncoder`).
BACKBONE_MODULES = {"pv_backbone": "backbone.body", "bev_backbone": "neck"}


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


def _trainable(module: nn.Module) -> list[nn.Parameter]:
    return [p for p in module.parameters() if p.requires_grad]


def parameter_groups(encoder: nn.Module, decoder: nn.Module, settings: OptimSettings) -> list[dict]:
    """AdamW parameter groups ``{"name", "params", "lr"}`` in :data:`GROUP_NAMES` order (empty groups dropped).

    ``decoder`` = ``decoder``'s trainable parameters at ``lr``; ``pv_backbone`` = ``encoder.backbone.body`` and
    ``bev_backbone`` = ``encoder.neck`` at ``lr * encoder_lr_mult``; ``encoder_other`` = every other trainable
    encoder parameter at ``lr``.

    Raises:
        ValueError: ``encoder`` lacks ``backbone.body`` or ``neck``.
    """
    scaled = {}
    for name, path in BACKBONE_MODULES.items():
        try:
            scaled[name] = _trainable(encoder.get_submodule(path))
        except AttributeError:
            raise ValueError(f"encoder ({type(encoder).__name__}) must have a submodule {path!r} ({name}), "
                             "as topomask.model.bev.BevEncoder does") from None
    taken = {id(p) for params in scaled.values() for p in params}
    rest = [p for p in _trainable(encoder) if id(p) not in taken]
    groups = [
        {"name": "decoder", "params": _trainable(decoder), "lr": settings.lr},
        {"name": "pv_backbone", "params": scaled["pv_backbone"], "lr": settings.lr * settings.encoder_lr_mult},
        {"name": "bev_backbone", "params": scaled["bev_backbone"], "lr": settings.lr * settings.encoder_lr_mult},
        {"name": "encoder_other", "params": rest, "lr": settings.lr},
    ]
    return [g for g in groups if g["params"]]


def te_parameter_groups(te: nn.Module, lr: float) -> list[dict]:
    """The traffic-element branch's groups: ``te_backbone`` (``te.detector.backbone``, its own ResNet, at
    ``lr * te.lr_mult * te.backbone_lr_mult``, as the lane branch's PV backbone), ``te`` (the rest of the detector,
    at the detector's rate ``lr * te.lr_mult``) and ``te_topology`` (the lane-TE topology head, at ``lr``, as the
    lane-lane topology head)."""
    backbone, topology = _trainable(te.detector.backbone), _trainable(te.lcte_head)
    taken = {id(p) for p in backbone + topology}
    detector_lr = lr * float(te.lr_mult)
    groups = [{"name": "te_backbone", "params": backbone, "lr": detector_lr * float(te.backbone_lr_mult)},
              {"name": "te", "params": [p for p in _trainable(te) if id(p) not in taken], "lr": detector_lr},
              {"name": "te_topology", "params": topology, "lr": lr}]
    return [g for g in groups if g["params"]]


def build_optimizer(encoder: nn.Module, decoder: nn.Module, settings: OptimSettings,
                    fused: bool = True, extra_groups: list[dict] | None = None) -> torch.optim.AdamW:
    """AdamW over :func:`parameter_groups` (the PV and BEV backbones at ``lr * encoder_lr_mult``, the rest at ``lr``).

    ``fused``: PyTorch's fused kernel (CPU and CUDA), the same update as the per-parameter loop up to float
    rounding and on CPU about 5x cheaper (that loop was the largest non-convolution part of a tiny step,
    ``docs/model.md``); otherwise the multi-tensor (``foreach``) loop. A fused AdamW unscales fp16 gradients
    itself, so it must not be used with a gradient scaler whose gradients are clipped before the step
    (``TopoMaskModule`` picks it for fp32 and bf16 only). ``extra_groups`` (the TE branch's,
    :func:`te_parameter_groups`) follow the lane model's groups."""
    kind = {"fused": True} if fused else {"foreach": True}
    groups = parameter_groups(encoder, decoder, settings) + list(extra_groups or [])
    return torch.optim.AdamW(groups, lr=settings.lr,
                             weight_decay=settings.weight_decay, betas=settings.betas, **kind)


def build_scheduler(optimizer: torch.optim.Optimizer, total_steps: int,
                    settings: OptimSettings) -> torch.optim.lr_scheduler.LambdaLR:
    """Per-step warm-up + poly schedule applied to every parameter group."""
    return torch.optim.lr_scheduler.LambdaLR(optimizer, lambda step: lr_factor(step, total_steps, settings))
