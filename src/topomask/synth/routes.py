"""Drives: ego routes along the lane graph, speed profiles, poses, and other traffic.

The ego follows lane centre lines through successors (random turns at junctions). Its speed
is the city's cruising speed capped by lateral acceleration (v <= sqrt(a_lat / kappa), a_lat
= 2 m/s^2) and smoothed to |a| <= 1.5 m/s^2, as a human driver slows for turns. The ego frame
is levelled on the terrain (pitch and roll from the ground normal), 0.33 m above the ground.
Other vehicles drive their own random lane paths at 60-100 % of the cruising speed; any that
would come within 8 m of the ego or 7 m of an earlier vehicle at a keyframe is dropped
(no collisions, no vehicle parked inside the ego).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import arc_length, point_in_polygon, resample
from .lanes import CityMap
from .scenery import KIND_GLASS, KIND_VEHICLE, OBJECT_COLUMNS, box
from .sensors import EGO_HEIGHT_M
from .terrain import Terrain

A_LAT = 2.0
A_LON = 1.5


class LaneGraph:
    """Dense lane centre lines (1 m spacing, (P, 3) city metres) and successor links of a city map."""

    def __init__(self, cmap: CityMap) -> None:
        self.cmap = cmap
        self.centres: dict[int, np.ndarray] = {}
        for lid, lane in cmap.lanes.items():
            n = max(2, int(np.ceil(arc_length(lane.left[:, :2])[-1])) + 1)
            self.centres[lid] = 0.5 * (resample(lane.left, n) + resample(lane.right, n))
        self.ids = np.array(sorted(cmap.lanes))
        self.street_ids = np.array([i for i in self.ids if not cmap.lanes[i].is_intersection])

    def successors(self, lid: int) -> list[int]:
        return [s for s in self.cmap.lanes[lid].successors if s in self.cmap.lanes]

    def inside(self, lid: int, polygon: np.ndarray | None) -> bool:
        return polygon is None or bool(point_in_polygon(self.centres[lid][:, :2], polygon).all())


def plan_route(graph: LaneGraph, rng: np.random.Generator, start: int, min_length: float,
               polygon: np.ndarray | None = None) -> list[int] | None:
    """Random successor walk from lane ``start`` until ``min_length`` m; None if it leaves ``polygon``."""
    if not graph.inside(start, polygon):
        return None
    lanes, length = [start], 0.0
    while length < min_length:
        options = [s for s in graph.successors(lanes[-1]) if graph.inside(s, polygon)]
        if not options:
            return None
        lanes.append(int(options[int(rng.integers(len(options)))]))
        length += arc_length(graph.centres[lanes[-1]][:, :2])[-1]
    return lanes


def route_path(graph: LaneGraph, lanes: list[int]) -> np.ndarray:
    """The route's centre line (P, 3), 1 m spacing."""
    pts = np.concatenate([graph.centres[lanes[0]]] + [graph.centres[lid][1:] for lid in lanes[1:]])
    n = max(2, int(np.ceil(arc_length(pts[:, :2])[-1])) + 1)
    return resample(pts, n)


def speed_profile(path: np.ndarray, v_target: float, v0: float) -> np.ndarray:
    """Speed (m/s) at each path point (1 m spacing): curvature-capped, acceleration-limited."""
    d = np.gradient(path[:, :2], axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    kappa = np.abs(np.gradient(heading)) / np.maximum(np.linalg.norm(d, axis=1), 1e-6)
    kappa = np.convolve(kappa, np.ones(5) / 5, mode="same")
    v = np.minimum(v_target, np.sqrt(A_LAT / np.maximum(kappa, 1e-6)))
    ds = np.maximum(np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1), 1e-6)
    v[0] = min(v[0], v0)
    for i in range(1, len(v)):
        v[i] = min(v[i], np.sqrt(v[i - 1] ** 2 + 2 * A_LON * ds[i - 1]))
    for i in range(len(v) - 2, -1, -1):
        v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2 * A_LON * ds[i]))
    return np.maximum(v, 0.3)


@dataclass
class Trajectory:
    """Ego poses at ``times_s`` (T,): ``translation`` (T, 3) and ``rotation`` (T, 3, 3), ego->city."""

    times_s: np.ndarray
    translation: np.ndarray
    rotation: np.ndarray
    speed: np.ndarray


def ego_frame(terrain: Terrain, xy: np.ndarray, heading: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ego translation (T, 3) and rotation (T, 3, 3) levelled on the terrain at ``xy`` facing ``heading``."""
    gx, gy = terrain.gradient(xy[:, 0], xy[:, 1])
    up = np.stack([-gx, -gy, np.ones_like(gx)], axis=1)
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    fwd = np.stack([np.cos(heading), np.sin(heading), np.zeros_like(heading)], axis=1)
    left = np.cross(up, fwd)
    left /= np.linalg.norm(left, axis=1, keepdims=True)
    fwd = np.cross(left, up)
    R = np.stack([fwd, left, up], axis=2)
    z = terrain.height(xy[:, 0], xy[:, 1])
    t = np.concatenate([xy, z[:, None]], axis=1) + up * EGO_HEIGHT_M
    return t, R


def drive(path: np.ndarray, terrain: Terrain, v_target: float, v0: float, times_s: np.ndarray) -> Trajectory:
    """Integrate the speed profile along ``path`` and sample poses at ``times_s`` (start at 0)."""
    v = speed_profile(path, v_target, v0)
    s_path = arc_length(path[:, :2])
    dt = 0.01
    t_grid = np.arange(0.0, times_s[-1] + dt, dt)
    s = np.zeros(len(t_grid))
    for i in range(1, len(t_grid)):
        s[i] = s[i - 1] + np.interp(s[i - 1], s_path, v) * dt
    if s[-1] > s_path[-1] - 2.0:
        raise RuntimeError("route too short for the drive; plan a longer route")
    s_t = np.interp(times_s, t_grid, s)
    xy = np.stack([np.interp(s_t, s_path, path[:, 0]), np.interp(s_t, s_path, path[:, 1])], axis=1)
    d = np.gradient(path[:, :2], axis=0)
    hx = np.interp(s_t, s_path, d[:, 0])
    hy = np.interp(s_t, s_path, d[:, 1])
    trans, rot = ego_frame(terrain, xy, np.arctan2(hy, hx))
    return Trajectory(times_s, trans, rot, np.interp(s_t, s_path, v))


def vehicle_boxes(xy: np.ndarray, heading: float, terrain: Terrain,
                  rgb: tuple[float, float, float]) -> list[list[float]]:
    """A car as two boxes (body, glass cabin): 4.6 x 1.85 m, 1.5 m tall, on the ground at ``xy``."""
    z = float(terrain.height(xy[0], xy[1]))
    c, s = np.cos(heading), np.sin(heading)
    cab = xy + np.array([c, s]) * -0.3
    return [
        box(xy[0], xy[1], z + 0.2, heading, 2.3, 0.925, 0.8, rgb, 0.3, KIND_VEHICLE),
        box(cab[0], cab[1], z + 1.0, heading, 1.3, 0.85, 0.55, rgb, 0.1, KIND_GLASS),
    ]


def traffic(graph: LaneGraph, terrain: Terrain, rng: np.random.Generator, ego_xy: np.ndarray,
            times_s: np.ndarray, count: int, v_cruise: float) -> list[np.ndarray]:
    """Other vehicles near the route: a (M, 12) object array per keyframe time."""
    centres = np.array([graph.centres[i][len(graph.centres[i]) // 2, :2] for i in graph.street_ids])
    d = np.min(np.linalg.norm(centres[:, None] - ego_xy[None, ::4], axis=2), axis=1)
    near = graph.street_ids[d < 90.0]
    tracks: list[np.ndarray] = []
    headings: list[np.ndarray] = []
    colours = []
    for _ in range(count * 3):
        if len(tracks) >= count or len(near) == 0:
            break
        start = int(near[int(rng.integers(len(near)))])
        speed = v_cruise * rng.uniform(0.6, 1.0)
        lanes = plan_route(graph, rng, start, speed * times_s[-1] + 10.0)
        if lanes is None:
            continue
        path = route_path(graph, lanes)
        s_path = arc_length(path[:, :2])
        s0 = rng.uniform(0.0, min(5.0, s_path[-1]))
        s_t = np.minimum(s0 + speed * times_s, s_path[-1])
        xy = np.stack([np.interp(s_t, s_path, path[:, 0]), np.interp(s_t, s_path, path[:, 1])], axis=1)
        if np.min(np.linalg.norm(xy - ego_xy, axis=1)) < 8.0:
            continue
        if any(np.min(np.linalg.norm(xy - other, axis=1)) < 7.0 for other in tracks):
            continue
        dp = np.gradient(path[:, :2], axis=0)
        tracks.append(xy)
        headings.append(np.arctan2(np.interp(s_t, s_path, dp[:, 1]), np.interp(s_t, s_path, dp[:, 0])))
        palette = ((200, 200, 205), (30, 30, 35), (150, 20, 25), (40, 60, 120), (120, 125, 130), (230, 230, 225))
        base = palette[int(rng.integers(len(palette)))]
        colours.append(tuple(float(np.clip(c * rng.uniform(0.85, 1.1), 0, 255)) for c in base))
    frames = []
    for k in range(len(times_s)):
        rows: list[list[float]] = []
        for xy, hd, col in zip(tracks, headings, colours):
            rows += vehicle_boxes(xy[k], float(hd[k]), terrain, col)
        frames.append(np.asarray(rows, np.float64).reshape(-1, OBJECT_COLUMNS))
    return frames
