"""Hungarian matchers of TopoMaskV3: mask matcher (MM) and Mask-L1 mix matcher (ML1M).

Cost (supplementary "Mask-L1 Mix Matcher"): ``λ_cls C_cls + λ_BCE C_BCE + λ_Dice C_Dice + λ_reg C_reg``
with the paper's ``λ_cls = 2, λ_BCE = 5, λ_Dice = 5, λ_reg = 5``, following Mask2Former's matcher:

* ``C_cls[q, t] = -softmax(logits_q)[label_t]``;
* ``C_BCE[q, t] = mean_k BCE(m_q(a_k), g_t(a_k))`` and
  ``C_Dice[q, t] = 1 - (2 Σ_k σ(m_q) g_t + 1) / (Σ_k σ(m_q) + Σ_k g_t + 1)`` on ``K`` uniformly random
  points ``a_k`` shared by predictions and targets;
* ``C_reg[q, t] = ||c_q - ĉ_t||_1`` over all ``N x 3`` normalised Bezier coordinates (ML1M only;
  MM is the same matcher with ``λ_reg = 0``).

The costs of every image are computed in one batched pass (predictions of all images against the
targets of all images) and then split per image, so any batch size works; each image is assigned
with ``scipy.optimize.linear_sum_assignment`` (:func:`topomask.model.assignment.hungarian`).
"""

from __future__ import annotations

from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from topomask.model.assignment import hungarian
from topomask.model.targets import LaneTargets, point_sample

MatcherKind = Literal["mm", "ml1m"]


def sigmoid_ce_cost(logits: Tensor, targets: Tensor) -> Tensor:
    """Pairwise mean sigmoid BCE: ``logits (N, K)``, ``targets (M, K)`` -> ``(N, M)``."""
    pos = F.binary_cross_entropy_with_logits(logits, torch.ones_like(logits), reduction="none")
    neg = F.binary_cross_entropy_with_logits(logits, torch.zeros_like(logits), reduction="none")
    return (pos @ targets.T + neg @ (1.0 - targets).T) / logits.shape[1]


def dice_cost(logits: Tensor, targets: Tensor) -> Tensor:
    """Pairwise Dice loss with +1 smoothing: ``logits (N, K)``, ``targets (M, K)`` -> ``(N, M)``."""
    probs = logits.sigmoid()
    numerator = 2.0 * probs @ targets.T
    denominator = probs.sum(-1)[:, None] + targets.sum(-1)[None, :]
    return 1.0 - (numerator + 1.0) / (denominator + 1.0)


class HungarianMatcher(nn.Module):
    """One-to-one assignment of queries to ground-truth lanes.

    Args:
        cost_class, cost_mask, cost_dice, cost_bezier: the λ weights (``cost_bezier > 0`` = ML1M).
        num_points: ``K`` random points for the mask costs (Mask2Former: 12544).
    """

    def __init__(self, cost_class: float = 2.0, cost_mask: float = 5.0, cost_dice: float = 5.0,
                 cost_bezier: float = 0.0, num_points: int = 12544) -> None:
        super().__init__()
        if min(cost_class, cost_mask, cost_dice, cost_bezier) < 0:
            raise ValueError("matcher cost weights must be >= 0")
        self.cost_class, self.cost_mask, self.cost_dice = cost_class, cost_mask, cost_dice
        self.cost_bezier = cost_bezier
        self.num_points = num_points

    @property
    def uses_bezier(self) -> bool:
        return self.cost_bezier > 0

    @torch.no_grad()
    def cost_matrices(self, outputs: dict[str, Tensor], targets: list[LaneTargets],
                      generator: torch.Generator | None = None) -> list[Tensor]:
        """Cost matrices ``(Q, L_b)`` per image (float32, on the predictions' device: :func:`hungarian` copies them
        to the host at once)."""
        logits = outputs["pred_logits"]
        batch, num_queries = logits.shape[:2]
        if len(targets) != batch:
            raise ValueError(f"matcher got {batch} predictions but {len(targets)} target sets")
        if self.uses_bezier and "pred_beziers" not in outputs:
            raise ValueError("matcher 'ml1m' has a Bezier L1 cost but the model has no Bezier head (bezier_head=False)")
        sizes = [len(t) for t in targets]
        if sum(sizes) == 0:
            return [logits.new_zeros((num_queries, 0), dtype=torch.float32) for _ in targets]
        device = logits.device
        with torch.autocast(device_type=device.type, enabled=False):
            probs = logits.float().flatten(0, 1).softmax(-1)  # (B*Q, 5)
            labels = torch.cat([t.labels for t in targets]).to(device)
            cost = -self.cost_class * probs[:, labels]
            pred_masks = outputs["pred_masks"].float()
            points = torch.rand(1, self.num_points, 2, device=device, generator=generator)
            pred_pts = point_sample(pred_masks.flatten(0, 1)[:, None], points.expand(batch * num_queries, -1, -1))[:, 0]
            tgt_masks = torch.cat([t.masks for t in targets]).to(device=device, dtype=torch.float32)
            tgt_pts = point_sample(tgt_masks[:, None], points.expand(tgt_masks.shape[0], -1, -1))[:, 0]
            cost = cost + self.cost_mask * sigmoid_ce_cost(pred_pts, tgt_pts)
            cost = cost + self.cost_dice * dice_cost(pred_pts, tgt_pts)
            if self.uses_bezier:
                pred_bez = outputs["pred_beziers"].float().flatten(0, 1).flatten(1)
                tgt_bez = torch.cat([t.beziers for t in targets]).to(device).float().flatten(1)
                cost = cost + self.cost_bezier * torch.cdist(pred_bez, tgt_bez, p=1)
        cost = cost.view(batch, num_queries, -1)
        return [c[b] for b, c in enumerate(cost.split(sizes, dim=-1))]

    @torch.no_grad()
    def forward(self, outputs: dict[str, Tensor], targets: list[LaneTargets],
                generator: torch.Generator | None = None) -> list[tuple[Tensor, Tensor]]:
        """Assign queries to lanes.

        Returns:
            per image ``(query_idx, target_idx)`` int64 tensors of length ``min(Q, L_b)``, sorted by query, on the
            predictions' device (:func:`topomask.model.assignment.hungarian`: one copy each way per matching).
        """
        return hungarian(self.cost_matrices(outputs, targets, generator), outputs["pred_logits"].device)


def build_matcher(kind: MatcherKind, cost_class: float = 2.0, cost_mask: float = 5.0, cost_dice: float = 5.0,
                  cost_reg: float = 5.0, num_points: int = 12544) -> HungarianMatcher:
    """``"mm"``: class + mask BCE + Dice; ``"ml1m"``: plus the Bezier L1 cost with weight ``cost_reg``."""
    if kind not in ("mm", "ml1m"):
        raise ValueError(f"matcher must be 'mm' or 'ml1m', got {kind!r}")
    return HungarianMatcher(cost_class, cost_mask, cost_dice, cost_reg if kind == "ml1m" else 0.0, num_points)
