"""Pixel decoder: a multi-scale deformable-attention encoder over the BEV pyramid.

Follows Mask2Former's ``MSDeformAttnPixelDecoder`` (input projection + GroupNorm, sine positional
encoding plus a learnt level embedding, post-norm encoder layers of deformable self-attention and an
FFN) with two TopoMaskV3 changes (supplementary "Architecture Hyperparameters"): the encoder runs
over the BEV scales 1, 1/2 and 1/4 (not image scales 1/8..1/32), and the per-pixel mask features
are a 1x1 projection of the encoded scale-1 map, so masks, offsets and heights are predicted on the
full BEV grid.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from topomask.model.attention import MultiScaleDeformableAttention


def sine_position_encoding(height: int, width: int, channels: int, device: torch.device | None = None,
                           dtype: torch.dtype = torch.float32) -> Tensor:
    """DETR's normalised 2D sine positional encoding.

    Args:
        height, width: map size in cells.
        channels: output channels (even); the first half encodes rows, the second columns.

    Returns:
        ``(channels, height, width)``.
    """
    if channels % 2 != 0:
        raise ValueError(f"positional encoding needs an even channel count, got {channels}")
    feats = channels // 2
    rows = (torch.arange(height, device=device, dtype=torch.float32) + 0.5) / height * 2 * math.pi
    cols = (torch.arange(width, device=device, dtype=torch.float32) + 0.5) / width * 2 * math.pi
    dim_t = torch.arange(feats, device=device, dtype=torch.float32)
    dim_t = 10000.0 ** (2 * torch.div(dim_t, 2, rounding_mode="floor") / feats)
    pos_r = rows[:, None] / dim_t  # (H, F)
    pos_c = cols[:, None] / dim_t  # (W, F)
    pos_r = torch.stack([pos_r[:, 0::2].sin(), pos_r[:, 1::2].cos()], dim=2).flatten(1)
    pos_c = torch.stack([pos_c[:, 0::2].sin(), pos_c[:, 1::2].cos()], dim=2).flatten(1)
    pos = torch.cat([pos_r[:, None, :].expand(height, width, feats), pos_c[None, :, :].expand(height, width, feats)],
                    dim=-1)
    return pos.permute(2, 0, 1).to(dtype)


def reference_grid(height: int, width: int, device: torch.device, dtype: torch.dtype) -> Tensor:
    """Normalised ``(u, v)`` cell centres of an ``height x width`` map, ``(height * width, 2)``, row-major."""
    v = (torch.arange(height, device=device, dtype=dtype) + 0.5) / height
    u = (torch.arange(width, device=device, dtype=dtype) + 0.5) / width
    vv, uu = torch.meshgrid(v, u, indexing="ij")
    return torch.stack([uu.reshape(-1), vv.reshape(-1)], dim=-1)


class DeformableEncoderLayer(nn.Module):
    """Post-norm encoder layer: multi-scale deformable self-attention, then an FFN."""

    def __init__(self, d_model: int, n_levels: int, n_heads: int, n_points: int, ffn_dim: int,
                 dropout: float = 0.0) -> None:
        super().__init__()
        self.self_attn = MultiScaleDeformableAttention(d_model, n_levels, n_heads, n_points)
        self.norm1 = nn.LayerNorm(d_model)
        self.ffn = nn.Sequential(nn.Linear(d_model, ffn_dim), nn.ReLU(inplace=True), nn.Dropout(dropout),
                                 nn.Linear(ffn_dim, d_model))
        self.dropout = nn.Dropout(dropout)
        self.norm2 = nn.LayerNorm(d_model)

    def forward(self, src: Tensor, pos: Tensor, reference_points: Tensor, shapes: list[tuple[int, int]]) -> Tensor:
        """Args:
            src: ``(B, S, C)`` flattened levels; pos: ``(B, S, C)``.
            reference_points: ``(B, S, L, 2)``; shapes: ``(H_l, W_l)`` per level.

        Returns:
            ``(B, S, C)``.
        """
        batch, _, channels = src.shape
        maps = [m.transpose(1, 2).reshape(batch, channels, h, w)
                for m, (h, w) in zip(src.split([h * w for h, w in shapes], dim=1), shapes)]
        src = self.norm1(src + self.dropout(self.self_attn(src + pos, reference_points, maps)))
        return self.norm2(src + self.dropout(self.ffn(src)))


class PixelDecoder(nn.Module):
    """Multi-scale deformable-attention encoder over BEV maps at scales 1, 1/2, 1/4.

    Args:
        in_channels: channels of each input BEV level, finest first (``C_BEV`` per scale).
        hidden_dim: transformer width (256 in the paper).
        mask_dim: channels of the per-pixel features (256).
        num_layers: encoder layers (6 in the paper).
        n_heads, n_points, ffn_dim: deformable attention heads, points per head and level, FFN width
            (Mask2Former: 8, 4, 1024).
    """

    def __init__(self, in_channels: list[int], hidden_dim: int = 256, mask_dim: int = 256, num_layers: int = 6,
                 n_heads: int = 8, n_points: int = 4, ffn_dim: int = 1024, dropout: float = 0.0) -> None:
        super().__init__()
        self.num_levels = len(in_channels)
        groups = math.gcd(32, hidden_dim)
        self.input_proj = nn.ModuleList(
            nn.Sequential(nn.Conv2d(c, hidden_dim, kernel_size=1), nn.GroupNorm(groups, hidden_dim))
            for c in in_channels
        )
        for proj in self.input_proj:
            nn.init.xavier_uniform_(proj[0].weight, gain=1)
            nn.init.constant_(proj[0].bias, 0)
        self.level_embed = nn.Parameter(torch.empty(self.num_levels, hidden_dim).normal_())
        self.layers = nn.ModuleList(
            DeformableEncoderLayer(hidden_dim, self.num_levels, n_heads, n_points, ffn_dim, dropout)
            for _ in range(num_layers)
        )
        self.mask_features = nn.Conv2d(hidden_dim, mask_dim, kernel_size=1)
        nn.init.kaiming_uniform_(self.mask_features.weight, a=1)
        nn.init.constant_(self.mask_features.bias, 0)

    def forward(self, bev_features: list[Tensor]) -> tuple[Tensor, list[Tensor]]:
        """Encode the BEV pyramid.

        Args:
            bev_features: ``[(B, C_l, H, W), (B, C_l, H/2, W/2), (B, C_l, H/4, W/4)]``, finest first.

        Returns:
            ``mask_features (B, mask_dim, H, W)`` and the encoded levels ``(B, hidden_dim, H_l, W_l)``
            ordered **coarsest first** (Mask2Former's order for the decoder's round robin).
        """
        if len(bev_features) != self.num_levels:
            raise ValueError(f"PixelDecoder expects {self.num_levels} BEV levels, got {len(bev_features)}")
        batch = bev_features[0].shape[0]
        srcs, poss, refs, shapes = [], [], [], []
        for level, feat in enumerate(bev_features):
            x = self.input_proj[level](feat)
            _, channels, h, w = x.shape
            pos = sine_position_encoding(h, w, channels, device=x.device, dtype=x.dtype)
            srcs.append(x.flatten(2).transpose(1, 2))
            pos = pos.flatten(1).transpose(0, 1) + self.level_embed[level].to(x.dtype)
            poss.append(pos[None].expand(batch, -1, -1))
            refs.append(reference_grid(h, w, x.device, x.dtype))
            shapes.append((h, w))
        src = torch.cat(srcs, dim=1)
        pos = torch.cat(poss, dim=1)
        reference_points = torch.cat(refs, dim=0)[None, :, None, :].expand(batch, -1, self.num_levels, -1)
        for layer in self.layers:
            src = layer(src, pos, reference_points, shapes)
        channels = src.shape[-1]
        maps = [m.transpose(1, 2).reshape(batch, channels, h, w)
                for m, (h, w) in zip(src.split([h * w for h, w in shapes], dim=1), shapes)]
        return self.mask_features(maps[0]), maps[::-1]
