"""grid_sample deformable attention, Bezier deformable attention and Mask2Former masked attention."""

from __future__ import annotations

import torch

from topomask.model.attention import (
    BezierDeformableAttention,
    MaskedCrossAttention,
    MultiScaleDeformableAttention,
    attention_mask_from_logits,
    bezier_to_sampling_points,
    deformable_sample,
)


def test_deformable_sample_reads_cell_centres_and_interpolates() -> None:
    h, w = 4, 6
    rows, cols = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32),
                                indexing="ij")
    value = torch.stack([rows, cols])[None, None]  # (B=1, M=1, D=2, H, W): channel 0 = row, 1 = column
    centres = torch.tensor([[1.0, 2.0], [3.0, 0.0], [1.5, 2.5]])  # (r, c), the last between four cells
    uv = torch.stack([(centres[:, 1] + 0.5) / w, (centres[:, 0] + 0.5) / h], -1)
    locations = uv[None, :, None, None, None, :]  # (1, 3, M, L, P, 2)
    weights = torch.ones(1, 3, 1, 1, 1)
    out = deformable_sample([value], locations, weights)
    torch.testing.assert_close(out[0], centres)


def test_deformable_attention_weights_sum_over_points_and_levels() -> None:
    torch.manual_seed(0)
    attn = MultiScaleDeformableAttention(d_model=8, n_levels=2, n_heads=2, n_points=3)
    values = [torch.ones(1, 8, 6, 4), torch.ones(1, 8, 3, 2)]
    ref = torch.full((1, 5, 2, 2), 0.5)
    query = torch.randn(1, 5, 8)
    with torch.no_grad():
        attn.sampling_offsets.bias.zero_()  # all points at the reference: constant maps read back exactly
        out = attn(query, ref, values)
        expected = attn.output_proj(attn.value_proj(torch.ones(1, 1, 8))).expand(1, 5, 8)
    torch.testing.assert_close(out, expected)


def test_bezier_sampling_points_follow_the_grid_convention() -> None:
    # x̂ = 1 is the forward edge (row 0 side, v = 0); ŷ = 1 is the left edge (column 0 side, u = 0).
    cps = torch.tensor([[1.0, 1.0, 0.3], [0.0, 0.0, 0.3], [0.75, 0.5, 0.0]])
    torch.testing.assert_close(bezier_to_sampling_points(cps), torch.tensor([[0.0, 0.0], [1.0, 1.0], [0.5, 0.25]]))


def test_bda_reads_only_around_the_control_points() -> None:
    torch.manual_seed(0)
    bda = BezierDeformableAttention(d_model=8, n_control_points=4, n_points=2)
    h, w = 40, 20
    value = torch.randn(1, 8, h, w)
    cps = torch.tensor([[[0.8, 0.5, 0.5], [0.7, 0.5, 0.5], [0.6, 0.5, 0.5], [0.5, 0.5, 0.5]]])[None]  # (1,1,4,3)
    query = torch.randn(1, 1, 8)
    base = bda(query, cps, value)
    far = value.clone()
    far[:, :, 30:, :] += 10.0  # rows >= 30 are x̂ < 0.25, far from every control point (rows 7..20)
    torch.testing.assert_close(bda(query, cps, far), base)
    near = value.clone()
    near[:, :, 8, 10] += 10.0  # next to control point x̂ = 0.8 (row 7.5, column 9.5)
    assert not torch.allclose(bda(query, cps, near), base)


def test_attention_mask_threshold_and_fully_masked_rows() -> None:
    logits = torch.full((1, 2, 4, 4), -5.0)
    logits[0, 0, :2, :2] = 5.0  # query 0: foreground in the top-left quarter; query 1: nothing
    blocked = attention_mask_from_logits(logits, (2, 2), num_heads=3)
    assert blocked.shape == (3, 2, 4)
    assert blocked[:, 0].tolist() == [[False, True, True, True]] * 3
    assert not blocked[:, 1].any()  # fully masked row is unmasked


def test_masked_attention_ignores_blocked_keys() -> None:
    torch.manual_seed(0)
    attn = MaskedCrossAttention(8, 2).eval()
    query, key, value = torch.randn(1, 2, 8), torch.randn(1, 5, 8), torch.randn(1, 5, 8)
    blocked = torch.zeros(2, 2, 5, dtype=torch.bool)
    blocked[:, 0, 2:] = True
    base = attn(query, key, value, blocked)
    value2, key2 = value.clone(), key.clone()
    value2[:, 2:] += 3.0
    key2[:, 2:] -= 1.0
    out = attn(query, key2, value2, blocked)
    torch.testing.assert_close(out[:, 0], base[:, 0])
    assert not torch.allclose(out[:, 1], base[:, 1])


def test_level_normalisers_are_made_once_and_survive_inference_mode() -> None:
    """The ``(W_l, H_l)`` normaliser is made once per shapes / dtype / device for every layer (no host-to-device
    copy per call), and one made under inference mode (a validation first) never reaches a backward."""
    first, second = MultiScaleDeformableAttention(32, 2, 4, 2), MultiScaleDeformableAttention(32, 2, 4, 2)
    values = [torch.randn(1, 32, 9, 7), torch.randn(1, 32, 5, 4)]
    query, reference = torch.randn(1, 5, 32), torch.rand(1, 5, 2, 2)
    with torch.inference_mode():
        first(query, reference, values)
    query.requires_grad_(True)
    second(query, reference, values).sum().backward()
    assert query.grad is not None and torch.isfinite(query.grad).all()
    made = first._normaliser(values, torch.float32, query.device)
    assert made is second._normaliser(values, torch.float32, query.device)
    assert made.tolist() == [[7.0, 9.0], [4.0, 5.0]]
