"""Lane dividers from AV2 lane boundaries with painted marks, de-duplicated by a Chamfer rule (city frame).

TopoMaskV3 (supplementary, "Comparison of Lane Divider and Centerline Representations") treats dividers as
independent instances, as MapTR / HDMapNet / VectorMapNet do, and removes the copies that adjacent lane
segments share with "a chamfer distance-based elimination strategy" whose threshold it does not give.
StreamMapNet's AV2 extractor (``av2map_extractor.py``) solves the same problem with a buffer-overlap test.
Our rule, computed once per log:

1. Candidates: every lane segment's left and right boundary whose mark type is not ``NONE`` or
   ``UNKNOWN``, resampled at ``SAMPLE_STEP_M``.
2. Longest first (ties: lane id, then left before right), each candidate is compared with the
   dividers kept so far by its directed Chamfer distance, point by point: a sample whose nearest kept
   sample is closer than ``DEDUP_THRESHOLD_M`` is a duplicate. A candidate with no duplicate samples
   is kept whole, one with all samples duplicated is dropped (its directed Chamfer distance to the kept
   set is below the threshold), and a partly shared one keeps its unshared runs (at least
   ``MIN_DIVIDER_LENGTH_M`` long). AV2 stores a shared boundary once per neighbouring lane, identical
   or reversed, so copies are within a few centimetres; distinct painted lines are a lane width
   (>= 2.5 m) apart, and a double line is stored as one boundary. 0.5 m separates the two cases
   with a wide margin and is larger than the 0.25 m sampling error of the kept set.
3. Pieces whose end points meet (closer than ``JOIN_TOLERANCE_M`` = 1 m, which bridges the up to
   ``DEDUP_THRESHOLD_M`` trimmed off where a kept divider continues; one-to-one, in either orientation,
   and turning by less than ``JOIN_MAX_TURN_DEG`` at the joint) are merged into one line, keeping the
   direction of the first piece.

Per frame the merged lines are transformed to the ego frame and clipped like centerlines.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from topomask.av2 import ArgoverseMap, interp_arc
from topomask.av2.interpolate import polyline_lengths

UNMARKED = frozenset({"NONE", "UNKNOWN"})
SAMPLE_STEP_M = 0.25
DEDUP_THRESHOLD_M = 0.5
MIN_DIVIDER_LENGTH_M = 1.0
JOIN_TOLERANCE_M = 1.0
JOIN_MAX_TURN_DEG = 30.0
"""Two pieces only join if the line turns by less than this at the joint (no U-turns between parallel lines)."""


@dataclass
class DividerLine:
    """A de-duplicated, merged lane divider.

    Attributes:
        points: (N, 3) float64, city frame, metres, sampled every ``SAMPLE_STEP_M``.
        mark_types: the AV2 mark types of the boundaries it came from, sorted.
        in_intersection: every source lane segment is in an intersection.
    """

    points: np.ndarray
    mark_types: list[str]
    in_intersection: bool


def _resample_by_step(points: np.ndarray, step: float) -> np.ndarray:
    length = polyline_lengths(points)[-1]
    return interp_arc(max(2, int(np.ceil(length / step)) + 1), points)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (start, end) index pairs of the True runs of a 1-D mask."""
    padded = np.concatenate([[False], mask, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [(int(s), int(e) - 1) for s, e in zip(edges[::2], edges[1::2])]


def _candidates(amap: ArgoverseMap) -> list[tuple[np.ndarray, str, bool, tuple[int, int]]]:
    found = []
    for lane_id in sorted(amap.lane_segments):
        lane = amap.lane_segments[lane_id]
        for side, (boundary, mark) in enumerate(
            ((lane.left_boundary, lane.left_mark_type), (lane.right_boundary, lane.right_mark_type))
        ):
            if mark in UNMARKED or polyline_lengths(boundary)[-1] < MIN_DIVIDER_LENGTH_M:
                continue
            found.append((_resample_by_step(boundary, SAMPLE_STEP_M), mark, lane.is_intersection, (lane_id, side)))
    found.sort(key=lambda c: (-polyline_lengths(c[0])[-1], c[3]))
    return found


def _deduplicate(candidates: list) -> list[DividerLine]:
    """Apply rule 2 of the module docstring to candidates sorted longest first.

    All candidate samples go into one k-d tree; the sample pairs closer than the threshold are found
    once, and each candidate in turn marks as duplicate the samples that pair with an already kept sample.
    """
    if not candidates:
        return []
    samples = [c[0] for c in candidates]
    sizes = np.array([len(p) for p in samples])
    starts = np.concatenate([[0], np.cumsum(sizes)])
    owner = np.repeat(np.arange(len(samples)), sizes)
    xy = np.concatenate(samples)[:, :2]
    pairs = cKDTree(xy).query_pairs(DEDUP_THRESHOLD_M, output_type="ndarray")
    pairs = pairs[owner[pairs[:, 0]] != owner[pairs[:, 1]]]
    pairs = np.concatenate([pairs, pairs[:, ::-1]])  # both directions; a is the sample being tested
    pairs = pairs[np.argsort(pairs[:, 0], kind="stable")]
    pair_start = np.searchsorted(pairs[:, 0], starts)
    kept_sample = np.zeros(len(xy), dtype=bool)
    kept: list[DividerLine] = []
    for c, (points, mark, in_intersection, _) in enumerate(candidates):
        lo, hi = pair_start[c], pair_start[c + 1]
        a, b = pairs[lo:hi, 0], pairs[lo:hi, 1]
        duplicate = np.zeros(sizes[c], dtype=bool)
        duplicate[a[kept_sample[b]] - starts[c]] = True
        for s, e in _runs(~duplicate):
            if e > s and polyline_lengths(points[s : e + 1])[-1] >= MIN_DIVIDER_LENGTH_M:
                kept.append(DividerLine(points[s : e + 1], [mark], in_intersection))
                kept_sample[starts[c] + s : starts[c] + e + 1] = True
    return kept


def _outward(points: np.ndarray, end: int) -> np.ndarray:
    """Unit xy direction pointing out of the line at its start (``end=0``) or its end (``end=1``), over ~1 m."""
    k = min(len(points) - 1, max(1, round(1.0 / SAMPLE_STEP_M)))
    tip, inner = (points[0], points[k]) if end == 0 else (points[-1], points[-1 - k])
    d = (tip - inner)[:2]
    return d / max(np.linalg.norm(d), 1e-12)


def _smooth_joint(a: np.ndarray, a_end: int, b: np.ndarray, b_end: int) -> bool:
    """Joining end ``a_end`` of line a to end ``b_end`` of line b turns by less than ``JOIN_MAX_TURN_DEG``.

    Continuing through the joint, a's outward direction must match the reverse of b's outward direction.
    """
    return float(np.dot(_outward(a, a_end), -_outward(b, b_end))) > np.cos(np.radians(JOIN_MAX_TURN_DEG))


def _merge(lines: list[DividerLine]) -> list[DividerLine]:
    """Join pieces end to end where exactly two end points meet."""
    if not lines:
        return []
    ends = np.array([[ln.points[0, :2], ln.points[-1, :2]] for ln in lines]).reshape(-1, 2)  # 2k: start, 2k+1: end
    tree = cKDTree(ends)
    partner = {}
    for a, b in sorted(tree.query_pairs(JOIN_TOLERANCE_M)):
        if a // 2 == b // 2 or not _smooth_joint(lines[a // 2].points, a % 2, lines[b // 2].points, b % 2):
            continue
        partner.setdefault(a, []).append(b)
        partner.setdefault(b, []).append(a)
    link = {a: bs[0] for a, bs in partner.items() if len(bs) == 1 and len(partner[bs[0]]) == 1}
    used = set()
    merged = []
    for first in range(len(lines)):
        if first in used:
            continue
        # Walk back to the start of this line's chain, then forward; the first piece keeps its direction.
        order = [(first, False)]
        used.add(first)
        tail = 2 * first + 1
        while tail in link and link[tail] // 2 not in used:
            other = link[tail] // 2
            reverse = link[tail] % 2 == 1
            order.append((other, reverse))
            used.add(other)
            tail = 2 * other + (0 if reverse else 1)
        head = 2 * first
        while head in link and link[head] // 2 not in used:
            other = link[head] // 2
            reverse = link[head] % 2 == 0
            order.insert(0, (other, reverse))
            used.add(other)
            head = 2 * other + (1 if reverse else 0)
        parts = [lines[k].points[::-1] if rev else lines[k].points for k, rev in order]
        joined = np.concatenate([parts[0]] + [p[1:] for p in parts[1:]])
        merged.append(DividerLine(
            _resample_by_step(joined, SAMPLE_STEP_M),
            sorted({m for k, _ in order for m in lines[k].mark_types}),
            all(lines[k].in_intersection for k, _ in order),
        ))
    return merged


def build_dividers(amap: ArgoverseMap) -> list[DividerLine]:
    """The de-duplicated, merged lane dividers of ``amap`` (city frame), in a deterministic order."""
    return _merge(_deduplicate(_candidates(amap)))
