"""Tie-heavy arrays on which NumPy 1.23's argsort order is recorded (see data/make_numpy123_argsort_reference.py)."""

from collections.abc import Iterator

import numpy as np

LENGTHS = (0, 1, 2, 3, 5, 8, 15, 16, 17, 18, 25, 33, 64, 100, 150, 151, 500, 1000, 4806, 20000)


def reference_arrays() -> Iterator[tuple[str, np.ndarray]]:
    """Yield ``(name, values)``; values are confidences as a devkit would rank them (``-values``)."""
    for n in LENGTHS:
        for levels in (2, 5, 11, 1000):
            rs = np.random.RandomState(n * 7919 + levels)
            yield f"n{n}_q{levels}", np.round(rs.rand(n) * (levels - 1)) / (levels - 1)
        rs = np.random.RandomState(n + 1)
        yield f"n{n}_f16", rs.rand(n).astype(np.float16)
        rs = np.random.RandomState(n + 2)
        values = np.round(rs.rand(n), 1)
        values[rs.rand(n) < 0.1] = np.nan
        yield f"n{n}_nan", values
        yield f"n{n}_const", np.full(n, 0.5)
        yield f"n{n}_sorted_ties", np.sort(np.round(np.random.RandomState(n + 3).rand(n), 1))
