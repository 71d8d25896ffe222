"""Clipping, batched resampling, chain merging and divider de-duplication on hand-made input."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from topomask.av2 import interp_arc
from topomask.gt.clip import clip_polyline
from topomask.gt.dividers import DEDUP_THRESHOLD_M, build_dividers
from topomask.gt.lanegraph import build_chains
from topomask.gt.resample import resample_polylines

from .helpers import lane, make_map

coords = st.floats(-80, 80, allow_nan=False, allow_infinity=False)


@settings(max_examples=80, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(2, 40), st.just(3)), elements=coords))
def test_clipped_pieces_stay_in_the_box_and_keep_inside_vertices(points: np.ndarray) -> None:
    hx, hy = 50.0, 25.0
    pieces = clip_polyline(points, hx, hy)
    inside = (np.abs(points[:, 0]) <= hx) & (np.abs(points[:, 1]) <= hy)
    for piece in pieces:
        assert np.all(np.abs(piece.points[:, 0]) <= hx + 1e-9) and np.all(np.abs(piece.points[:, 1]) <= hy + 1e-9)
    kept = np.concatenate([p.points for p in pieces]) if pieces else np.zeros((0, 3))
    for v in points[inside]:
        assert np.any(np.all(np.isclose(kept, v), axis=1))
    # one piece per maximal inside run
    runs = int(inside[0]) + int(np.sum(np.diff(inside.astype(int)) == 1))
    assert len(pieces) == runs
    if pieces:
        assert pieces[0].starts_at_start == bool(inside[0]) and pieces[-1].ends_at_end == bool(inside[-1])


def test_leaving_and_reentering_gives_two_pieces_cut_at_the_edge() -> None:
    line = np.array([[0.0, 0, 1], [0, 30, 2], [10, 30, 2], [10, 0, 3]])
    pieces = clip_polyline(line, 50, 25)
    assert len(pieces) == 2
    first, second = pieces
    np.testing.assert_allclose(first.points, [[0, 0, 1], [0, 25, 1 + 25 / 30]])
    np.testing.assert_allclose(second.points, [[10, 25, 2 + 5 / 30], [10, 0, 3]])
    assert first.starts_at_start and not first.ends_at_end
    assert not second.starts_at_start and second.ends_at_end


@settings(max_examples=40, deadline=None)
@given(st.lists(arrays(np.float64, st.tuples(st.integers(2, 12), st.just(3)), elements=coords), min_size=1,
                max_size=6), st.integers(2, 30))
def test_batched_resampling_equals_interp_arc(lines: list[np.ndarray], n: int) -> None:
    out, lengths = resample_polylines(lines, n)
    for line, res, length in zip(lines, out, lengths):
        np.testing.assert_allclose(res, interp_arc(n, line), atol=1e-6 * max(1, length))
        np.testing.assert_allclose(length, np.linalg.norm(np.diff(line, axis=0), axis=1).sum(), atol=1e-6)


def test_one_to_one_links_merge_and_forks_do_not() -> None:
    amap = make_map(
        lane(1, [[0, 2], [10, 2]], [[0, -2], [10, -2]], successors=[2]),
        lane(2, [[10, 2], [20, 2]], [[10, -2], [20, -2]], successors=[3, 4], predecessors=[1]),
        lane(3, [[20, 2], [30, 2]], [[20, -2], [30, -2]], predecessors=[2]),
        lane(4, [[20, 2], [30, 8]], [[20, -2], [30, 4]], predecessors=[2]),
        lane(5, [[30, 2], [40, 2]], [[30, -2], [40, -2]], predecessors=[3], successors=[99]),  # 3 -> 5 missing
    )
    chains = build_chains(amap)
    assert [c.lane_ids for c in chains] == [[1, 2], [3], [4], [5]]
    np.testing.assert_allclose(chains[0].points[[0, -1], :2], [[0, 0], [20, 0]])
    assert np.all(np.diff(chains[0].points[:, 0]) > 0) and np.max(np.diff(chains[0].points[:, 0])) <= 0.5 + 1e-9
    assert chains[0].successors == [1, 2] and chains[3].successors == []  # dangling id 99 ignored


def test_dangling_second_successor_blocks_a_merge_and_intersections_stay_apart() -> None:
    amap = make_map(
        lane(1, [[0, 2], [10, 2]], [[0, -2], [10, -2]], successors=[2, 77]),
        lane(2, [[10, 2], [20, 2]], [[10, -2], [20, -2]], predecessors=[1], successors=[3]),
        lane(3, [[20, 2], [30, 2]], [[20, -2], [30, -2]], predecessors=[2], intersection=True),
    )
    assert [c.lane_ids for c in build_chains(amap)] == [[1], [2], [3]]


def test_one_to_one_cycle_becomes_one_chain() -> None:
    amap = make_map(
        lane(1, [[0, 2], [10, 2]], [[0, -2], [10, -2]], successors=[2], predecessors=[2]),
        lane(2, [[10, 2], [0, 2]], [[10, -2], [0, -2]], successors=[1], predecessors=[1]),
    )
    chains = build_chains(amap)
    assert [c.lane_ids for c in chains] == [[1, 2]]


def test_shared_boundaries_are_kept_once_and_pieces_merge() -> None:
    # Two parallel lanes (y in [0, 3.5] and [3.5, 7]) split into two segments each; the middle line is
    # stored by both lanes (once reversed), the outer lines by one lane each, all dashed white.
    w = "DASHED_WHITE"
    amap = make_map(
        lane(1, [[0, 3.5], [15, 3.5]], [[0, 0], [15, 0]], successors=[2], left_mark=w, right_mark=w),
        lane(2, [[15, 3.5], [30, 3.5]], [[15, 0], [30, 0]], predecessors=[1], left_mark=w, right_mark=w),
        lane(3, [[30, 3.5], [10, 3.5]], [[30, 7], [10, 7]], left_mark=w, right_mark=w),  # opposite direction
        lane(4, [[10, 3.5], [0, 3.5]], [[10, 7], [0, 7]], left_mark=w, right_mark="NONE"),
    )
    dividers = build_dividers(amap)
    ys = sorted(round(float(np.median(d.points[:, 1])), 2) for d in dividers)
    assert ys == [0.0, 3.5, 7.0]
    for d in dividers:
        span = d.points[:, 0].max() - d.points[:, 0].min()
        # the y = 7 line is marked only on lane 3 (x in [10, 30])
        assert span > (19.0 if abs(d.points[0, 1] - 7) < 1e-6 else 29.0)


def test_parallel_lines_closer_than_a_lane_but_wider_than_the_threshold_are_both_kept() -> None:
    gap = DEDUP_THRESHOLD_M + 0.3
    amap = make_map(lane(1, [[0, gap], [20, gap]], [[0, 0], [20, 0]], left_mark="SOLID_WHITE",
                         right_mark="SOLID_WHITE"))
    assert len(build_dividers(amap)) == 2
