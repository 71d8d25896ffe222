"""The five per-query prediction heads of TopoMaskV3 (§3.2, Fig. "TopoMaskV3 Decoder Architecture").

* class: quad-direction label, 4 classes + no-object (index 4), a linear layer (Mask2Former);
* mask: a 3-layer MLP query embedding dotted with the per-pixel features (Mask2Former);
* offset (2 channels, pixels ``(dr, dc)``) and height (1 channel, normalised): dense, per query,
  computed the same way as the mask, each with its own query MLP and the shared per-pixel features;
* Bezier: a 3-layer MLP to ``N x 3`` control points squashed by a sigmoid into the normalised
  ``[0, 1]`` box of ``topomask.raster`` (TopoMLP/TopoBDA regress normalised control points).

The heads are shared by every decoder layer (Mask2Former), which predicts after every layer.
"""

from __future__ import annotations

import itertools

import torch
from torch import Tensor, nn

NUM_DIRECTIONS = 4
"""Quad-direction classes (UP, DOWN, LEFT, RIGHT); the no-object class is index 4."""


class MLP(nn.Module):
    """A plain MLP with ReLU between layers (DETR's ``MLP``)."""

    def __init__(self, in_dim: int, hidden_dim: int, out_dim: int, num_layers: int) -> None:
        super().__init__()
        dims = [in_dim] + [hidden_dim] * (num_layers - 1) + [out_dim]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in itertools.pairwise(dims))

    def forward(self, x: Tensor) -> Tensor:
        for i, layer in enumerate(self.layers):
            x = layer(x)
            if i < len(self.layers) - 1:
                x = torch.relu(x)
        return x


class PredictionHeads(nn.Module):
    """Class, mask, offset, height and Bezier heads applied to normalised decoder queries.

    Args:
        hidden_dim: query channels.
        mask_dim: per-pixel feature channels.
        offset_head, height_head, bezier_head: switches of the optional heads.
        num_control_points: Bezier control points (4).
    """

    def __init__(self, hidden_dim: int, mask_dim: int, offset_head: bool = True, height_head: bool = True,
                 bezier_head: bool = False, num_control_points: int = 4) -> None:
        super().__init__()
        self.num_control_points = num_control_points
        self.class_embed = nn.Linear(hidden_dim, NUM_DIRECTIONS + 1)
        self.mask_embed = MLP(hidden_dim, hidden_dim, mask_dim, 3)
        self.offset_embed = MLP(hidden_dim, hidden_dim, 2 * mask_dim, 3) if offset_head else None
        self.height_embed = MLP(hidden_dim, hidden_dim, mask_dim, 3) if height_head else None
        self.bezier_embed = MLP(hidden_dim, hidden_dim, num_control_points * 3, 3) if bezier_head else None

    def forward(self, queries: Tensor, mask_features: Tensor) -> dict[str, Tensor]:
        """Predict every head's output for every query.

        Args:
            queries: ``(B, Q, C)`` decoder output after the decoder LayerNorm.
            mask_features: ``(B, D, H, W)`` per-pixel features at BEV scale 1.

        Returns:
            ``pred_logits (B, Q, 5)``, ``pred_masks (B, Q, H, W)`` (logits) and, when switched on,
            ``pred_offsets (B, Q, 2, H, W)`` (pixels), ``pred_heights (B, Q, H, W)`` (normalised),
            ``pred_beziers (B, Q, N, 3)`` (normalised, in ``[0, 1]``).
        """
        batch, num_queries, _ = queries.shape
        out = {
            "pred_logits": self.class_embed(queries),
            "pred_masks": torch.einsum("bqd,bdhw->bqhw", self.mask_embed(queries), mask_features),
        }
        if self.offset_embed is not None:
            embed = self.offset_embed(queries).view(batch, num_queries, 2, -1)
            out["pred_offsets"] = torch.einsum("bqkd,bdhw->bqkhw", embed, mask_features)
        if self.height_embed is not None:
            out["pred_heights"] = torch.einsum("bqd,bdhw->bqhw", self.height_embed(queries), mask_features)
        if self.bezier_embed is not None:
            out["pred_beziers"] = self.bezier_embed(queries).sigmoid().view(batch, num_queries,
                                                                              self.num_control_points, 3)
        return out
