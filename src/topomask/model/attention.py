"""Attention operators of the TopoMaskV3 pixel decoder and transformer decoder, in plain PyTorch.

* :func:`deformable_sample` / :class:`MultiScaleDeformableAttention`: Deformable-DETR multi-scale
  deformable attention written with ``torch.nn.functional.grid_sample`` (no custom CUDA op), so it
  runs on CPU and on any GPU. Reference points may be shared by all heads (Deformable DETR) or
  given per head (Bezier deformable attention).
* :class:`BezierDeformableAttention`: TopoBDA's Bezier deformable attention (supplementary
  "Masked and Bezier Deformable Attention"): one attention head per Bezier control point ``c_n``,
  sampling ``K`` points at ``c_n + Δp_{n,k}`` with weights ``A_{n,k}`` and a per-head value
  projection ``W_n``.
* :class:`MaskedCrossAttention` and :func:`attention_mask_from_logits`: Mask2Former masked
  attention; the mask is the previous prediction thresholded at 0.5, fully masked rows unmasked.

Sampling coordinates are normalised to ``[0, 1]`` over the feature map with ``align_corners=False``
semantics: ``(u, v) = ((c + 0.5) / W, (r + 0.5) / H)`` for continuous grid coords ``(r, c)``, where
``u`` indexes columns (BEV y) and ``v`` rows (BEV x). Every scale of the BEV pyramid covers the same
metric extent, so one normalised point addresses the same place on every scale.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def deformable_sample(
    values: list[Tensor],
    sampling_locations: Tensor,
    attention_weights: Tensor,
) -> Tensor:
    """Weighted bilinear sampling of multi-scale value maps (the core of deformable attention).

    Args:
        values: one tensor per level, ``(B, M, D, H_l, W_l)`` (``M`` heads of ``D`` channels).
        sampling_locations: ``(B, Nq, M, L, P, 2)`` normalised ``(u, v)`` in ``[0, 1]``; points
            outside the map read zeros.
        attention_weights: ``(B, Nq, M, L, P)``, normalised over ``(L, P)`` by the caller.

    Returns:
        ``(B, Nq, M * D)`` aggregated values.

    Each level's samples are weighted and summed as soon as they are drawn (no ``(B*M, D, Nq, L, P)``
    stack of all levels, whose copy and broadcast product dominated the pixel decoder on CPU).
    """
    grids = 2.0 * sampling_locations - 1.0
    batch, num_queries, heads, _, points, _ = grids.shape
    out = None
    for level, value in enumerate(values):
        _, _, dim, height, width = value.shape
        value = value.reshape(batch * heads, dim, height, width)
        grid = grids[:, :, :, level].transpose(1, 2).reshape(batch * heads, num_queries, points, 2)
        sampled = F.grid_sample(value, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
        weights = attention_weights[:, :, :, level].transpose(1, 2).reshape(batch * heads, 1, num_queries, points)
        term = (sampled * weights).sum(dim=-1)  # (B*M, D, Nq)
        out = term if out is None else out + term
    return out.reshape(batch, heads * out.shape[1], num_queries).transpose(1, 2)


_NORMALISERS: dict[tuple, Tensor] = {}
"""The level-size normalisers of :meth:`MultiScaleDeformableAttention._normaliser` (a few floats each), shared by
every layer and instance of this process."""


class MultiScaleDeformableAttention(nn.Module):
    """Deformable-DETR multi-scale deformable attention (grid_sample implementation).

    Args:
        d_model: channels of queries and values.
        n_levels: number of feature levels attended.
        n_heads: attention heads; ``d_model`` must be divisible by it.
        n_points: sampling points per head and level.
    """

    def __init__(self, d_model: int, n_levels: int, n_heads: int, n_points: int) -> None:
        super().__init__()
        if d_model % n_heads != 0:
            raise ValueError(f"d_model={d_model} must be divisible by n_heads={n_heads}")
        self.d_model, self.n_levels, self.n_heads, self.n_points = d_model, n_levels, n_heads, n_points
        self.sampling_offsets = nn.Linear(d_model, n_heads * n_levels * n_points * 2)
        self.attention_weights = nn.Linear(d_model, n_heads * n_levels * n_points)
        self.value_proj = nn.Linear(d_model, d_model)
        self.output_proj = nn.Linear(d_model, d_model)
        self._reset_parameters()

    def _reset_parameters(self) -> None:
        """Deformable DETR initialisation: offsets start on a ring of directions, one per head."""
        nn.init.constant_(self.sampling_offsets.weight, 0.0)
        thetas = torch.arange(self.n_heads, dtype=torch.float32) * (2.0 * math.pi / self.n_heads)
        grid = torch.stack([thetas.cos(), thetas.sin()], -1)
        grid = grid / grid.abs().max(-1, keepdim=True)[0]
        grid = grid.view(self.n_heads, 1, 1, 2).repeat(1, self.n_levels, self.n_points, 1)
        for i in range(self.n_points):
            grid[:, :, i, :] *= i + 1
        with torch.no_grad():
            self.sampling_offsets.bias.copy_(grid.view(-1))
        nn.init.constant_(self.attention_weights.weight, 0.0)
        nn.init.constant_(self.attention_weights.bias, 0.0)
        nn.init.xavier_uniform_(self.value_proj.weight)
        nn.init.constant_(self.value_proj.bias, 0.0)
        nn.init.xavier_uniform_(self.output_proj.weight)
        nn.init.constant_(self.output_proj.bias, 0.0)

    def forward(
        self,
        query: Tensor,
        reference_points: Tensor,
        values: list[Tensor],
    ) -> Tensor:
        """Attend from ``query`` to ``values`` around ``reference_points``.

        Args:
            query: ``(B, Nq, C)`` (positional embedding already added).
            reference_points: ``(B, Nq, L, 2)`` shared by all heads, or ``(B, Nq, M, L, 2)`` per
                head; normalised ``(u, v)`` in ``[0, 1]``.
            values: ``L`` maps ``(B, C, H_l, W_l)``.

        Returns:
            ``(B, Nq, C)``.
        """
        if len(values) != self.n_levels:
            raise ValueError(f"expected {self.n_levels} value levels, got {len(values)}")
        batch, num_queries, _ = query.shape
        heads, levels, points = self.n_heads, self.n_levels, self.n_points
        head_dim = self.d_model // heads
        projected = []
        for value in values:
            _, _, height, width = value.shape
            v = self.value_proj(value.flatten(2).transpose(1, 2))  # (B, HW, C)
            projected.append(v.transpose(1, 2).reshape(batch, heads, head_dim, height, width))
        offsets = self.sampling_offsets(query).view(batch, num_queries, heads, levels, points, 2)
        weights = self.attention_weights(query).view(batch, num_queries, heads, levels * points)
        weights = weights.softmax(-1).view(batch, num_queries, heads, levels, points)
        normaliser = self._normaliser(values, query.dtype, query.device)
        if reference_points.dim() == 4:
            reference_points = reference_points[:, :, None]
        locations = reference_points[:, :, :, :, None, :] + offsets / normaliser[None, None, None, :, None, :]
        out = deformable_sample(projected, locations, weights)
        return self.output_proj(out)

    @staticmethod
    def _normaliser(values: list[Tensor], dtype: torch.dtype, device: torch.device) -> Tensor:
        """``(L, 2)`` ``(W_l, H_l)`` of ``values``, made once per level shapes, dtype, device and inference mode
        for every layer (:data:`_NORMALISERS`): built from host ints on each call, it was a blocking host-to-device
        copy per attention call on a GPU (16 in a paper-preset step)."""
        shapes = tuple((v.shape[-1], v.shape[-2]) for v in values)
        # one made under inference mode (Lightning's validation) cannot be saved for a later backward
        key = (shapes, dtype, device, torch.is_inference_mode_enabled())
        if key not in _NORMALISERS:
            _NORMALISERS[key] = torch.tensor(shapes, dtype=dtype, device=device)
        return _NORMALISERS[key]


def bezier_to_sampling_points(control_points: Tensor) -> Tensor:
    """Map normalised Bezier control points to normalised BEV sampling coordinates.

    ``topomask.raster`` normalises control points as ``x̂ = (x - x_min) / (x_max - x_min)``,
    ``ŷ = (y - y_min) / (y_max - y_min)`` (ego metres). With rows running from ``x_max`` and
    columns from ``y_max`` (``topomask.raster.grid``), the point lies at ``v = 1 - x̂`` (rows) and
    ``u = 1 - ŷ`` (columns), independent of the grid resolution.

    Args:
        control_points: ``(..., N, 3)`` normalised ``(x̂, ŷ, ẑ)``.

    Returns:
        ``(..., N, 2)`` normalised ``(u, v)``.
    """
    return torch.stack([1.0 - control_points[..., 1], 1.0 - control_points[..., 0]], dim=-1)


class BezierDeformableAttention(nn.Module):
    """TopoBDA Bezier deformable attention: one attention head per Bezier control point.

    ``BDA(q, V, C) = sum_n sum_k A_{n,k} W_n V(c_n + Δp_{n,k})``; head ``n`` samples ``n_points``
    locations around control point ``c_n`` of the previous layer's prediction (detached, as for
    Deformable DETR's iterative reference refinement), so there are exactly ``n_control_points`` heads
    of ``d_model / n_control_points`` channels each, whose value channels form ``W_n``. This follows the
    paper ("Each control point acts as an attention head") and TopoBDA (Methodology, "Towards Bezier
    Deformable Attention": SPDA's ``M`` heads on one reference point become one head per polyline
    point in MPDA, and in BDA "each control point c_n acts as a head").

    Args:
        d_model: channels; divisible by ``n_control_points``.
        n_control_points: Bezier control points = attention heads (4 in the paper).
        n_points: sampling points ``K`` per control point.
    """

    def __init__(self, d_model: int, n_control_points: int = 4, n_points: int = 4) -> None:
        super().__init__()
        if n_control_points < 1 or d_model % n_control_points != 0:
            raise ValueError(f"BezierDeformableAttention: d_model={d_model} must be divisible by "
                             f"n_control_points={n_control_points} (one head per control point)")
        self.n_control_points = n_control_points
        self.attn = MultiScaleDeformableAttention(d_model, 1, n_control_points, n_points)

    def forward(self, query: Tensor, control_points: Tensor, value: Tensor) -> Tensor:
        """Args:
            query: ``(B, Q, C)`` with positional embedding added.
            control_points: ``(B, Q, N, 3)`` normalised control points (detached by the caller).
            value: ``(B, C, H, W)`` one BEV scale.

        Returns:
            ``(B, Q, C)``.
        """
        if control_points.shape[-2] != self.n_control_points:
            raise ValueError(
                f"BezierDeformableAttention expects {self.n_control_points} control points, "
                f"got {control_points.shape[-2]}"
            )
        ref = bezier_to_sampling_points(control_points)[:, :, :, None, :]  # (B, Q, N heads, 1 level, 2)
        return self.attn(query, ref, [value])


def attention_mask_from_logits(mask_logits: Tensor, size: tuple[int, int], num_heads: int) -> Tensor:
    """Mask2Former attention mask from the previous layer's mask prediction.

    Args:
        mask_logits: ``(B, Q, H, W)`` mask logits at mask-feature resolution.
        size: ``(h, w)`` of the feature level attended next.
        num_heads: heads of the cross-attention.

    Returns:
        ``(B * num_heads, Q, h * w)`` bool, ``True`` where attention is **not** allowed
        (``sigmoid < 0.5``); rows that would be fully masked are left fully unmasked. Detached.
    """
    resized = F.interpolate(mask_logits.detach().float(), size=size, mode="bilinear", align_corners=False)
    blocked = resized.sigmoid().flatten(2) < 0.5
    blocked[blocked.all(dim=-1)] = False
    return blocked.repeat_interleave(num_heads, dim=0)


class MaskedCrossAttention(nn.Module):
    """Mask2Former masked cross-attention: ``softmax(M + QK^T) V`` over one BEV scale.

    Args:
        d_model: channels.
        n_heads: attention heads.
    """

    def __init__(self, d_model: int, n_heads: int) -> None:
        super().__init__()
        self.n_heads = n_heads
        self.attn = nn.MultiheadAttention(d_model, n_heads, batch_first=True)

    def forward(self, query: Tensor, key: Tensor, value: Tensor, blocked: Tensor | None) -> Tensor:
        """Args:
            query: ``(B, Q, C)`` with positional embedding added.
            key: ``(B, S, C)`` with positional embedding added; value: ``(B, S, C)``.
            blocked: ``(B * heads, Q, S)`` bool from :func:`attention_mask_from_logits`, or None.

        Returns:
            ``(B, Q, C)``.
        """
        return self.attn(query, key, value, attn_mask=blocked, need_weights=False)[0]
