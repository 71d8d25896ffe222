"""NumPy 1.23's ``np.argsort`` (default ``kind="quicksort"``), reproduced exactly.

Why: every ranking in the official OpenLane-V2 evaluator (per-frame matching order, the global
detection ranking, per-vertex topology ranking) is ``np.argsort(-x)``, an *unstable* introsort.
Where confidences tie, its result depends on the NumPy version; the official devkit pins
``numpy<1.24`` and the reference outputs were made with NumPy 1.23.5
(``docs/reference/openlane-v2-metrics.md``, "Ties and numerics"). NumPy >= 1.25 dispatches ``argsort`` to
SIMD sorts on AVX-512 machines and orders ties differently. So topomask carries the NumPy 1.23 algorithm
(``numpy/core/src/npysort/quicksort.cpp``: median-of-3 quicksort, insertion sort for partitions
of at most 16 elements (``pr - pl <= 15``), heapsort when the recursion depth exceeds ``2 * floor(log2(n))``),
re-implemented here with numba, and therefore reproduces the devkit's tie order on any machine
and NumPy version. On tie-free input it equals any correct sort.

The comparison is NumPy's float ``LT``: ``a < b or (b != b and a == a)``, so NaNs sort last.
"""

from __future__ import annotations

import numba
import numpy as np

_SMALL_QUICKSORT = 15
_STACK_SIZE = 128


@numba.njit(cache=True, inline="always")
def _less(a: float, b: float) -> bool:
    return a < b or (b != b and a == a)


@numba.njit(cache=True, inline="always")
def _sift_down(v: np.ndarray, tosort: np.ndarray, base: int, i: int, n: int) -> None:
    """Move ``tosort[base + i]`` down the 1-based max-heap ``tosort[base + 1 : base + n + 1]``."""
    tmp = tosort[base + i]
    j = i << 1
    while j <= n:
        if j < n and _less(v[tosort[base + j]], v[tosort[base + j + 1]]):
            j += 1
        if _less(v[tmp], v[tosort[base + j]]):
            tosort[base + i] = tosort[base + j]
            i = j
            j += j
        else:
            break
    tosort[base + i] = tmp


@numba.njit(cache=True)
def _aheapsort(v: np.ndarray, tosort: np.ndarray, lo: int, n: int) -> None:
    """NumPy 1.23 ``aheapsort_``: sorts ``tosort[lo:lo + n]`` (indices into ``v``) in place."""
    base = lo - 1  # NumPy's heapsort works on the 1-based view ``a = tosort + lo - 1``
    for i in range(n >> 1, 0, -1):
        _sift_down(v, tosort, base, i, n)
    while n > 1:
        tosort[base + n], tosort[base + 1] = tosort[base + 1], tosort[base + n]
        n -= 1
        _sift_down(v, tosort, base, 1, n)


@numba.njit(cache=True)
def _msb(n: int) -> int:
    depth = 0
    n >>= 1
    while n > 0:
        depth += 1
        n >>= 1
    return depth


@numba.njit(cache=True)
def _aquicksort(v: np.ndarray) -> np.ndarray:
    """NumPy 1.23 ``aquicksort_`` on float64 values; returns the permutation (int64)."""
    num = v.shape[0]
    tosort = np.arange(num)
    if num < 2:
        return tosort
    stack = np.empty(_STACK_SIZE, dtype=np.int64)
    depth_stack = np.empty(_STACK_SIZE, dtype=np.int64)
    sptr = 0
    psdepth = 0
    pl = 0
    pr = num - 1
    cdepth = _msb(num) * 2
    while True:
        if cdepth < 0:
            _aheapsort(v, tosort, pl, pr - pl + 1)
        else:
            while (pr - pl) > _SMALL_QUICKSORT:
                pm = pl + ((pr - pl) >> 1)
                if _less(v[tosort[pm]], v[tosort[pl]]):
                    tosort[pm], tosort[pl] = tosort[pl], tosort[pm]
                if _less(v[tosort[pr]], v[tosort[pm]]):
                    tosort[pr], tosort[pm] = tosort[pm], tosort[pr]
                if _less(v[tosort[pm]], v[tosort[pl]]):
                    tosort[pm], tosort[pl] = tosort[pl], tosort[pm]
                vp = v[tosort[pm]]
                pi = pl
                pj = pr - 1
                tosort[pm], tosort[pj] = tosort[pj], tosort[pm]
                while True:
                    pi += 1
                    while _less(v[tosort[pi]], vp):
                        pi += 1
                    pj -= 1
                    while _less(vp, v[tosort[pj]]):
                        pj -= 1
                    if pi >= pj:
                        break
                    tosort[pi], tosort[pj] = tosort[pj], tosort[pi]
                pk = pr - 1
                tosort[pi], tosort[pk] = tosort[pk], tosort[pi]
                if pi - pl < pr - pi:
                    stack[sptr] = pi + 1
                    stack[sptr + 1] = pr
                    sptr += 2
                    pr = pi - 1
                else:
                    stack[sptr] = pl
                    stack[sptr + 1] = pi - 1
                    sptr += 2
                    pl = pi + 1
                cdepth -= 1
                depth_stack[psdepth] = cdepth
                psdepth += 1
            for pi in range(pl + 1, pr + 1):
                vi = tosort[pi]
                vpi = v[vi]
                pj = pi
                pk = pi - 1
                while pj > pl and _less(vpi, v[tosort[pk]]):
                    tosort[pj] = tosort[pk]
                    pj -= 1
                    pk -= 1
                tosort[pj] = vi
        if sptr == 0:
            break
        sptr -= 2
        pl = stack[sptr]
        pr = stack[sptr + 1]
        psdepth -= 1
        cdepth = depth_stack[psdepth]
    return tosort


def argsort_numpy123(values: np.ndarray) -> np.ndarray:
    """``np.argsort(values)`` exactly as NumPy 1.23 computes it (default quicksort kind).

    Args:
        values: 1-D array of any float (or integer) dtype; compared after exact conversion to float64.

    Returns:
        int64 permutation of shape ``(len(values),)``.
    """
    v = np.ascontiguousarray(values, dtype=np.float64)
    if v.ndim != 1:
        raise ValueError(f"argsort_numpy123 expects a 1-D array, got shape {v.shape}")
    return _aquicksort(v)


def argsort_descending(confidences: np.ndarray) -> np.ndarray:
    """The devkit's ranking ``np.argsort(-confidences)`` under NumPy 1.23: highest confidence first."""
    return argsort_numpy123(-np.asarray(confidences, dtype=np.float64))
