"""Decoded heights stay within the proposals' heights (no extrapolation of the fitted height surface)."""

from __future__ import annotations

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from topomask.raster import BevGrid
from topomask.raster.decode import decode_masks
from topomask.raster.decode_options import DecodeOptions
from topomask.raster.decode_reference import decode_masks_reference
from topomask.raster.normalize import denormalize_height

GRID = BevGrid(x_min=-50.0, x_max=50.0, y_min=-26.0, y_max=26.0, resolution=1.0)


def noisy_query(seed: int, along_y: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One query: a 2-3 px wide band that drifts diagonally, random normalised heights over the grid."""
    gen = np.random.default_rng(seed)
    prob = np.zeros((1, GRID.height, GRID.width), np.float32)
    length = int(gen.integers(6, 40))
    start = int(gen.integers(5, 20))
    slope = gen.uniform(-0.4, 0.4)
    for k in range(length):
        major = start + k
        minor = int(np.clip(20 + slope * k + gen.normal(0, 1.0), 1, 48))
        r, c = (minor, major) if along_y else (major, minor)
        prob[0, r, c: c + 2] = 1.0
    heights = gen.uniform(0.3, 0.7, size=(1, GRID.height, GRID.width)).astype(np.float32)
    label = np.array([2 if along_y else 0])
    return prob, heights, label


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.booleans())
def test_decoded_heights_lie_within_the_proposals_heights(seed: int, along_y: bool) -> None:
    prob, heights, label = noisy_query(seed, along_y)
    on_mask = denormalize_height(heights[prob >= 0.95], GRID)
    lo, hi = on_mask.min() - 1e-4, on_mask.max() + 1e-4
    points, valid = decode_masks(prob, label, None, heights, GRID, variant="P4+arc", tau=0.95, proposal="multi")
    ref, ref_valid = decode_masks_reference(prob, label, None, heights, GRID, DecodeOptions(variant="P4+arc", tau=0.95))
    torch_points, torch_valid = decode_masks(torch.from_numpy(prob), torch.from_numpy(label), None,
                                             torch.from_numpy(heights), GRID, variant="P4+arc", tau=0.95,
                                             proposal="multi")
    # every decoder (compiled, per-query reference, torch) keeps the heights within the proposals' range; they
    # need not agree with each other on such noisy, ill-conditioned fits (the reference has no ridge term)
    for z, ok in ((points[0, :, 2], valid[0]), (ref[0, :, 2], ref_valid[0]), (torch_points[0, :, 2].numpy(),
                                                                                 bool(torch_valid[0]))):
        assert ok
        assert lo <= z.min() and z.max() <= hi
