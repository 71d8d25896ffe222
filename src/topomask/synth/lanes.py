"""HD map of one city in the Argoverse 2 vocabulary, built from its street network.

Each street is cut into lane segments (at most ~35 m, AV2's median is 12.8 m) for each lane of
each direction (right-hand traffic). Boundaries are offsets of the street centre line, sampled
every <= 5 m so their z follows the terrain. Arterials with a median get left-turn pockets: the
innermost lane splits (two successors) into a pocket that tapers into the median. At every
junction an intersection connector lane is added for every allowed movement (straight lanes
mapped by position, so lane-count changes make merges and splits; right turns from the
rightmost lane, left turns from the pocket or leftmost lane; no U-turns). A node where two streets
meet and turn by more than ``CORNER_TURN_DEG`` is an L-corner junction: its lanes turn by position
in ``is_intersection`` connectors (real AV2 r50 mid-block lines never turn by 60 degrees, so
the GT must not merge an L-shaped centre line). Gentler bends get plain continuation lanes with
the street's markings, along an arc whose inner carriageway edge has radius
``BEND_INNER_RADIUS_M``. Drivable areas are one polygon per street and one per junction (curb
fillets at the corners); pedestrian crossings and stop lines sit at junction approaches
(``>= 3`` streets). Mark types and ``left_neighbor_id`` follow AV2 (the innermost lane's left
neighbour is the opposite lane when they share the centre line).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np

from .geometry import arc_length, cubic_bezier, quadratic_bezier, tangents
from .network import Street, StreetNetwork
from .styles import CityStyle
from .terrain import Terrain

MAX_SEGMENT_M = 35.0
BOUNDARY_SPACING_M = 5.0
CROSSWALK_WIDTH_M = 3.0
CORNER_TURN_DEG = 30.0
"""A two-street node turning more than this is an L-corner junction (``is_intersection`` connectors)."""
BEND_INNER_RADIUS_M = 20.0
"""Radius of the inner carriageway edge through a plain bend (AV2 r50 mid-block lines: p5 of the
minimum centre-line radius 23 m, smallest 11 m)."""


@dataclass
class Lane:
    """One AV2 lane segment. Boundaries (N, 3) city metres, in the direction of travel."""

    id: int
    left: np.ndarray
    right: np.ndarray
    left_mark: str
    right_mark: str
    is_intersection: bool
    successors: list[int] = field(default_factory=list)
    predecessors: list[int] = field(default_factory=list)
    left_neighbor: int | None = None
    right_neighbor: int | None = None
    paint_left: bool = False  # this segment draws its left boundary's paint (shared lines drawn once)
    paint_right: bool = False
    dash_phase_m: float = 0.0  # arc length already travelled along the street (keeps dashes continuous)
    lane_type: str = "VEHICLE"
    connector: bool = False  # joins two streets (junction movement, or a plain bend)


@dataclass
class StreetFrame:
    """A street's centre line (P, 2), arc length (P,), left normals (P, 2), trimmed span [a, b], half width."""

    centre: np.ndarray
    s: np.ndarray
    normals: np.ndarray
    a: float
    b: float
    half_width: float


@dataclass
class CityMap:
    lanes: dict[int, Lane]
    drivable_areas: dict[int, np.ndarray]  # id -> (V, 3)
    crossings: dict[int, tuple[np.ndarray, np.ndarray]]  # id -> (edge1 (2, 3), edge2 (2, 3))
    stop_lines: list[np.ndarray]  # (2, 2) each
    curbs: list[np.ndarray]  # road edge polylines (P, 2)
    streets: list[StreetFrame]
    junction_nodes: np.ndarray  # (J, 2) centres of junctions: >= 3 streets, or an L-corner (see junction_flags)


class _Ids:
    def __init__(self, base: int) -> None:
        self.next = base

    def __call__(self) -> int:
        self.next += 1
        return self.next


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


class _StreetGeom:
    def __init__(self, centre: np.ndarray) -> None:
        self.centre = centre
        self.s = arc_length(centre)
        self.n = np.stack([-tangents(centre)[:, 1], tangents(centre)[:, 0]], axis=1)

    def at(self, s: np.ndarray, off: np.ndarray) -> np.ndarray:
        """Points (K, 2) at stations ``s`` with left offsets ``off`` (metres)."""
        cx = np.interp(s, self.s, self.centre[:, 0])
        cy = np.interp(s, self.s, self.centre[:, 1])
        nx = np.interp(s, self.s, self.n[:, 0])
        ny = np.interp(s, self.s, self.n[:, 1])
        norm = np.hypot(nx, ny)
        return np.stack([cx + off * nx / norm, cy + off * ny / norm], axis=1)

    def tangent(self, s: float) -> np.ndarray:
        t = tangents(self.centre)
        v = np.array([np.interp(s, self.s, t[:, 0]), np.interp(s, self.s, t[:, 1])])
        return v / np.linalg.norm(v)


def _lift(xy: np.ndarray, terrain: Terrain) -> np.ndarray:
    return np.concatenate([xy, terrain.height(xy[:, 0], xy[:, 1])[:, None]], axis=1)


def _departure(net: StreetNetwork, street: int, node: int) -> np.ndarray:
    """Unit direction in which ``street`` leaves ``node``."""
    c = net.streets[street].centre
    d = c[min(3, len(c) - 1)] - c[0] if net.streets[street].u == node else c[-1 - min(3, len(c) - 1)] - c[-1]
    return d / np.linalg.norm(d)


def _half_width(st: Street, w: float) -> float:
    """Half the carriageway width (m): half the median plus one direction's lanes."""
    return st.median_m / 2 + st.lanes * w


def _gaps(net: StreetNetwork, node: int) -> np.ndarray:
    """Angles (rad) between the consecutive departure directions of the streets at ``node``."""
    dirs = np.array([_departure(net, i, node) for i in net.incident(node)])
    ang = np.sort(np.arctan2(dirs[:, 1], dirs[:, 0]))
    return np.diff(np.concatenate([ang, [ang[0] + 2 * np.pi]]))


def junction_flags(net: StreetNetwork) -> np.ndarray:
    """(N,) bool: whether each node is mapped as an intersection.

    Nodes where >= 3 streets meet are junctions; so is an L-corner, a node where exactly two
    streets meet and the road turns by more than ``CORNER_TURN_DEG``. Real AV2 maps have no
    mid-block lane that turns so much (``benchmarks/lane_shape_stats.py``: r50 mid-block centre
    lines turn 48.5 degrees at most, none above 60, while intersection lines reach 109), so the
    corner where two streets meet is mapped like the area where roads meet in AV2: its lanes are
    ``is_intersection`` segments, and OpenLane-V2's one-to-one chain merging stops there instead
    of joining the two streets into one L-shaped centre line (which no single polynomial follows).
    """
    degree = np.array([len(net.incident(i)) for i in range(len(net.nodes))])
    flags = degree >= 3
    for node in np.flatnonzero(degree == 2):
        flags[node] = np.pi - min(_gaps(net, node).min(), np.pi) > np.radians(CORNER_TURN_DEG)
    return flags


def node_radii(net: StreetNetwork, w: float) -> np.ndarray:
    """Distance (m) from each node at which its streets end and junction (or bend) connectors begin.

    Junctions (see `junction_flags`) leave room for the widest carriageway at the sharpest angle.
    A plain bend (two streets turning by ``theta`` <= ``CORNER_TURN_DEG``) ends its streets at the
    tangent points of a circular arc whose inner carriageway edge has radius
    ``BEND_INNER_RADIUS_M``: ``(BEND_INNER_RADIUS_M + hmax) tan(theta / 2)`` (the continuation
    lanes are offsets of that arc), plus 1 m so even a straight node has a short connector.
    """
    radii = np.zeros(len(net.nodes))
    junction = junction_flags(net)
    for node in range(len(net.nodes)):
        hmax = max(_half_width(net.streets[i], w) for i in net.incident(node))
        gaps = _gaps(net, node)
        if junction[node]:
            radii[node] = hmax / max(np.sin(min(gaps.min(), np.pi / 2)), 0.35) + 3.0
        else:
            turn = np.pi - min(gaps.min(), np.pi)
            radii[node] = 1.0 + (BEND_INNER_RADIUS_M + hmax) * np.tan(turn / 2)
    return radii


def build_city_map(
    net: StreetNetwork, style: CityStyle, terrain: Terrain, city_index: int, rng: np.random.Generator
) -> CityMap:
    """Lane segments, connectors, drivable areas, crossings, stop lines and curbs of a city."""
    w = style.lane_width_m
    lane_ids = _Ids((city_index + 1) * 10_000_000)
    area_ids = _Ids((city_index + 1) * 10_000_000 + 5_000_000)
    cross_ids = _Ids((city_index + 1) * 10_000_000 + 8_000_000)
    degree = np.array([len(net.incident(i)) for i in range(len(net.nodes))])
    junction = junction_flags(net)
    radii = node_radii(net, w)
    lanes: dict[int, Lane] = {}
    areas: dict[int, np.ndarray] = {}
    crossings: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    stop_lines: list[np.ndarray] = []
    curbs: list[np.ndarray] = []
    frames: list[StreetFrame] = []
    # ends[node] -> list of dicts for each street end at that node
    ends: dict[int, list[dict]] = {i: [] for i in range(len(net.nodes))}

    for si, st in enumerate(net.streets):
        g = _StreetGeom(st.centre)
        length = g.s[-1]
        a, b = radii[st.u], length - radii[st.v]
        if b - a < 20.0:
            raise RuntimeError(f"street {si} too short after trimming ({b - a:.1f} m); check city style")
        m, n = st.median_m, st.lanes
        half = m / 2 + n * w
        frames.append(StreetFrame(g.centre, g.s, g.n, a, b, half))
        pocket_len = min(35.0, 0.35 * (b - a))
        taper = 0.4 * pocket_len
        fwd_pocket = st.pockets and degree[st.v] >= 3
        bwd_pocket = st.pockets and degree[st.u] >= 3
        pieces = int(np.ceil((b - a) / MAX_SEGMENT_M))
        stations = list(a + (b - a) * np.arange(pieces + 1) / pieces)
        special = []
        if fwd_pocket:
            special += [b - pocket_len, b - pocket_len + taper]
        if bwd_pocket:
            special += [a + pocket_len, a + pocket_len - taper]
        stations = [x for x in stations if all(abs(x - y) > 3.0 for y in special) or x in (a, b)]
        stations = np.array(sorted(set(stations) | set(special)))

        def boundary(s0: float, s1: float, off_fn, forward: bool, spacing: float = BOUNDARY_SPACING_M,  # type: ignore[no-untyped-def]
                     g: _StreetGeom = g) -> np.ndarray:
            sv = np.linspace(s0, s1, max(2, int(np.ceil((s1 - s0) / spacing)) + 1))
            xy = g.at(sv, off_fn(sv))
            return _lift(xy if forward else xy[::-1], terrain)

        grid: dict[tuple[int, int, int], int] = {}  # (direction, lane k or -1 pocket, piece) -> id
        for direction in (1, -1):
            sign = -direction  # forward lanes lie right of the centre (negative left offset)
            has_pocket = fwd_pocket if direction == 1 else bwd_pocket
            p_start = (b - pocket_len) if direction == 1 else (a + pocket_len)
            for k in range(n):
                lo, ro = sign * (m / 2 + k * w), sign * (m / 2 + (k + 1) * w)
                for p in range(len(stations) - 1):
                    s0, s1 = stations[p], stations[p + 1]
                    fwd = direction == 1
                    left = boundary(s0, s1, lambda sv, o=lo: np.full_like(sv, o), fwd)
                    right = boundary(s0, s1, lambda sv, o=ro: np.full_like(sv, o), fwd)
                    in_pocket = has_pocket and (s0 >= p_start - 1e-6 if fwd else s1 <= p_start + 1e-6)
                    in_taper = in_pocket and (s0 < p_start + taper - 1e-6 if fwd else s1 > p_start - taper + 1e-6)
                    if k == 0:
                        if in_taper:
                            lmark, lpaint = "NONE", False
                        elif in_pocket:
                            lmark, lpaint = "SOLID_WHITE", True
                        elif m == 0:
                            lmark, lpaint = style.centre_mark, fwd
                        else:
                            lmark, lpaint = "SOLID_YELLOW", True
                    else:
                        lmark, lpaint = "DASHED_WHITE", False
                    rmark = "DASHED_WHITE" if k < n - 1 else style.edge_mark
                    lid = lane_ids()
                    lanes[lid] = Lane(
                        lid, left, right, lmark, rmark, False, paint_left=lpaint, paint_right=True,
                        dash_phase_m=(s0 - a) if fwd else (b - s1),
                    )
                    grid[(direction, k, p)] = lid
            if has_pocket:
                c0 = sign * (m / 2 + w / 2)

                def centre_off(sv, c0=c0, p_start=p_start, fwd=direction == 1, taper=taper):  # type: ignore[no-untyped-def]
                    x = (sv - p_start) / taper if fwd else (p_start - sv) / taper
                    return c0 * (1.0 - _smoothstep(x))

                for p in range(len(stations) - 1):
                    s0, s1 = stations[p], stations[p + 1]
                    fwd = direction == 1
                    if not (s0 >= p_start - 1e-6 if fwd else s1 <= p_start + 1e-6):
                        continue
                    taper_piece = s0 < p_start + taper - 1e-6 if fwd else s1 > p_start - taper + 1e-6
                    # travel-left boundary is on the centre side: offset c + w/2 forward, c - w/2 backward
                    left = boundary(s0, s1, lambda sv, f=centre_off, sg=sign: f(sv) - sg * w / 2, fwd, 2.0)
                    right = boundary(s0, s1, lambda sv, f=centre_off, sg=sign: f(sv) + sg * w / 2, fwd, 2.0)
                    lid = lane_ids()
                    lanes[lid] = Lane(
                        lid, left, right, "SOLID_YELLOW", "NONE" if taper_piece else "SOLID_WHITE", False,
                        paint_left=taper_piece, paint_right=False,
                    )
                    grid[(direction, -1, p)] = lid
        for direction in (1, -1):
            # links along the street and neighbours
            order = range(len(stations) - 1) if direction == 1 else range(len(stations) - 2, -1, -1)
            order = list(order)
            for k in [*range(n), -1]:
                chain = [grid[(direction, k, p)] for p in order if (direction, k, p) in grid]
                for x, y in itertools.pairwise(chain):
                    lanes[x].successors.append(y)
                    lanes[y].predecessors.append(x)
            pocket_chain = [p for p in order if (direction, -1, p) in grid]
            if pocket_chain:
                first = pocket_chain[0]
                prev_piece = order[order.index(first) - 1]
                src, dst = grid[(direction, 0, prev_piece)], grid[(direction, -1, first)]
                lanes[src].successors.append(dst)
                lanes[dst].predecessors.append(src)
            for p in order:
                for k in range(n):
                    lid = grid[(direction, k, p)]
                    if k > 0:
                        lanes[lid].left_neighbor = grid[(direction, k - 1, p)]
                    elif (direction, -1, p) in grid:
                        lanes[lid].left_neighbor = grid[(direction, -1, p)]
                    elif m == 0:
                        lanes[lid].left_neighbor = grid[(-direction, 0, p)]
                    if k < n - 1:
                        lanes[lid].right_neighbor = grid[(direction, k + 1, p)]
                if (direction, -1, p) in grid:
                    lanes[grid[(direction, -1, p)]].right_neighbor = grid[(direction, 0, p)]

        last = len(stations) - 2
        # street ends: incoming lanes ordered from the right (outermost first), outgoing likewise
        for node, at_u in ((st.v, False), (st.u, True)):
            in_dir, out_dir = (-1, 1) if at_u else (1, -1)
            in_piece, out_piece = (0, 0) if at_u else (last, last)
            station = a if at_u else b
            heading_in = -g.tangent(station) if at_u else g.tangent(station)
            ends[node].append(
                {
                    "street": si,
                    "in": [grid[(in_dir, k, in_piece)] for k in range(n - 1, -1, -1)],
                    "pocket": grid.get((in_dir, -1, in_piece)),
                    "out": [grid[(out_dir, k, out_piece)] for k in range(n - 1, -1, -1)],
                    "heading_in": heading_in,
                    "heading_out": -heading_in,
                    "station": station,
                    "at_u": at_u,
                    "geom": g,
                    "half": half,
                    "median": m,
                    "lanes": n,
                }
            )

        sv = np.linspace(a, b, max(2, int(np.ceil((b - a) / BOUNDARY_SPACING_M)) + 1))
        right_edge, left_edge = g.at(sv, np.full_like(sv, -half)), g.at(sv, np.full_like(sv, half))
        areas[area_ids()] = _lift(np.concatenate([right_edge, left_edge[::-1]]), terrain)
        curbs += [right_edge, left_edge]

    def connect(src: int, dst: int, h0: np.ndarray, h1: np.ndarray, bend: bool) -> None:
        """Add the junction (or bend) lane from the end of ``src`` to the start of ``dst``."""
        cid = lane_ids()
        s_lane, d_lane = lanes[src], lanes[dst]
        left = _connector(s_lane.left[-1, :2], d_lane.left[0, :2], h0, h1, terrain)
        right = _connector(s_lane.right[-1, :2], d_lane.right[0, :2], h0, h1, terrain)
        lanes[cid] = Lane(
            cid, left, right,
            s_lane.left_mark if bend else "NONE", s_lane.right_mark if bend else "NONE", not bend,
            successors=[dst], predecessors=[src],
            paint_left=s_lane.paint_left and bend, paint_right=s_lane.paint_right and bend, connector=True,
        )
        s_lane.successors.append(cid)
        d_lane.predecessors.append(cid)

    junctions = []
    for node in range(len(net.nodes)):
        node_ends = ends[node]
        if junction[node]:
            junctions.append(net.nodes[node])
        fed: dict[int, tuple[int, np.ndarray]] = {}  # departure lane -> (a feeding lane, its heading)
        for e_in in node_ends:
            movement: list[tuple[int, int, np.ndarray]] = []
            kinds: dict[str, dict] = {}
            for e_out in node_ends:
                if e_out["street"] == e_in["street"]:
                    continue
                h0, h1 = e_in["heading_in"], e_out["heading_out"]
                ang = float(np.arctan2(h0[0] * h1[1] - h0[1] * h1[0], h0 @ h1))
                n_in, n_out = len(e_in["in"]), len(e_out["out"])
                if degree[node] == 2 or abs(ang) < np.radians(35):
                    kinds["straight"] = e_out
                    movement += [(e_in["in"][i], e_out["out"][j], h1) for i, j in _straight_pairs(n_in, n_out)]
                elif abs(ang) > np.radians(150):
                    continue
                elif ang < 0:
                    kinds["right"] = e_out
                    movement.append((e_in["in"][0], e_out["out"][0], h1))
                else:
                    kinds["left"] = e_out
                    src = e_in["pocket"] if e_in["pocket"] is not None else e_in["in"][-1]
                    movement.append((src, e_out["out"][-1], h1))
            movement += _fill_unserved(e_in, kinds, {m[0] for m in movement})
            for src, dst, h1 in movement:
                fed.setdefault(dst, (src, e_in["heading_in"]))
                connect(src, dst, e_in["heading_in"], h1, not junction[node])
        for e_out in node_ends:  # departure lanes no movement reached: split off the neighbouring feed
            out = e_out["out"]
            served = [j for j, lid in enumerate(out) if lid in fed]
            for j, lid in enumerate(out):
                if lid not in fed and served:
                    src, h0 = fed[out[min(served, key=lambda x: abs(x - j))]]
                    connect(src, lid, h0, e_out["heading_out"], not junction[node])
        if degree[node] >= 3:
            for e in node_ends:
                _approach_paint(e, style, terrain, rng, crossings, cross_ids, stop_lines)
        poly, fillets = _junction_polygon(node_ends)
        areas[area_ids()] = _lift(poly, terrain)
        curbs += fillets
    return CityMap(lanes, areas, crossings, stop_lines, curbs, frames, np.array(junctions).reshape(-1, 2))


def _fill_unserved(e_in: dict, kinds: dict[str, dict], served: set[int]) -> list[tuple[int, int, np.ndarray]]:
    """Movements for approach lanes that got none (e.g. middle lanes of a T-junction stem): the right
    half of the approach turns right, the left half (and an unserved pocket) turns left, falling back
    to whatever departure exists."""
    extra = []
    lanes_in = list(e_in["in"]) + ([e_in["pocket"]] if e_in["pocket"] is not None else [])
    n_in = len(e_in["in"])
    for i, lid in enumerate(lanes_in):
        if lid in served:
            continue
        prefer = ("right", "straight", "left") if i < n_in / 2 else ("left", "straight", "right")
        kind = next((k for k in prefer if k in kinds), None)
        if kind is None:
            continue
        e_out = kinds[kind]
        n_out = len(e_out["out"])
        j = min(i, n_out - 1) if kind == "right" else max(0, n_out - 1 - (n_in - 1 - min(i, n_in - 1)))
        extra.append((lid, e_out["out"][j], e_out["heading_out"]))
    return extra


def _straight_pairs(n_in: int, n_out: int) -> list[tuple[int, int]]:
    """Lane-position mapping (indices from the right) for straight-on / continuing movements."""
    pairs = {(i, round(i * (n_out - 1) / max(n_in - 1, 1)) if n_in > 1 else 0) for i in range(n_in)}
    covered = {j for _, j in pairs}
    for j in range(n_out):
        if j not in covered:
            pairs.add((round(j * (n_in - 1) / max(n_out - 1, 1)) if n_out > 1 else 0, j))
    return sorted(pairs)


def _connector(p0: np.ndarray, p1: np.ndarray, h0: np.ndarray, h1: np.ndarray, terrain: Terrain) -> np.ndarray:
    chord = float(np.linalg.norm(p1 - p0))
    k = 0.38 * chord
    n = max(6, int(np.ceil(chord / 2.0)) + 1)
    return _lift(cubic_bezier(p0, p0 + k * h0, p1 - k * h1, p1, n), terrain)


def _approach_paint(e: dict, style: CityStyle, terrain: Terrain, rng: np.random.Generator,
                    crossings: dict[int, tuple[np.ndarray, np.ndarray]], cross_ids: _Ids,
                    stop_lines: list[np.ndarray]) -> None:
    """Pedestrian crossing and stop line on one junction approach."""
    g, half, station = e["geom"], e["half"], e["station"]
    inward = 1.0 if e["at_u"] else -1.0  # direction of increasing distance from the junction, in stations
    has_cross = rng.uniform() < style.crosswalk_probability
    if has_cross:
        s_near, s_far = station + inward * 1.0, station + inward * (1.0 + CROSSWALK_WIDTH_M)
        e1 = g.at(np.array([s_near, s_near]), np.array([-half, half]))
        e2 = g.at(np.array([s_far, s_far]), np.array([-half, half]))
        crossings[cross_ids()] = (_lift(e1, terrain), _lift(e2, terrain))
    if style.stop_lines:
        s_stop = station + inward * ((1.0 + CROSSWALK_WIDTH_M + 0.8) if has_cross else 0.6)
        m, n = e["median"], e["lanes"]
        w = (half - m / 2) / n
        # incoming lanes lie right of travel = left-offset sign: at u they travel backward (positive offsets)
        sign = 1.0 if e["at_u"] else -1.0
        inner = -sign * m / 2 if e["pocket"] is not None else sign * m / 2
        offs = np.array([sign * (m / 2 + n * w), inner])
        stop_lines.append(g.at(np.array([s_stop, s_stop]), offs))


def _junction_polygon(node_ends: list[dict]) -> tuple[np.ndarray, list[np.ndarray]]:
    """Junction drivable-area polygon (V, 2) and its curb fillets, from the incident street ends."""
    items = []
    for e in node_ends:
        g, half, station = e["geom"], e["half"], e["station"]
        u = e["heading_out"]
        # right / left of the outward direction
        right = g.at(np.array([station]), np.array([-half if e["at_u"] else half]))[0]
        left = g.at(np.array([station]), np.array([half if e["at_u"] else -half]))[0]
        items.append((np.arctan2(u[1], u[0]), right, left, u))
    items.sort(key=lambda t: t[0])
    poly: list[np.ndarray] = []
    fillets = []
    for i, (_, right, left, u) in enumerate(items):
        _, r_next, _, u_next = items[(i + 1) % len(items)]
        poly += [right, left]
        mat = np.stack([-u, u_next], axis=1)
        if abs(np.linalg.det(mat)) > 0.1:
            ab = np.linalg.solve(mat, r_next - left)
            ctrl = left - ab[0] * u if ab[0] > 0 and ab[1] > 0 else 0.5 * (left + r_next)
        else:
            ctrl = 0.5 * (left + r_next)
        curve = quadratic_bezier(left, ctrl, r_next, 8)
        fillets.append(curve)
        poly += list(curve[1:-1])
    return np.array(poly), fillets
