"""L_t (DAB-DETR) and L_lt (TopoNet) of the TE branch.

L_t, after DAB-DETR (IDEA-Research/DAB-DETR ``models/DAB_DETR/DABDETR.py`` ``SetCriterion`` and
``matcher.py``), for the final and every auxiliary decoder layer, each with its own Hungarian matching:

* matching cost ``2 C_cls + 5 C_L1 + 2 C_GIoU`` (DAB-DETR ``set_cost_class 2``, ``set_cost_bbox 5``,
  ``set_cost_giou 2``), ``C_cls`` the focal-loss cost ``a (1-p)^g (-log p) - (1-a) p^g (-log(1-p))`` at the GT
  attribute (``a = 0.25``, ``g = 2``), ``C_L1`` the L1 distance of the normalised ``(cx, cy, w, h)``, ``C_GIoU``
  the negative generalised IoU (``torchvision.ops.generalized_box_iou``); ``scipy linear_sum_assignment``;
* ``loss_te_cls``: sigmoid focal loss over the 13 attributes of every query (one-hot target at the matched
  queries, zeros elsewhere), summed and divided by the number of GT boxes (DAB-DETR ``loss_labels``), weight 1
  (DAB-DETR ``cls_loss_coef 1`` with focal loss);
* ``loss_te_bbox``: L1 of the matched boxes / number of GT boxes, weight 5 (``bbox_loss_coef 5``);
* ``loss_te_giou``: ``1 - GIoU`` of the matched boxes / number of GT boxes, weight 2 (``giou_loss_coef 2``);
* with DN queries (DN-DETR ``compute_dn_loss``): the same three terms on every layer's DN queries against the
  boxes they were noised from (no matching), divided by the number of DN boxes, as ``loss_te_dn_*``.

L_lt, after TopoNet (OpenDriveLab/TopoNet ``toponet_head.py``, ``lcte`` as the lane-lane ``lclc`` term): the
sigmoid focal loss (``a = 0.25``, ``g = 2``) over **all** lane-query x TE-query pairs, target 1 exactly where the
matched GT lane is controlled by the matched GT TE (the lane criterion's matching for the lanes, the final TE
layer's matching for the TEs), 0 at every other pair including unmatched queries, averaged over the pairs; weight 5
(TopoNet's topology-loss weight, as ``loss_topology`` in :mod:`topomask.model.criterion`). It is applied to every
lane prediction (final and auxiliary, each with its own lane matching), against the final TE queries.

Auxiliary terms carry the suffix ``_<layer>``.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn
from torchvision.ops import box_convert, generalized_box_iou

from topomask.model.assignment import hungarian
from topomask.model.criterion import sigmoid_focal_loss
from topomask.model.te.targets import TeTargets

FOCAL_ALPHA, FOCAL_GAMMA = 0.25, 2.0


def _xyxy(boxes: Tensor) -> Tensor:
    """Normalised ``(..., 4)`` ``(cx, cy, w, h)`` -> ``(x1, y1, x2, y2)``, as GIoU takes them."""
    return box_convert(boxes, "cxcywh", "xyxy")


@dataclass(frozen=True)
class TeLossWeights:
    """λ of the TE terms: DAB-DETR's ``cls 1``, ``l1 5``, ``giou 2``; ``lcte 5`` (TopoNet)."""

    cls: float = 1.0
    l1: float = 5.0
    giou: float = 2.0
    lcte: float = 5.0


class TeMatcher(nn.Module):
    """DAB-DETR's Hungarian matcher (focal class cost)."""

    def __init__(self, cost_class: float = 2.0, cost_bbox: float = 5.0, cost_giou: float = 2.0) -> None:
        super().__init__()
        if min(cost_class, cost_bbox, cost_giou) < 0:
            raise ValueError("te.matcher costs must be >= 0")
        self.cost_class, self.cost_bbox, self.cost_giou = cost_class, cost_bbox, cost_giou

    @torch.no_grad()
    def forward(self, logits: Tensor, boxes: Tensor, targets: list[TeTargets]) -> list[tuple[Tensor, Tensor]]:
        """``logits (B, Q, 13)``, ``boxes (B, Q, 4)`` -> per image ``(query_idx, target_idx)`` int64 on the logits'
        device (:func:`topomask.model.assignment.hungarian`: one copy each way per matching)."""
        costs = []
        for b, target in enumerate(targets):
            if len(target) == 0:
                costs.append(logits.new_zeros((logits.shape[1], 0), dtype=torch.float32))
                continue
            prob = logits[b].float().sigmoid()
            labels = target.labels.to(prob.device)
            neg = (1 - FOCAL_ALPHA) * prob ** FOCAL_GAMMA * -(1 - prob + 1e-8).log()
            pos = FOCAL_ALPHA * (1 - prob) ** FOCAL_GAMMA * -(prob + 1e-8).log()
            tgt_boxes = target.boxes.to(prob.device).float()
            cost = (self.cost_class * (pos[:, labels] - neg[:, labels])
                    + self.cost_bbox * torch.cdist(boxes[b].float(), tgt_boxes, p=1)
                    - self.cost_giou * generalized_box_iou(_xyxy(boxes[b].float()), _xyxy(tgt_boxes)))
            costs.append(cost)
        return hungarian(costs, logits.device)


def _box_terms(pred: Tensor, target: Tensor, count: float, weights: TeLossWeights) -> tuple[Tensor, Tensor]:
    """Weighted L1 and GIoU sums of matched ``(N, 4)`` boxes over ``count``."""
    if pred.shape[0] == 0:
        zero = pred.sum() * 0.0
        return zero, zero
    l1 = (pred - target).abs().sum() / count
    giou = (1 - torch.diag(generalized_box_iou(_xyxy(pred), _xyxy(target)))).sum() / count
    return weights.l1 * l1, weights.giou * giou


class TeCriterion(nn.Module):
    """L_t and L_lt (see the module docstring).

    Args:
        matcher: the TE Hungarian matcher. weights: λ of the terms.
    """

    def __init__(self, matcher: TeMatcher | None = None, weights: TeLossWeights | None = None) -> None:
        super().__init__()
        self.matcher = matcher or TeMatcher()
        self.weights = weights or TeLossWeights()

    def _detection(self, out: dict, targets: list[TeTargets], indices: list[tuple[Tensor, Tensor]],
                   count: float) -> dict[str, Tensor]:
        logits, boxes = out["pred_logits"].float(), out["pred_boxes"].float()
        device = logits.device
        onehot = torch.zeros_like(logits)
        pred_boxes, tgt_boxes = [], []
        for b, ((src, tgt), target) in enumerate(zip(indices, targets)):
            src, tgt = src.to(device), tgt.to(device)
            onehot[b, src, target.labels.to(device)[tgt]] = 1.0
            pred_boxes.append(boxes[b, src])
            tgt_boxes.append(target.boxes.to(device)[tgt])
        cls = sigmoid_focal_loss(logits, onehot, FOCAL_ALPHA, FOCAL_GAMMA).sum() / count
        l1, giou = _box_terms(torch.cat(pred_boxes), torch.cat(tgt_boxes), count, self.weights)
        return {"loss_te_cls": self.weights.cls * cls, "loss_te_bbox": l1, "loss_te_giou": giou}

    def _denoising(self, dn: dict) -> dict[str, Tensor]:
        valid = dn["valid"]
        count = max(float(valid.sum()), 1.0)
        logits, boxes = dn["pred_logits"].float(), dn["pred_boxes"].float()
        onehot = torch.zeros_like(logits)
        onehot[valid] = nn.functional.one_hot(dn["target_labels"][valid], logits.shape[-1]).float()
        focal = sigmoid_focal_loss(logits, onehot, FOCAL_ALPHA, FOCAL_GAMMA) * valid[..., None]
        l1, giou = _box_terms(boxes[valid], dn["target_boxes"][valid].float(), count, self.weights)
        return {"loss_te_dn_cls": self.weights.cls * focal.sum() / count, "loss_te_dn_bbox": l1,
                "loss_te_dn_giou": giou}

    @staticmethod
    def lcte_targets(num_lane_queries: int, num_te_queries: int, lcte: Tensor, lane_match: tuple[Tensor, Tensor],
                     te_match: tuple[Tensor, Tensor]) -> Tensor:
        """All-pairs lane-TE target of one image (mirrors :meth:`SetCriterion.topology_targets`).

        Args:
            lcte: ``(L, T)`` GT lane x TE matrix (lanes in the lane targets' order).
            lane_match, te_match: ``(query, gt)`` index pairs of the lane and the TE matching.

        Returns:
            ``(Q_l, Q_t)`` float: ``lcte[lane_gt[a], te_gt[b]]`` at ``(lane_query[a], te_query[b])``, 0 elsewhere.
        """
        (lane_src, lane_tgt), (te_src, te_tgt) = lane_match, te_match
        target = torch.zeros(num_lane_queries, num_te_queries, device=lcte.device)
        target[lane_src[:, None], te_src[None, :]] = lcte[lane_tgt][:, te_tgt].float()
        return target

    def lcte_loss(self, pred_lcte: Tensor, targets: list[TeTargets], lane_indices: list[tuple[Tensor, Tensor]],
                  te_indices: list[tuple[Tensor, Tensor]]) -> Tensor:
        """``λ_lcte * mean_{b,i,j} focal(pred_lcte[b, i, j], target[b, i, j])`` over ``pred_lcte (B, Q_l, Q_t)``."""
        device = pred_lcte.device
        q_lane, q_te = pred_lcte.shape[1:]
        target = torch.stack([
            self.lcte_targets(q_lane, q_te, t.lcte.to(device), (ls.to(device), lt.to(device)),
                              (ts.to(device), tt.to(device)))
            for t, (ls, lt), (ts, tt) in zip(targets, lane_indices, te_indices)])
        return self.weights.lcte * sigmoid_focal_loss(pred_lcte.float(), target, FOCAL_ALPHA, FOCAL_GAMMA).mean()

    def forward(self, outputs: dict, targets: list[TeTargets],
                lane_indices: list[list[tuple[Tensor, Tensor]]]) -> dict[str, Tensor]:
        """All weighted TE terms (no sum).

        Args:
            outputs: :class:`topomask.model.te.branch.TeBranch` output: the detector's dict plus ``pred_lcte``
                (one ``(B, Q_l, Q_t)`` per lane prediction, final first, then the lane ``aux_outputs`` in order).
            targets: one :class:`TeTargets` per image.
            lane_indices: the lane matching of the same lane predictions, in the same order.
        """
        count = max(float(sum(len(t) for t in targets)), 1.0)
        te_indices = self.matcher(outputs["pred_logits"], outputs["pred_boxes"], targets)
        losses = self._detection(outputs, targets, te_indices, count)
        for i, aux in enumerate(outputs["aux_outputs"]):
            aux_indices = self.matcher(aux["pred_logits"], aux["pred_boxes"], targets)
            losses.update({f"{k}_{i}": v for k, v in self._detection(aux, targets, aux_indices, count).items()})
        if "dn" in outputs:
            losses.update(self._denoising(outputs["dn"]))
            for i, aux in enumerate(outputs["dn"]["aux_outputs"]):
                aux = {**outputs["dn"], **aux}
                losses.update({f"{k}_{i}": v for k, v in self._denoising(aux).items()})
        if len(outputs["pred_lcte"]) != len(lane_indices):
            raise ValueError(f"TeCriterion: {len(outputs['pred_lcte'])} lane-TE predictions but "
                             f"{len(lane_indices)} lane matchings")
        for i, (pred, indices) in enumerate(zip(outputs["pred_lcte"], lane_indices)):
            losses["loss_lcte" if i == 0 else f"loss_lcte_{i - 1}"] = self.lcte_loss(pred, targets, indices,
                                                                                     te_indices)
        return losses
