"""Training objective of TopoMaskV3 (supplementary "Loss Functions"), laid out as Mask2Former's ``SetCriterion``.

For the final prediction and every auxiliary (per-layer) prediction, queries are matched to lanes
with the Hungarian matcher, then:

* ``loss_cls``: cross-entropy over 4 quad directions + no-object, no-object weight 0.1, weight 2;
* ``loss_mask`` / ``loss_dice``: BCE and Dice on ``K`` importance-sampled points (Mask2Former:
  ``K = 12544``, oversample 3, importance ratio 0.75), each weight 5, averaged over target lanes;
* ``loss_offset``: ``Σ ||O - Ô||_1 M_fg / Σ M_fg`` over the matched queries (weight 20);
* ``loss_height``: ``Σ |H - Ĥ| M_fg / Σ M_fg`` over the matched queries (weight 50);
* ``loss_bezier``: L1 over the ``N x 3`` normalised control points, averaged over lanes (weight 5,
  the paper's λ_reg), whenever the Bezier head is on;
* ``loss_topology``: sigmoid focal loss (γ 2, α 0.25, weight 5) over **all** ``Q x Q`` query pairs
  against a target that is the GT adjacency at the matched pairs and 0 everywhere else, averaged over
  the ``B * Q * Q`` pairs, for every prediction that carries ``pred_topology`` (the final one and each
  auxiliary one, each with its own matching). The paper takes L_ll from TopoNet and says no more; this
  follows TopoNet (OpenDriveLab/TopoNet, ``projects/toponet/models/dense_heads/toponet_head.py``:
  ``_get_target_single`` builds ``lclc_target`` from the assigner's ``pos_inds`` /
  ``pos_assigned_gt_inds``, ``loss_single`` applies ``loss_rel`` with no ``avg_factor``, i.e. mmdet's
  ``FocalLoss`` mean over every pair, on every decoder layer; ``loss_weight=5`` in
  ``projects/configs/toponet_r50_8x1_24e_olv2_subset_A.py``).

Auxiliary terms carry the suffix ``_<layer>`` (``_0`` = prediction from the initial queries).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.distributed as dist
import torch.nn.functional as F
from torch import Tensor, nn

from topomask.model.heads import NUM_DIRECTIONS
from topomask.model.matcher import HungarianMatcher
from topomask.model.targets import LaneTargets, point_sample


@dataclass(frozen=True)
class LossWeights:
    """λ of every loss term (the paper's values; ``topology`` from TopoNet)."""

    cls: float = 2.0
    mask: float = 5.0
    dice: float = 5.0
    bezier: float = 5.0
    offset: float = 20.0
    height: float = 50.0
    topology: float = 5.0


def uncertain_points(logits: Tensor, num_points: int, oversample_ratio: float, importance_ratio: float,
                     generator: torch.Generator | None = None) -> Tensor:
    """Mask2Former importance sampling: the most uncertain (``-|logit|``) of oversampled points, plus random ones.

    Args:
        logits: ``(N, 1, H, W)`` mask logits.

    Returns:
        ``(N, num_points, 2)`` normalised ``(u, v)`` points.
    """
    n = logits.shape[0]
    num_sampled = int(num_points * oversample_ratio)
    candidates = torch.rand(n, num_sampled, 2, device=logits.device, generator=generator)
    uncertainty = -point_sample(logits, candidates)[:, 0].abs()
    num_uncertain = int(importance_ratio * num_points)
    idx = uncertainty.topk(num_uncertain, dim=1).indices
    chosen = torch.gather(candidates, 1, idx[..., None].expand(-1, -1, 2))
    extra = torch.rand(n, num_points - num_uncertain, 2, device=logits.device, generator=generator)
    return torch.cat([chosen, extra], dim=1)


def sigmoid_focal_loss(logits: Tensor, targets: Tensor, alpha: float = 0.25, gamma: float = 2.0) -> Tensor:
    """Element-wise sigmoid focal loss (RetinaNet; mmdet ``py_sigmoid_focal_loss`` before reduction)."""
    prob = logits.sigmoid()
    ce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    p_t = prob * targets + (1 - prob) * (1 - targets)
    alpha_t = alpha * targets + (1 - alpha) * (1 - targets)
    return alpha_t * ce * (1 - p_t) ** gamma


class SetCriterion(nn.Module):
    """Matched set loss over the final and auxiliary predictions.

    Args:
        matcher: the Hungarian matcher.
        weights: λ of each term.
        no_object_weight: class weight of the no-object class (0.1).
        num_points, oversample_ratio, importance_ratio: mask-loss point sampling (Mask2Former).
    """

    def __init__(self, matcher: HungarianMatcher, weights: LossWeights | None = None, no_object_weight: float = 0.1,
                 num_points: int = 12544, oversample_ratio: float = 3.0, importance_ratio: float = 0.75) -> None:
        super().__init__()
        self.matcher = matcher
        self.weights = weights or LossWeights()
        self.num_points, self.oversample_ratio, self.importance_ratio = num_points, oversample_ratio, importance_ratio
        class_weight = torch.ones(NUM_DIRECTIONS + 1)
        class_weight[-1] = no_object_weight
        self.register_buffer("class_weight", class_weight)

    @staticmethod
    def _num_lanes(targets: list[LaneTargets], device: torch.device) -> float:
        total = torch.tensor(float(sum(len(t) for t in targets)), device=device)
        if dist.is_available() and dist.is_initialized():
            dist.all_reduce(total)
            total = total / dist.get_world_size()
        return max(float(total), 1.0)

    def _single(self, outputs: dict[str, Tensor], targets: list[LaneTargets], indices: list[tuple[Tensor, Tensor]],
                num_lanes: float) -> dict[str, Tensor]:
        """Weighted losses of one prediction set, with ``loss_topology`` when it carries ``pred_topology``."""
        w = self.weights
        logits = outputs["pred_logits"].float()
        device = logits.device
        batch_idx = torch.cat([torch.full_like(src, b) for b, (src, _) in enumerate(indices)]).to(device)
        query_idx = torch.cat([src for src, _ in indices]).to(device)
        target_classes = torch.full(logits.shape[:2], NUM_DIRECTIONS, dtype=torch.int64, device=device)
        target_classes[batch_idx, query_idx] = torch.cat(
            [t.labels.to(device)[tgt] for t, (_, tgt) in zip(targets, indices)])
        losses = {"loss_cls": w.cls * F.cross_entropy(logits.transpose(1, 2), target_classes,
                                                      self.class_weight.to(logits.dtype))}
        if "pred_topology" in outputs:
            losses["loss_topology"] = self.topology_loss(outputs["pred_topology"], targets, indices)

        def matched(field: str) -> Tensor:
            return torch.cat([getattr(t, field).to(device)[tgt] for t, (_, tgt) in zip(targets, indices)])

        # matched queries by one flat index_select: its backward is an index_add of unique rows, far cheaper on
        # CPU than the accumulating index_put of advanced indexing [batch_idx, query_idx] (same values)
        flat_idx = batch_idx * logits.shape[1] + query_idx

        def pred(field: str) -> Tensor:
            return outputs[field].flatten(0, 1).index_select(0, flat_idx).float()

        pred_masks = pred("pred_masks")[:, None]  # (N, 1, H, W)
        if pred_masks.shape[0] == 0:
            zero = outputs["pred_masks"].sum() * 0.0
            losses.update(loss_mask=zero, loss_dice=zero)
            for key, field in (("loss_offset", "pred_offsets"), ("loss_height", "pred_heights"),
                               ("loss_bezier", "pred_beziers")):
                if field in outputs:
                    losses[key] = outputs[field].sum() * 0.0
            return losses
        with torch.no_grad():
            points = uncertain_points(pred_masks, self.num_points, self.oversample_ratio, self.importance_ratio)
            tgt_pts = point_sample(matched("masks").float()[:, None], points)[:, 0]
        pred_pts = point_sample(pred_masks, points)[:, 0]
        bce = F.binary_cross_entropy_with_logits(pred_pts, tgt_pts, reduction="none").mean(1)
        probs = pred_pts.sigmoid()
        dice = 1 - (2 * (probs * tgt_pts).sum(-1) + 1) / (probs.sum(-1) + tgt_pts.sum(-1) + 1)
        losses["loss_mask"] = w.mask * bce.sum() / num_lanes
        losses["loss_dice"] = w.dice * dice.sum() / num_lanes
        if "pred_offsets" in outputs or "pred_heights" in outputs:
            fg = matched("fg").float()
            fg_count = fg.sum().clamp(min=1.0)
            if "pred_offsets" in outputs:
                err = (pred("pred_offsets") - matched("offsets")).abs().sum(1)
                losses["loss_offset"] = w.offset * (err * fg).sum() / fg_count
            if "pred_heights" in outputs:
                err = (pred("pred_heights") - matched("heights")).abs()
                losses["loss_height"] = w.height * (err * fg).sum() / fg_count
        if "pred_beziers" in outputs:
            err = (pred("pred_beziers") - matched("beziers")).abs()
            losses["loss_bezier"] = w.bezier * err.sum() / num_lanes
        return losses

    @staticmethod
    def topology_targets(num_queries: int, adjacency: Tensor, src: Tensor, tgt: Tensor) -> Tensor:
        """All-pairs lane-lane target of one image (TopoNet ``_get_target_single``'s ``lclc_target``).

        Args:
            num_queries: ``Q``.
            adjacency: ``(G, G)`` GT successor matrix of the image's lanes (row = predecessor).
            src, tgt: the matcher's ``(M,)`` query and lane indices (query ``src[k]`` <-> lane ``tgt[k]``).

        Returns:
            ``(Q, Q)`` float: ``adjacency[tgt[a], tgt[b]]`` at ``(src[a], src[b])``, 0 at every other pair.
        """
        if adjacency.dim() != 2 or adjacency.shape[0] != adjacency.shape[1]:
            raise ValueError(f"targets.topology must be a square (G, G) matrix, got shape {tuple(adjacency.shape)}")
        target = torch.zeros(num_queries, num_queries, device=adjacency.device)
        target[src[:, None], src[None, :]] = adjacency[tgt][:, tgt].float()
        return target

    def topology_loss(self, pred_topology: Tensor, targets: list[LaneTargets],
                      indices: list[tuple[Tensor, Tensor]]) -> Tensor:
        """Weighted focal loss over every ``(Q x Q)`` lane-lane logit of the batch, averaged over the pairs.

        Args:
            pred_topology: ``(B, Q, Q)`` successor logits (row = predecessor).
            targets: one :class:`LaneTargets` per image.
            indices: the matcher's ``(query, lane)`` index pairs of this prediction, per image.

        Returns:
            ``λ_topology * mean_{b,i,j} focal(pred[b, i, j], target[b, i, j])`` (TopoNet's ``loss_lclc``).
        """
        device = pred_topology.device
        num_queries = pred_topology.shape[1]
        target = torch.stack([self.topology_targets(num_queries, t.topology.to(device), src.to(device), tgt.to(device))
                              for t, (src, tgt) in zip(targets, indices)])
        return self.weights.topology * sigmoid_focal_loss(pred_topology.float(), target).mean()

    def losses_and_indices(self, outputs: dict, targets: list[LaneTargets]
                           ) -> tuple[dict[str, Tensor], list[list[tuple[Tensor, Tensor]]]]:
        """All weighted loss terms plus their sum under ``"loss"``, and the matching of every prediction (final
        first, then ``aux_outputs`` in order; per image ``(query_idx, lane_idx)``), which the lane-TE loss reuses.

        Args:
            outputs: :class:`topomask.model.topomaskv3.TopoMaskV3` output dict.
            targets: one :class:`LaneTargets` per image.
        """
        num_lanes = self._num_lanes(targets, outputs["pred_logits"].device)
        indices = self.matcher(outputs, targets)
        matchings = [indices]
        losses = self._single(outputs, targets, indices, num_lanes)
        for i, aux in enumerate(outputs.get("aux_outputs", [])):
            aux_indices = self.matcher(aux, targets)
            matchings.append(aux_indices)
            losses.update({f"{k}_{i}": v for k, v in self._single(aux, targets, aux_indices, num_lanes).items()})
        losses["loss"] = torch.stack(list(losses.values())).sum()
        return losses, matchings

    def forward(self, outputs: dict, targets: list[LaneTargets]) -> dict[str, Tensor]:
        """All weighted loss terms plus their sum under ``"loss"`` (:meth:`losses_and_indices` without the
        matchings)."""
        return self.losses_and_indices(outputs, targets)[0]
