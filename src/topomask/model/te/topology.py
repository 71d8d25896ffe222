"""Lane-TE topology head (TopoNet's relationship head on lane x traffic-element queries).

As :class:`topomask.model.topology.LaneTopologyHead` (TopoNet ``SingleLayerRelationshipHead``): a 3-layer MLP
projects each set of query features (the lane decoder's normalised queries, the TE decoder's final normalised
queries) into a shared ``proj_dim`` space, every (lane, TE) pair is concatenated and a 3-layer MLP scores it:
``pred_lcte[b, i, j]`` is the logit that lane query ``i`` is controlled by TE query ``j``.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from topomask.model.heads import MLP


class LaneTeTopologyHead(nn.Module):
    """Args:
        lane_dim: lane query channels. te_dim: TE query channels. proj_dim: shared projection (TopoNet: 128).
    """

    def __init__(self, lane_dim: int, te_dim: int, proj_dim: int = 128) -> None:
        super().__init__()
        self.lane_proj = MLP(lane_dim, lane_dim, proj_dim, 3)
        self.te_proj = MLP(te_dim, te_dim, proj_dim, 3)
        self.classifier = MLP(2 * proj_dim, 2 * proj_dim, 1, 3)

    def forward(self, lane_queries: Tensor, te_queries: Tensor) -> Tensor:
        """``lane_queries (B, Q_l, C_l)``, ``te_queries (B, Q_t, C_t)`` -> ``(B, Q_l, Q_t)`` logits."""
        lanes, tes = self.lane_proj(lane_queries), self.te_proj(te_queries)
        q_l, q_t = lanes.shape[1], tes.shape[1]
        pairs = torch.cat([lanes[:, :, None].expand(-1, -1, q_t, -1), tes[:, None].expand(-1, q_l, -1, -1)], dim=-1)
        return self.classifier(pairs).squeeze(-1)
