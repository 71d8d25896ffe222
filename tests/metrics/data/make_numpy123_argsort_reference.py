"""Regenerate ``numpy123_argsort.npz``: NumPy 1.23.5's ``np.argsort`` (quicksort and heapsort) on tie-heavy arrays.

Run it with a Python whose NumPy is 1.23.x (the official OpenLane-V2 devkit's pin), e.g. a side venv:
``python -m venv .cache/np123-venv && .cache/np123-venv/bin/pip install numpy==1.23.5 &&
.cache/np123-venv/bin/python tests/metrics/data/make_numpy123_argsort_reference.py``.
The inputs are rebuilt from ``numpy.random.RandomState`` (stable across NumPy versions) by
``reference_arrays`` in ``tests/metrics/test_argsort.py``, so only the permutations are stored.
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from argsort_cases import reference_arrays

assert np.__version__.startswith("1.23"), f"needs NumPy 1.23.x, got {np.__version__}"
out = {}
for name, values in reference_arrays():
    out[name] = np.argsort(-values).astype(np.int32)
    if len(values) <= 5000:
        out[f"{name}_heapsort"] = np.argsort(-values, kind="heapsort").astype(np.int32)
np.savez_compressed(Path(__file__).with_name("numpy123_argsort.npz"), **out)
print(f"wrote {len(out)} permutations")
