"""The NumPy 1.23 argsort re-implementation reproduces NumPy 1.23.5's tie order exactly."""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tests.metrics.argsort_cases import reference_arrays
from topomask.metrics.argsort import _aheapsort, argsort_descending, argsort_numpy123

REFERENCE = Path(__file__).with_name("data") / "numpy123_argsort.npz"


def test_matches_numpy_1_23_5_on_tied_arrays() -> None:
    recorded = np.load(REFERENCE)
    checked = 0
    for name, values in reference_arrays():
        np.testing.assert_array_equal(argsort_descending(values), recorded[name], err_msg=name)
        checked += 1
    assert checked == 160


def test_heapsort_fallback_matches_numpy_1_23_5() -> None:
    """The depth-limit fallback (rare on real data) equals NumPy 1.23.5's ``kind="heapsort"``."""
    recorded = np.load(REFERENCE)
    checked = 0
    for name, values in reference_arrays():
        if f"{name}_heapsort" not in recorded:
            continue
        checked += 1
        v = -np.asarray(values, dtype=np.float64)
        order = np.arange(len(v))
        _aheapsort(v, order, 0, len(v))
        np.testing.assert_array_equal(order, recorded[f"{name}_heapsort"], err_msg=name)
    assert checked == 152


def test_reference_orders_ties_unstably() -> None:
    """The recorded order differs from a stable sort, so the test above is not vacuous."""
    recorded = np.load(REFERENCE)
    values = dict(reference_arrays())["n150_q5"]
    stable = np.argsort(-values, kind="stable")
    assert not np.array_equal(recorded["n150_q5"], stable)


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, st.integers(0, 300), elements=st.one_of(st.floats(-5, 5), st.just(float("nan")))))
def test_is_a_sort_with_nan_last(values: np.ndarray) -> None:
    order = argsort_numpy123(values)
    assert sorted(order.tolist()) == list(range(len(values)))
    ordered = values[order]
    finite = ordered[~np.isnan(ordered)]
    assert np.all(np.diff(finite) >= 0)
    assert np.all(np.isnan(ordered[len(finite):]))


def test_distinct_values_match_any_numpy() -> None:
    values = np.random.default_rng(0).permutation(5000).astype(np.float64)
    np.testing.assert_array_equal(argsort_numpy123(values), np.argsort(values, kind="stable"))


def test_rejects_2d() -> None:
    with pytest.raises(ValueError, match="1-D"):
        argsort_numpy123(np.zeros((2, 2)))
