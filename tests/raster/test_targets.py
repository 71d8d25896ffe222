"""Targets: labels, masks, analytic closest-point offsets / heights, band, Bezier fit."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from topomask.raster import BevGrid, QuadDirection, build_targets
from topomask.raster.bezier import bezier_sample, fit_bezier
from topomask.raster.direction import quad_direction_labels
from topomask.raster.normalize import denormalize_bezier, denormalize_height, normalize_bezier, normalize_height

SMALL = BevGrid(x_min=-12.0, x_max=12.0, y_min=-10.0, y_max=10.0, resolution=0.5)  # 48 x 40 cells


def grid_polyline(grid: BevGrid, rc: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Ego-frame (K, 3) polyline from grid pixels (K, 2) and heights in metres."""
    return np.concatenate([grid.grid_to_world(rc), z[:, None]], axis=1)


def brute_force_closest(rc_poly: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance (P,) from each point (P, 2) to the polyline (K, 2) and the segment parameter of the closest point."""
    a, b = rc_poly[:-1], rc_poly[1:]
    if len(rc_poly) == 1:
        a, b = rc_poly, rc_poly
    ab = b - a
    len2 = np.maximum((ab**2).sum(1), 1e-300)
    t = np.clip(((points[:, None] - a[None]) * ab[None]).sum(-1) / len2, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    d = np.linalg.norm(closest - points[:, None], axis=-1)
    return d.min(axis=1), d.argmin(axis=1)


# Vertices on a 1/16-pixel lattice inside the small grid (exact in binary floating point).
vertex = st.tuples(st.integers(16 * 3, 16 * 44), st.integers(16 * 3, 16 * 36))
polyline_rc = st.lists(vertex, min_size=2, max_size=7).map(lambda v: np.array(v, dtype=np.float64) / 16.0)
heights_m = st.lists(st.floats(-3.0, 3.0, allow_nan=False), min_size=7, max_size=7).map(np.array)


@settings(max_examples=40, deadline=None)
@given(polyline_rc, heights_m)
def test_offset_lands_on_continuous_polyline(rc: np.ndarray, z: np.ndarray) -> None:
    z = z[: len(rc)]
    t = build_targets([grid_polyline(SMALL, rc, z)], SMALL)
    ii, jj = np.nonzero(t.fg[0])
    pix = np.stack([ii, jj], 1).astype(np.float64)
    landed = pix + t.offsets[0][:, ii, jj].T.astype(np.float64)
    dist_landed, _ = brute_force_closest(rc, landed)
    assert dist_landed.max() < 1e-4  # pixel centre + offset is on the polyline
    dist_pix, _ = brute_force_closest(rc, pix)
    assert np.abs(np.linalg.norm(landed - pix, axis=1) - dist_pix).max() < 1e-4  # ... and it is the closest point
    # The band is exactly the pixels closer than 4 px (up to float noise at the border).
    all_pix = np.stack(np.meshgrid(np.arange(SMALL.height), np.arange(SMALL.width), indexing="ij"), -1).reshape(-1, 2)
    d_all, _ = brute_force_closest(rc, all_pix.astype(np.float64))
    clear = np.abs(d_all - 4.0) > 1e-6
    assert np.array_equal(t.fg[0].reshape(-1)[clear], (d_all < 4.0)[clear])
    assert not (t.masks[0] & ~t.fg[0]).any()  # the mask lies inside the band
    assert (t.offsets[0][:, ~t.fg[0]] == 0).all() and (t.heights[0][~t.fg[0]] == 0).all()


def test_height_target_is_height_of_closest_point() -> None:
    rc = np.array([[40.0, 5.0], [10.0, 30.0]])
    z = np.array([-2.0, 4.0])
    t = build_targets([grid_polyline(SMALL, rc, z)], SMALL)
    ii, jj = np.nonzero(t.fg[0])
    landed = np.stack([ii, jj], 1) + t.offsets[0][:, ii, jj].T
    frac = np.clip(((landed - rc[0]) @ (rc[1] - rc[0])) / np.sum((rc[1] - rc[0]) ** 2), 0, 1)
    expected = normalize_height(z[0] + frac * (z[1] - z[0]), SMALL)
    np.testing.assert_allclose(t.heights[0][ii, jj], expected, atol=1e-5)
    np.testing.assert_allclose(denormalize_height(normalize_height(z, SMALL), SMALL), z)


@settings(max_examples=40, deadline=None)
@given(polyline_rc)
def test_reversing_swaps_direction(rc: np.ndarray) -> None:
    poly = grid_polyline(SMALL, rc, np.zeros(len(rc)))
    forward, backward = quad_direction_labels([poly, poly[::-1].copy()])
    if np.array_equal(rc[0], rc[-1]):
        return  # a closed polyline has no start-to-end direction (documented: a tie is labelled UP)
    swap = {QuadDirection.UP: QuadDirection.DOWN, QuadDirection.DOWN: QuadDirection.UP,
            QuadDirection.LEFT: QuadDirection.RIGHT, QuadDirection.RIGHT: QuadDirection.LEFT}
    assert backward == swap[QuadDirection(forward)]


@settings(max_examples=30, deadline=None)
@given(polyline_rc.filter(lambda rc: rc[:, 0].max() < 40 and rc[:, 1].max() < 32),
       st.integers(0, 4), st.integers(0, 4))
def test_translation_by_whole_pixels_translates_targets(rc: np.ndarray, di: int, dj: int) -> None:
    z = np.linspace(-1.0, 2.0, len(rc))
    base = build_targets([grid_polyline(SMALL, rc, z)], SMALL)
    moved = build_targets([grid_polyline(SMALL, rc + np.array([di, dj]), z)], SMALL)
    h, w = SMALL.shape
    src, dst = (slice(0, h - di), slice(0, w - dj)), (slice(di, h), slice(dj, w))
    assert np.array_equal(moved.labels, base.labels)
    assert np.array_equal(moved.masks[0][dst], base.masks[0][src])
    assert np.array_equal(moved.fg[0][dst], base.fg[0][src])
    np.testing.assert_allclose(moved.offsets[0][(slice(None), *dst)], base.offsets[0][(slice(None), *src)], atol=1e-5)
    np.testing.assert_allclose(moved.heights[0][dst], base.heights[0][src], atol=1e-6)


def test_labels_of_hand_built_lanes() -> None:
    x = np.linspace(-20, 20, 11)
    straight_up = np.stack([x, 0.1 * x, 0 * x], 1)
    lateral_left = np.stack([0.2 * x, x, 0 * x], 1)
    # Two x-steps forward and two y-steps to the right: tied vote, start-to-end (2, -2.4) is mostly lateral.
    tied = np.array([[0, 0, 0], [1, 0, 0], [1, -1.2, 0], [2, -1.2, 0], [2, -2.4, 0]], dtype=float)
    labels = quad_direction_labels([straight_up, straight_up[::-1], lateral_left, lateral_left[::-1], tied])
    assert labels.tolist() == [QuadDirection.UP, QuadDirection.DOWN, QuadDirection.LEFT, QuadDirection.RIGHT,
                               QuadDirection.RIGHT]


def test_mask_is_4px_wide_line() -> None:
    rc = np.array([[10.0, 20.0], [40.0, 20.0]])
    t = build_targets([grid_polyline(SMALL, rc, np.zeros(2))], SMALL)
    widths = t.masks[0][15:35].sum(axis=1)
    assert (widths >= 4).all() and (widths <= 5).all()  # OpenCV's thickness-4 line on a pixel-centred vertex
    assert np.array_equal(np.nonzero(t.masks[0][25])[0], np.arange(18, 23))


def test_bezier_fit_end_points_and_straight_line() -> None:
    x = np.linspace(-30, 30, 11)
    line = np.stack([x, 0.5 * x + 2, 0.1 * x], 1)
    ctrl = fit_bezier([line])[0]
    np.testing.assert_allclose(ctrl[0], line[0])
    np.testing.assert_allclose(ctrl[3], line[-1])
    np.testing.assert_allclose(ctrl[1], line[0] + (line[-1] - line[0]) / 3, atol=1e-9)
    np.testing.assert_allclose(ctrl[2], line[0] + 2 * (line[-1] - line[0]) / 3, atol=1e-9)
    # A gentle arc is reproduced to a few centimetres and the normalisation round-trips.
    theta = np.linspace(0, 0.6, 50)
    arc = np.stack([40 * np.sin(theta), 40 * (1 - np.cos(theta)), 0 * theta], 1)
    grid = BevGrid.paper()
    t = build_targets([arc], grid)
    ctrl_m = denormalize_bezier(t.beziers[0].astype(np.float64), grid)
    samples = bezier_sample(ctrl_m, 200)
    d, _ = brute_force_closest(arc[:, :2], samples[:, :2])
    assert d.max() < 0.05


def test_empty_frame_and_single_point() -> None:
    empty = build_targets([], SMALL)
    assert empty.masks.shape == (0, *SMALL.shape) and empty.offsets.shape == (0, 2, *SMALL.shape)
    assert empty.beziers.shape == (0, 4, 3)
    point = build_targets([grid_polyline(SMALL, np.array([[20.0, 20.0]]), np.array([1.0]))], SMALL)
    assert point.masks[0, 20, 20] and point.fg[0].sum() == 45  # integer points strictly inside a radius-4 disc
    np.testing.assert_allclose(point.offsets[0][:, 20, 23], [0.0, -3.0])
    assert np.isfinite(point.beziers).all()


def test_bad_polylines_are_rejected() -> None:
    with pytest.raises(ValueError, match=r"polylines\[1\] must have shape"):
        build_targets([np.zeros((3, 3)), np.zeros((3, 2))], SMALL)
    with pytest.raises(ValueError, match=r"polylines\[0\] has non-finite"):
        build_targets([np.array([[0.0, 0.0, np.nan], [1.0, 0.0, 0.0]])], SMALL)
    with pytest.raises(ValueError, match="polylines must be a list"):
        build_targets(np.zeros((4, 3)), SMALL)


def test_polylines_leaving_the_grid() -> None:
    inside_out = np.array([[0.0, 0.0, 0.0], [30.0, 0.0, 0.0]])  # SMALL covers x in [-12, 12]
    outside = np.array([[40.0, 0.0, 0.0], [60.0, 5.0, 0.0]])
    t = build_targets([inside_out, outside], SMALL)
    assert t.masks[0].any() and t.masks[0][0].any()  # drawn up to the first row
    np.testing.assert_allclose(t.offsets[0][0, 0, 20], 0.0, atol=1e-6)  # not clamped to the end at x = 30
    assert not t.masks[1].any() and not t.fg[1].any()
    assert t.labels.tolist() == [QuadDirection.UP, QuadDirection.UP]


def test_normalisations_round_trip_numpy_and_torch() -> None:
    import torch

    grid = BevGrid.paper()
    ctrl = np.random.default_rng(3).uniform(-60, 60, (5, 4, 3))
    np.testing.assert_allclose(denormalize_bezier(normalize_bezier(ctrl, grid), grid), ctrl)
    np.testing.assert_allclose(normalize_bezier(np.array([50.0, 26.0, 10.0]), grid), [1.0, 1.0, 1.0])
    tensor = torch.from_numpy(ctrl).float()
    back = denormalize_bezier(normalize_bezier(tensor, grid), grid)
    assert isinstance(back, torch.Tensor) and back.dtype == torch.float32
    np.testing.assert_allclose(back.numpy(), ctrl, atol=1e-4)
    np.testing.assert_allclose(normalize_height(np.array([-10.0, 0.0, 10.0]), grid), [0.0, 0.5, 1.0])
