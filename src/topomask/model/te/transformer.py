"""DAB-DETR's transformer (Liu et al., ICLR 2022; IDEA-Research/DAB-DETR ``models/DAB_DETR/transformer.py``).

* Encoder: DETR post-norm layers, self-attention with the 2D sine positional encoding added to queries and keys.
* Decoder: queries are content vectors plus 4-d anchor boxes ``(cx, cy, w, h)`` (normalised, sigmoid space).
  Per layer: the anchor's sine embedding (``gen_sineembed_for_position``, 128 frequencies per coordinate at
  ``d = 256``) gives the positional query through ``ref_point_head`` (MLP ``2d -> d -> d``); self-attention adds
  it to content queries and keys (separate content / position projections); cross-attention is DAB-DETR's
  conditional attention: per head, the content part is concatenated with the positional part, the query's
  ``(x, y)`` sine embedding scaled by ``query_scale(content)`` (Conditional DETR) and modulated by the
  predicted ``(w, h)`` ratio (``ref_anchor_head``, "modulated HW attention"); keys concatenate content and the
  memory's sine encoding. The first layer also adds the positional query to the content query and key
  (``keep_query_pos=False``). After each layer the shared box head predicts a delta that refines the anchor in
  inverse-sigmoid space (iterative box refinement); the next layer sees the detached refined anchor.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from topomask.model.heads import MLP
from topomask.model.te.boxes import inverse_sigmoid


def anchor_sine_embedding(anchors: Tensor, d_model: int) -> Tensor:
    """DAB-DETR ``gen_sineembed_for_position``: ``(B, Q, 4)`` anchors -> ``(B, Q, 2 * d_model)`` ordered
    ``(y, x, w, h)``, ``d_model / 2`` channels each, temperature 10000, scale ``2 pi``."""
    feats = d_model // 2
    dim_t = torch.arange(feats, dtype=torch.float32, device=anchors.device)
    dim_t = 10000.0 ** (2 * torch.div(dim_t, 2, rounding_mode="floor") / feats)
    parts = []
    for i in (1, 0, 2, 3):
        pos = anchors[..., i, None].float() * 2 * math.pi / dim_t
        parts.append(torch.stack([pos[..., 0::2].sin(), pos[..., 1::2].cos()], dim=-1).flatten(-2))
    return torch.cat(parts, dim=-1).to(anchors.dtype)


def attend(q: Tensor, k: Tensor, v: Tensor, heads: int, blocked: Tensor | None = None) -> Tensor:
    """Multi-head scaled dot-product attention on already projected ``q (B, Q, Dq)``, ``k (B, K, Dq)``,
    ``v (B, K, Dv)``; ``blocked (Q, K)`` bool, True = not attended. Returns ``(B, Q, Dv)``."""
    b, nq, _ = q.shape
    nk = k.shape[1]
    qh = q.view(b, nq, heads, -1).transpose(1, 2)
    kh = k.view(b, nk, heads, -1).transpose(1, 2)
    vh = v.view(b, nk, heads, -1).transpose(1, 2)
    mask = None if blocked is None else ~blocked
    return F.scaled_dot_product_attention(qh, kh, vh, attn_mask=mask).transpose(1, 2).reshape(b, nq, -1)


def _per_head_cat(a: Tensor, b: Tensor, heads: int) -> Tensor:
    """Concatenate ``a`` and ``b`` ``(B, N, D)`` head by head -> ``(B, N, 2 D)`` (DAB-DETR's cross-attention)."""
    n, d = a.shape[:2], a.shape[-1]
    return torch.cat([a.view(*n, heads, d // heads), b.view(*n, heads, d // heads)], dim=-1).flatten(-2)


class EncoderLayer(nn.Module):
    """DETR encoder layer (post-norm): self-attention with positions on q / k, FFN."""

    def __init__(self, d_model: int, n_heads: int, ffn_dim: int, dropout: float = 0.0) -> None:
        super().__init__()
        self.self_attn = nn.MultiheadAttention(d_model, n_heads, dropout=dropout, batch_first=True)
        self.norm1, self.norm2 = nn.LayerNorm(d_model), nn.LayerNorm(d_model)
        self.ffn = nn.Sequential(nn.Linear(d_model, ffn_dim), nn.ReLU(inplace=True), nn.Dropout(dropout),
                                 nn.Linear(ffn_dim, d_model))
        self.dropout = nn.Dropout(dropout)

    def forward(self, src: Tensor, pos: Tensor) -> Tensor:
        """``src``, ``pos``: ``(B, HW, C)`` -> ``(B, HW, C)``."""
        q = src + pos
        src = self.norm1(src + self.dropout(self.self_attn(q, q, src, need_weights=False)[0]))
        return self.norm2(src + self.dropout(self.ffn(src)))


class DabDecoderLayer(nn.Module):
    """DAB-DETR decoder layer (``TransformerDecoderLayer`` with separate content / position projections)."""

    def __init__(self, d_model: int, n_heads: int, ffn_dim: int, first: bool, dropout: float = 0.0) -> None:
        super().__init__()
        self.n_heads, self.first = n_heads, first
        linear = lambda: nn.Linear(d_model, d_model)  # noqa: E731
        self.sa_qcontent, self.sa_qpos, self.sa_kcontent, self.sa_kpos, self.sa_v = (linear() for _ in range(5))
        self.sa_out = linear()
        self.ca_qcontent, self.ca_kcontent, self.ca_kpos, self.ca_v = (linear() for _ in range(4))
        self.ca_qpos_sine = linear()
        self.ca_qpos = linear() if first else None
        self.ca_out = linear()
        self.norm1, self.norm2, self.norm3 = nn.LayerNorm(d_model), nn.LayerNorm(d_model), nn.LayerNorm(d_model)
        self.ffn = nn.Sequential(nn.Linear(d_model, ffn_dim), nn.ReLU(inplace=True), nn.Dropout(dropout),
                                 nn.Linear(ffn_dim, d_model))
        self.dropout = nn.Dropout(dropout)

    def forward(self, tgt: Tensor, memory: Tensor, memory_pos: Tensor, query_pos: Tensor, query_sine_xy: Tensor,
                blocked: Tensor | None) -> Tensor:
        """Args:
            tgt: ``(B, Q, C)`` content queries; memory, memory_pos: ``(B, HW, C)`` encoder output and positions.
            query_pos: ``(B, Q, C)`` positional queries; query_sine_xy: ``(B, Q, C)`` scaled ``(y, x)`` embedding.
            blocked: ``(Q, Q)`` self-attention mask (True = not attended; DN groups) or ``None``.
        """
        q = self.sa_qcontent(tgt) + self.sa_qpos(query_pos)
        k = self.sa_kcontent(tgt) + self.sa_kpos(query_pos)
        tgt = self.norm1(tgt + self.dropout(self.sa_out(attend(q, k, self.sa_v(tgt), self.n_heads, blocked))))
        q_content, k_content = self.ca_qcontent(tgt), self.ca_kcontent(memory)
        k_pos = self.ca_kpos(memory_pos)
        if self.ca_qpos is not None:
            q_content = q_content + self.ca_qpos(query_pos)
            k_content = k_content + k_pos
        q = _per_head_cat(q_content, self.ca_qpos_sine(query_sine_xy), self.n_heads)
        k = _per_head_cat(k_content, k_pos, self.n_heads)
        tgt = self.norm2(tgt + self.dropout(self.ca_out(attend(q, k, self.ca_v(memory), self.n_heads))))
        return self.norm3(tgt + self.dropout(self.ffn(tgt)))


class DabDecoder(nn.Module):
    """DAB-DETR decoder with iterative anchor refinement and a shared box head (``bbox_embed``).

    Args:
        d_model, n_heads, ffn_dim, num_layers: sizes (DAB-DETR: 256, 8, 2048, 6).
        box_head: the shared ``MLP(d, d, 4, 3)`` box-delta head (DAB-DETR shares it over layers by default).
    """

    def __init__(self, d_model: int, n_heads: int, ffn_dim: int, num_layers: int, box_head: nn.Module,
                 dropout: float = 0.0) -> None:
        super().__init__()
        self.d_model = d_model
        self.layers = nn.ModuleList(DabDecoderLayer(d_model, n_heads, ffn_dim, i == 0, dropout)
                                    for i in range(num_layers))
        self.ref_point_head = MLP(2 * d_model, d_model, d_model, 2)
        self.query_scale = MLP(d_model, d_model, d_model, 2)
        self.ref_anchor_head = MLP(d_model, d_model, 2, 2)
        self.norm = nn.LayerNorm(d_model)
        self.box_head = box_head

    def forward(self, tgt: Tensor, anchors: Tensor, memory: Tensor, memory_pos: Tensor,
                blocked: Tensor | None) -> tuple[list[Tensor], list[Tensor]]:
        """Args:
            tgt: ``(B, Q, C)`` initial content queries; anchors: ``(B, Q, 4)`` initial anchors (sigmoid space).
            memory, memory_pos: ``(B, HW, C)``; blocked: ``(Q, Q)`` self-attention mask or ``None``.

        Returns:
            per layer the normalised queries ``(B, Q, C)`` and the refined boxes ``(B, Q, 4)`` (normalised cxcywh).
        """
        d = self.d_model
        hidden, boxes = [], []
        for i, layer in enumerate(self.layers):
            sine = anchor_sine_embedding(anchors, d)
            query_pos = self.ref_point_head(sine)
            scale = 1.0 if i == 0 else self.query_scale(tgt)
            sine_xy = sine[..., :d] * scale
            ref_wh = self.ref_anchor_head(tgt).sigmoid()
            sine_xy = torch.cat([sine_xy[..., : d // 2] * (ref_wh[..., 1] / anchors[..., 3])[..., None],
                                 sine_xy[..., d // 2:] * (ref_wh[..., 0] / anchors[..., 2])[..., None]], dim=-1)
            tgt = layer(tgt, memory, memory_pos, query_pos, sine_xy, blocked)
            out = self.norm(tgt)
            refined = (self.box_head(out) + inverse_sigmoid(anchors)).sigmoid()
            hidden.append(out)
            boxes.append(refined)
            anchors = refined.detach()
        return hidden, boxes
