"""Hand-made AV2 maps for unit tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from topomask.av2 import ArgoverseMap, LaneSegment


def lane(lane_id: int, left: list, right: list, successors=(), predecessors=(), intersection=False,
         left_mark="NONE", right_mark="NONE") -> LaneSegment:
    """A lane segment from boundary point lists (city frame, metres; z = 0 where 2D points are given)."""

    def pts(p: list) -> np.ndarray:
        a = np.asarray(p, dtype=np.float64)
        return np.column_stack([a, np.zeros(len(a))]) if a.shape[1] == 2 else a

    return LaneSegment(lane_id, intersection, "VEHICLE", pts(left), pts(right), left_mark, right_mark,
                       list(successors), list(predecessors))


def make_map(*lanes: LaneSegment) -> ArgoverseMap:
    return ArgoverseMap("test-log", "TST", {ln.id: ln for ln in lanes}, {}, {}, Path("map.json"))
