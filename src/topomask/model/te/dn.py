"""DN-DETR denoising queries (Li et al., CVPR 2022; IDEA-Research/DN-DETR ``models/DN_DAB_DETR/dn_components.py``
``prepare_for_dn``), for training only.

Every GT box of a batch is repeated in ``groups`` groups; in each copy the label is flipped to a random attribute
with probability ``label_noise`` (DN-DETR ``label_noise_scale`` 0.2) and the box jittered: centre by up to
``box_noise * (w / 2, h / 2)``, size by up to ``box_noise * (w, h)`` (``box_noise_scale`` 0.4), clamped to
``[0, 1]``. A DN query's content is the label embedding of its (noised) label with the indicator channel set to
1 (matching queries carry the "no label" embedding and indicator 0), its anchor the noised box. Images with fewer
GT boxes than the batch's most are padded (``valid`` False), as DN-DETR pads to ``single_pad``.

The self-attention mask (True = blocked) keeps the matching queries from seeing any DN query (so inference, which
has no DN queries, sees the same computation) and each DN group from seeing the other groups.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor


@dataclass(frozen=True)
class DnSettings:
    """Switch and noise of the denoising queries (DN-DETR's defaults: 5 groups, 0.2, 0.4)."""

    enabled: bool = True
    groups: int = 5
    label_noise: float = 0.2
    box_noise: float = 0.4

    def __post_init__(self) -> None:
        if self.groups < 1 or not 0 <= self.label_noise <= 1 or self.box_noise < 0:
            raise ValueError(f"te.dn: groups must be >= 1, label_noise in [0, 1], box_noise >= 0, got {self}")


@dataclass
class DnQueries:
    """The noised queries of one batch, ``P = groups * pad`` per image.

    Attributes:
        labels: ``(B, P)`` int64 noised labels (input). boxes: ``(B, P, 4)`` noised anchors (input).
        target_labels: ``(B, P)`` int64 clean labels; target_boxes: ``(B, P, 4)`` clean boxes (the targets).
        valid: ``(B, P)`` bool, False at padding.
        blocked: ``(P + Q, P + Q)`` bool self-attention mask, DN queries first.
    """

    labels: Tensor
    boxes: Tensor
    target_labels: Tensor
    target_boxes: Tensor
    valid: Tensor
    blocked: Tensor


def make_dn_queries(gt_labels: list[Tensor], gt_boxes: list[Tensor], num_queries: int, num_classes: int,
                    settings: DnSettings) -> DnQueries | None:
    """DN queries for GT ``labels (T_b,)`` / ``boxes (T_b, 4)`` per image, or ``None`` when no image has a GT box."""
    pad = max((len(labels) for labels in gt_labels), default=0)
    if pad == 0:
        return None
    device = gt_boxes[0].device
    batch, groups = len(gt_labels), settings.groups
    labels = torch.zeros(batch, pad, dtype=torch.int64, device=device)
    boxes = torch.full((batch, pad, 4), 0.5, device=device)
    valid = torch.zeros(batch, pad, dtype=torch.bool, device=device)
    for b, (lab, box) in enumerate(zip(gt_labels, gt_boxes)):
        labels[b, : len(lab)], boxes[b, : len(lab)], valid[b, : len(lab)] = lab, box, True
    target_labels, target_boxes = labels.repeat(1, groups), boxes.repeat(1, groups, 1)
    valid = valid.repeat(1, groups)
    flip = torch.rand(target_labels.shape, device=device) < settings.label_noise
    noisy_labels = torch.where(flip, torch.randint_like(target_labels, num_classes), target_labels)
    diff = torch.cat([target_boxes[..., 2:] / 2, target_boxes[..., 2:]], dim=-1)
    noise = (torch.rand_like(target_boxes) * 2 - 1) * diff * settings.box_noise
    noisy_boxes = (target_boxes + noise).clamp(0.0, 1.0)
    size = groups * pad
    blocked = torch.zeros(size + num_queries, size + num_queries, dtype=torch.bool, device=device)
    blocked[size:, :size] = True
    for g in range(groups):
        lo, hi = g * pad, (g + 1) * pad
        blocked[lo:hi, :lo] = True
        blocked[lo:hi, hi:size] = True
    return DnQueries(noisy_labels, noisy_boxes, target_labels, target_boxes, valid, blocked)
