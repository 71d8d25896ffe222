"""Lane centerlines of an AV2 map as merged chains (city frame), computed once per log.

Rules (OpenLane-V2 Subset-A; the devkit does not publish its converter, so the rule is the one its
paper states and the TopoMaskV3 fork reproduces):

* A lane segment's centerline is the AV2 midline (mean of the two boundaries resampled at equal
  arc-length fractions, ``av2.geometry.interpolate.compute_midpoint_line``), sampled densely: one point
  per ``MIDLINE_STEP_M`` of the longer boundary, at least 10 points.
* Chains of one-to-one links are merged: A and B merge when A's only successor is B and B's only
  predecessor is A. Successor and predecessor lists are counted as stored, dangling ids included (a
  lane whose second successor lies outside the map crop still forks). Two lanes also need the same
  ``is_intersection`` flag and the same ``lane_type`` so that the merged line has one
  ``is_intersection_or_connector`` value.
* The chain graph keeps the successor links between chain ends; ids outside the map are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from topomask.av2 import ArgoverseMap, LaneSegment, compute_midpoint_line
from topomask.av2.interpolate import polyline_lengths

MIDLINE_STEP_M = 0.5
"""Target spacing of the dense midline samples, metres."""
JOIN_TOLERANCE_M = 0.05
"""When merging, the next lane's first point is dropped if it is this close to the previous lane's last point."""


@dataclass
class LaneChain:
    """A merged chain of lane segments.

    Attributes:
        lane_ids: the AV2 lane-segment ids, in driving order.
        points: (N, 3) float64 dense centerline, city frame, metres.
        is_intersection: the shared ``is_intersection`` flag of its segments.
        successors: indices (into the chain list) of the chains that follow this one.
    """

    lane_ids: list[int]
    points: np.ndarray
    is_intersection: bool
    successors: list[int]


def dense_midline(lane: LaneSegment, step_m: float = MIDLINE_STEP_M) -> np.ndarray:
    """(K, 3) AV2 midline of ``lane`` with K = max(10, ceil(longer boundary length / step) + 1), city frame."""
    longest = max(polyline_lengths(lane.left_boundary)[-1], polyline_lengths(lane.right_boundary)[-1])
    count = max(10, int(np.ceil(longest / step_m)) + 1)
    return compute_midpoint_line(lane.left_boundary, lane.right_boundary, count)[0]


def _mergeable(a: LaneSegment, b: LaneSegment) -> bool:
    return (a.successors == [b.id] and b.predecessors == [a.id] and a.is_intersection == b.is_intersection
            and a.lane_type == b.lane_type and a.id != b.id)


def build_chains(amap: ArgoverseMap, lane_types: frozenset[str] | None = None) -> list[LaneChain]:
    """Merge the lane segments of ``amap`` into one-to-one chains, ordered by their first lane id.

    Args:
        amap: the log's map.
        lane_types: lane types to keep (e.g. ``{"VEHICLE"}``); ``None`` keeps all (VEHICLE, BIKE, BUS).
    """
    lanes = {i: ln for i, ln in amap.lane_segments.items() if lane_types is None or ln.lane_type in lane_types}
    nxt = {}
    for lane_id, lane in lanes.items():
        if len(lane.successors) == 1 and lane.successors[0] in lanes and _mergeable(lane, lanes[lane.successors[0]]):
            nxt[lane_id] = lane.successors[0]
    has_prev = set(nxt.values())
    heads = sorted(i for i in lanes if i not in has_prev)
    chains_ids: list[list[int]] = []
    seen: set[int] = set()
    for head in heads:
        ids = [head]
        while ids[-1] in nxt and nxt[ids[-1]] not in seen and nxt[ids[-1]] != head:
            ids.append(nxt[ids[-1]])
        seen.update(ids)
        chains_ids.append(ids)
    for lane_id in sorted(lanes):  # pure one-to-one cycles have no head: cut each at its smallest id
        if lane_id in seen:
            continue
        ids = [lane_id]
        while nxt.get(ids[-1]) not in (None, lane_id) and nxt[ids[-1]] not in seen:
            ids.append(nxt[ids[-1]])
        seen.update(ids)
        chains_ids.append(ids)
    chains_ids.sort(key=lambda ids: ids[0])

    chain_of_head = {ids[0]: k for k, ids in enumerate(chains_ids)}
    chains = []
    for ids in chains_ids:
        parts = [dense_midline(lanes[ids[0]])]
        for lane_id in ids[1:]:
            mid = dense_midline(lanes[lane_id])
            if np.linalg.norm(mid[0] - parts[-1][-1]) < JOIN_TOLERANCE_M:
                mid = mid[1:]
            parts.append(mid)
        tail = lanes[ids[-1]]
        succ = sorted({chain_of_head[s] for s in tail.successors if s in chain_of_head})
        chains.append(LaneChain(ids, np.concatenate(parts), lanes[ids[0]].is_intersection, succ))
    return chains
