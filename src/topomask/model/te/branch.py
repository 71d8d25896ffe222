"""The TE branch as one module: detector + lane-TE topology head + L_t / L_lt criterion.

The LightningModule holds it only when ``te.enabled`` (so a lane-only model has exactly its old parameters);
the loss enters the paper's total ``L_total = L_l + L_t + L_ll + L_lt`` as the weighted terms of
:class:`topomask.model.te.criterion.TeCriterion` added to the lane criterion's.
"""

from __future__ import annotations

from torch import Tensor, nn

from topomask.model.te.criterion import TeCriterion, TeLossWeights
from topomask.model.te.detector import TeDetector
from topomask.model.te.targets import TeTargets
from topomask.model.te.topology import LaneTeTopologyHead

__all__ = ["TeBranch", "TeLossWeights"]


class TeBranch(nn.Module):
    """Args:
        detector: the DAB-DETR detector. lane_dim: lane query channels. proj_dim: topology projection channels.
        criterion: L_t / L_lt. backbone_lr_mult: learning-rate multiplier of ``detector.backbone`` (relative to the
        detector's rate). lr_mult: the detector's learning rate relative to the lane model's base rate (1: the same;
        the lane-TE topology head stays at the base rate).
    """

    def __init__(self, detector: TeDetector, lane_dim: int, proj_dim: int = 128, criterion: TeCriterion | None = None,
                 backbone_lr_mult: float = 0.1, lr_mult: float = 1.0) -> None:
        super().__init__()
        self.detector = detector
        self.lcte_head = LaneTeTopologyHead(lane_dim, detector.hidden_dim, proj_dim)
        self.criterion = criterion or TeCriterion()
        self.backbone_lr_mult = backbone_lr_mult
        self.lr_mult = lr_mult

    def forward(self, images: Tensor, lane_queries: list[Tensor], targets: list[TeTargets] | None = None) -> dict:
        """Args:
            images: ``(B, 3, H, W)`` TE input. lane_queries: the lane decoder's normalised queries ``(B, Q_l, C)``,
                final prediction first, then its ``aux_outputs`` in order. targets: for the DN queries (training).

        Returns:
            the detector's outputs plus ``pred_lcte``: one ``(B, Q_l, Q_t)`` logit matrix per lane prediction.
        """
        out = self.detector(images, targets)
        out["pred_lcte"] = [self.lcte_head(q, out["queries"]) for q in lane_queries]
        return out
