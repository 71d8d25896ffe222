"""Per-keyframe OpenLane-V2 annotations in the ego frame from a log's cached map geometry.

A :class:`LogAnnotator` builds the merged centerline chains and the lane dividers of one log once
(city frame); :meth:`LogAnnotator.annotate` then only transforms, clips and resamples them for each
keyframe. Rules (see ``docs/ground-truth.md``):

* ego frame = AV2 ``egovehicle`` (x forward, y left, z up, metres); z comes from the 3D boundaries;
* each chain is clipped to the range box; every inside run is its own centerline piece, pieces shorter
  than ``MIN_PIECE_LENGTH_M`` are dropped; each piece is resampled to ``POINTS_PER_LINE`` (201) points
  equally spaced in arc length (OpenLane-V2's raw annotations; ``preprocess.py`` keeps every 20th
  point, 11, for evaluation);
* ``topology_lclc[i, j] = 1`` iff piece i ends at the end of its chain inside the box, piece j starts at
  the start of its chain inside the box, and j's chain succeeds i's chain in the AV2 lane graph;
* ``traffic_element`` is empty and ``topology_lcte`` has shape (L, 0): TE boxes are human-labelled in
  OpenLane-V2 and cannot be derived from the map; a synthetic world's side file (``topomask.gt.traffic``)
  gives them where it exists, with ids after the dividers'.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from topomask.av2 import SE3, ArgoverseMap
from topomask.gt.clip import ClippedPiece, clip_polyline
from topomask.gt.dividers import DividerLine, build_dividers
from topomask.gt.lanegraph import LaneChain, build_chains
from topomask.gt.ranges import RangeBox
from topomask.gt.resample import resample_polylines
from topomask.gt.traffic import FrameElement, frame_traffic

POINTS_PER_LINE = 201
EVAL_POINT_INTERVAL = 20
"""OpenLane-V2 ``preprocess.py`` ``point_interval`` for val/test: 201 points -> 11."""
MIN_PIECE_LENGTH_M = 1.0
"""Clipped pieces shorter than this (corner cuts, slivers at the box edge) are dropped."""


class _PackedLines:
    """Many city-frame polylines packed into one (P, 3) array so a frame transforms them in one product."""

    def __init__(self, lines: list[np.ndarray]) -> None:
        self.count = len(lines)
        self.points = np.concatenate(lines) if lines else np.zeros((0, 3))
        self.offsets = np.cumsum([0] + [len(ln) for ln in lines])
        self.owner = np.repeat(np.arange(self.count), [len(ln) for ln in lines])

    def clip(self, ego_SE3_city: SE3, box: RangeBox) -> list[tuple[int, ClippedPiece]]:
        """``(line index, piece)`` for every inside piece of every line, in line order."""
        if self.count == 0:
            return []
        ego = ego_SE3_city.transform_points(self.points)
        inside = (np.abs(ego[:, 0]) <= box.half_x) & (np.abs(ego[:, 1]) <= box.half_y)
        touched = np.unique(self.owner[inside])
        out = []
        for k in touched:
            seg = ego[self.offsets[k] : self.offsets[k + 1]]
            out.extend((int(k), piece) for piece in clip_polyline(seg, box.half_x, box.half_y))
        return out


def _resampled(pieces: list[tuple[int, ClippedPiece]]) -> tuple[list[tuple[int, ClippedPiece]], np.ndarray]:
    """Drop pieces shorter than ``MIN_PIECE_LENGTH_M``; resample the rest to (P, 201, 3) float32."""
    points, lengths = resample_polylines([p.points for _, p in pieces], POINTS_PER_LINE)
    keep = lengths >= MIN_PIECE_LENGTH_M
    return [pc for pc, k in zip(pieces, keep) if k], points[keep].astype(np.float32)


class LogAnnotator:
    """Ground truth for the keyframes of one log at one range.

    Args:
        amap: the log's map.
        box: the range box.
        lane_types: lane types kept as centerlines (``None``: all of VEHICLE, BIKE, BUS).
    """

    def __init__(self, amap: ArgoverseMap, box: RangeBox, lane_types: frozenset[str] | None = None) -> None:
        self.box = box
        self.chains: list[LaneChain] = build_chains(amap, lane_types)
        self.dividers: list[DividerLine] = build_dividers(amap)
        self._chain_lines = _PackedLines([c.points for c in self.chains])
        self._divider_lines = _PackedLines([d.points for d in self.dividers])

    def annotate(self, city_SE3_ego: SE3, traffic: tuple[list[FrameElement], dict[int, frozenset[int]]] | None = None
                 ) -> dict[str, Any]:
        """The ``annotation`` dict of one keyframe (pickle conventions: float32 points, int8 matrices).

        ``traffic``: the keyframe's visible traffic elements and element id -> controlled lane-segment ids (a
        side file's, ``topomask.gt.traffic``); None (logs without one) gives no traffic elements.

        Returns:
            ``{lane_centerline: [{id, points (201, 3), is_intersection_or_connector}], traffic_element: [],
            topology_lclc (L, L) int8, topology_lcte (L, 0) int8, lane_divider: [{id, points (201, 3),
            is_intersection_or_connector}]}``; centerline ids are 0..L-1 in list order, divider ids continue
            after them and traffic-element ids after those, so ids are unique within the frame.
        """
        ego_SE3_city = city_SE3_ego.inverse()
        pieces, lane_points = _resampled(self._chain_lines.clip(ego_SE3_city, self.box))
        lanes = [
            {"id": i, "points": lane_points[i], "is_intersection_or_connector": bool(self.chains[k].is_intersection)}
            for i, (k, _) in enumerate(pieces)
        ]
        topology = np.zeros((len(pieces), len(pieces)), dtype=np.int8)
        head_piece = {k: i for i, (k, p) in enumerate(pieces) if p.starts_at_start}
        for i, (k, p) in enumerate(pieces):
            if not p.ends_at_end:
                continue
            for succ in self.chains[k].successors:
                j = head_piece.get(succ)
                if j is not None and j != i:
                    topology[i, j] = 1
        dividers, divider_points = _resampled(self._divider_lines.clip(ego_SE3_city, self.box))
        divider_items = [
            {"id": len(lanes) + n, "points": divider_points[n],
             "is_intersection_or_connector": bool(self.dividers[k].in_intersection)}
            for n, (k, _) in enumerate(dividers)
        ]
        elements: list[dict[str, Any]] = []
        lcte = np.zeros((len(lanes), 0), dtype=np.int8)
        if traffic is not None:
            tails = [self.chains[k].lane_ids[-1] if p.ends_at_end else None for k, p in pieces]
            elements, lcte = frame_traffic(traffic[0], traffic[1], tails, len(lanes) + len(divider_items))
        return {
            "lane_centerline": lanes,
            "traffic_element": elements,
            "topology_lclc": topology,
            "topology_lcte": lcte,
            "lane_divider": divider_items,
        }
