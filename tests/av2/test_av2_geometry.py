"""SE3, quaternion and arc-length interpolation properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from topomask.av2 import SE3, compute_midpoint_line, interp_arc, polyline_lengths, quat_to_rotation, rotation_to_quat

finite = st.floats(-100, 100, allow_nan=False, allow_infinity=False)
quats = arrays(np.float64, 4, elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 0.1)


@settings(max_examples=60, deadline=None)
@given(quats)
def test_quaternion_rotation_round_trip(q: np.ndarray) -> None:
    rot = quat_to_rotation(q)
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    back = rotation_to_quat(rot)
    unit = q / np.linalg.norm(q)
    unit = unit if unit[0] >= 0 else -unit
    np.testing.assert_allclose(quat_to_rotation(back), rot, atol=1e-12)
    if abs(unit[0]) > 1e-6:
        np.testing.assert_allclose(back, unit, atol=1e-9)


def test_quaternion_known_rotation() -> None:
    half = np.pi / 4
    rot = quat_to_rotation(np.array([np.cos(half), 0, 0, np.sin(half)]))
    np.testing.assert_allclose(rot @ np.array([1.0, 0, 0]), [0, 1, 0], atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(quats, arrays(np.float64, 3, elements=finite), quats, arrays(np.float64, 3, elements=finite),
       arrays(np.float64, (5, 3), elements=finite))
def test_se3_compose_inverse(q1, t1, q2, t2, pts) -> None:
    a, b = SE3.from_quaternion(q1, t1), SE3.from_quaternion(q2, t2)
    np.testing.assert_allclose(a.compose(b).transform_points(pts), a.transform_points(b.transform_points(pts)),
                               atol=1e-9)
    np.testing.assert_allclose(a.inverse().transform_points(a.transform_points(pts)), pts, atol=1e-9)
    np.testing.assert_allclose(a.compose(b).as_matrix(), a.as_matrix() @ b.as_matrix(), atol=1e-9)
    np.testing.assert_allclose(SE3.from_matrix(a.as_matrix()).rotation, a.rotation)


def test_se3_rejects_bad_shapes() -> None:
    with pytest.raises(ValueError, match="rotation"):
        SE3(np.eye(2), np.zeros(3))


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(2, 8), st.sampled_from([2, 3])), elements=finite),
       st.integers(2, 50))
@example(np.array([[1.0, 0.0], [5.54514631e-283, 0.0], [0.0, 0.0]]), 2)  # a last step whose norm underflows to 0
def test_interp_arc_equal_spacing_on_the_polyline(points: np.ndarray, t: int) -> None:
    total = polyline_lengths(points)[-1]
    out = interp_arc(t, points)
    assert out.shape == (t, points.shape[1])
    if total < 1e-6:
        return
    np.testing.assert_array_equal(out[0], points[0])
    np.testing.assert_array_equal(out[-1], points[-1])
    # Every output point lies on the input polyline at arc length k * total / (t - 1).
    cum = polyline_lengths(points)
    for k, p in enumerate(out):
        s = k * total / (t - 1)
        seg = min(np.searchsorted(cum, s, side="right") - 1, len(points) - 2)
        while seg < len(points) - 2 and cum[seg + 1] - cum[seg] == 0:
            seg += 1
        length = cum[seg + 1] - cum[seg]
        expected = points[seg] + (points[seg + 1] - points[seg]) * ((s - cum[seg]) / length if length else 0)
        np.testing.assert_allclose(p, expected, atol=1e-7 * max(1.0, total))


def test_interp_arc_straight_line_and_duplicates() -> None:
    pts = np.array([[0.0, 0, 0], [0, 0, 0], [10, 0, 2]])
    out = interp_arc(6, pts)
    np.testing.assert_allclose(out, np.linspace([0, 0, 0], [10, 0, 2], 6))
    np.testing.assert_allclose(interp_arc(3, np.array([[1.0, 2.0]])), [[1, 2]] * 3)
    with pytest.raises(ValueError, match="polyline"):
        interp_arc(3, np.zeros((4, 4)))


def test_midpoint_line_of_a_straight_lane() -> None:
    left = np.array([[0.0, 1.75, 0.0], [20.0, 1.75, 1.0]])
    right = np.array([[0.0, -1.75, 0.0], [5.0, -1.75, 0.25], [20.0, -1.75, 1.0]])
    center, width = compute_midpoint_line(left, right)
    assert center.shape == (10, 3)
    np.testing.assert_allclose(center, np.linspace([0, 0, 0], [20, 0, 1], 10), atol=1e-12)
    assert width == pytest.approx(3.5)


def test_midpoint_line_cul_de_sac_pivots_and_keeps_z() -> None:
    left = np.array([[0.0, 0.0, 1.0]])
    right = np.array([[2.0, 0, 1], [0, 2, 1], [-2, 0, 1]])
    center, _ = compute_midpoint_line(left, right)
    np.testing.assert_allclose(center, [[1, 0, 1], [0, 1, 1], [-1, 0, 1]])
