"""Street network of one city: intersections (nodes) joined by streets (curved polylines).

A jittered, rotated lattice of nodes is joined to its lattice neighbours; a share of interior
streets is then removed (keeping the graph connected and every node on >= 2 streets), which
turns 4-way crossings into T-junctions and two-street nodes (straight on, gentle bends, or
L-corners, which `lanes.junction_flags` maps as intersections). ``organic`` styles jitter the nodes strongly
and bend the streets (quadratic Bezier); ``grid`` styles stay nearly straight. Every ``n``-th
lattice line is an arterial (more lanes, optional median with turn pockets).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import quadratic_bezier, resample_spacing
from .styles import CityStyle


@dataclass
class Street:
    """A two-way street from node ``u`` to node ``v``: ``centre`` (P, 2) city metres, ~1 m spacing."""

    u: int
    v: int
    centre: np.ndarray
    lanes: int  # lanes per direction
    median_m: float
    pockets: bool


@dataclass
class StreetNetwork:
    nodes: np.ndarray  # (N, 2) city metres
    streets: list[Street]

    def incident(self, node: int) -> list[int]:
        return [i for i, s in enumerate(self.streets) if node in (s.u, s.v)]


def _connected(n_nodes: int, edges: list[tuple[int, int]]) -> bool:
    adj: dict[int, list[int]] = {i: [] for i in range(n_nodes)}
    for a, b in edges:
        adj[a].append(b)
        adj[b].append(a)
    seen = {0}
    stack = [0]
    while stack:
        for nb in adj[stack.pop()]:
            if nb not in seen:
                seen.add(nb)
                stack.append(nb)
    return len(seen) == n_nodes


def make_network(style: CityStyle, extent_m: float, origin: np.ndarray, rng: np.random.Generator) -> StreetNetwork:
    """Build the street network of a city whose lattice spans ``extent_m`` around ``origin``."""
    n = max(3, round(extent_m / style.block_m) + 1)
    step = extent_m / (n - 1)
    ij = np.array([(i, j) for j in range(n) for i in range(n)], dtype=np.float64)
    local = (ij - (n - 1) / 2.0) * step
    interior = (ij[:, 0] > 0) & (ij[:, 0] < n - 1) & (ij[:, 1] > 0) & (ij[:, 1] < n - 1)
    jitter = rng.uniform(-1, 1, size=local.shape) * style.node_jitter * step
    local = local + jitter * np.where(interior, 1.0, 0.5)[:, None]
    c, s = np.cos(style.rotation_rad), np.sin(style.rotation_rad)
    nodes = local @ np.array([[c, s], [-s, c]]) + origin

    def idx(i: int, j: int) -> int:
        return j * n + i

    edges: list[tuple[int, int, int]] = []  # (a, b, lattice line index)
    for j in range(n):
        for i in range(n - 1):
            edges.append((idx(i, j), idx(i + 1, j), j))
    for i in range(n):
        for j in range(n - 1):
            edges.append((idx(i, j), idx(i, j + 1), i))
    perimeter = {k for k, (a, b, _) in enumerate(edges) if not (interior[a] or interior[b]) and _on_border(ij, a, b, n)}
    degree = np.zeros(len(nodes), dtype=int)
    for a, b, _ in edges:
        degree[a] += 1
        degree[b] += 1
    keep = [True] * len(edges)
    for k in rng.permutation(len(edges)):
        a, b, _ = edges[k]
        if k in perimeter or rng.uniform() >= style.edge_removal or degree[a] <= 2 or degree[b] <= 2:
            continue
        trial = [(e[0], e[1]) for m, e in enumerate(edges) if keep[m] and m != k]
        if _connected(len(nodes), trial):
            keep[k] = False
            degree[a] -= 1
            degree[b] -= 1

    streets = []
    for k, (a, b, line) in enumerate(edges):
        if not keep[k]:
            continue
        pa, pb = nodes[a], nodes[b]
        d = pb - pa
        length = float(np.linalg.norm(d))
        perp = np.array([-d[1], d[0]]) / length
        bend = float(np.clip(rng.normal(0.0, 1.0), -1.5, 1.5)) * style.curvature * length
        ctrl = 0.5 * (pa + pb) + bend * perp
        centre = resample_spacing(quadratic_bezier(pa, ctrl, pb, 64), 1.0)
        arterial = line % style.arterial_every == 0
        lanes = style.arterial_lanes if arterial else 1
        median = style.median_m if arterial and lanes > 1 else 0.0
        streets.append(Street(a, b, centre, lanes, median, style.turn_pockets and median > 0))
    return StreetNetwork(nodes=nodes, streets=streets)


def _on_border(ij: np.ndarray, a: int, b: int, n: int) -> bool:
    """Whether lattice edge a-b runs along the lattice border (kept: the city has a ring road)."""
    ia, ja = ij[a]
    ib, jb = ij[b]
    return (ia == ib and ia in (0, n - 1)) or (ja == jb and ja in (0, n - 1))
