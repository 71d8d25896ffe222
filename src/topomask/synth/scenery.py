"""Static roadside objects (buildings, trees, street lights), fixed per city and location.

They are drawn from the city's own random stream, so a place looks the same on every visit:
this is what lets a model memorise locations that recur across logs (the geographic-overlap
effect). Objects are boxes: one row of an (M, 12) float64 array

    cx, cy (m, city), z0 (m, base height), yaw (rad), hx, hy (half extents, m), height (m),
    r, g, b (0-255), reflectivity (0-1), kind (see ``KIND_*``)

Objects never stand on a road: each candidate is rejected if it comes within the road's half
width plus the sidewalk of any street centre line.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .lanes import CityMap
from .styles import CityStyle
from .terrain import Terrain

KIND_PLAIN, KIND_BUILDING, KIND_FOLIAGE, KIND_GLASS, KIND_VEHICLE = 0, 1, 2, 3, 4
OBJECT_COLUMNS = 12


def box(cx: float, cy: float, z0: float, yaw: float, hx: float, hy: float, h: float,
        rgb: tuple[float, float, float], refl: float, kind: int) -> list[float]:
    return [cx, cy, z0, yaw, hx, hy, h, rgb[0], rgb[1], rgb[2], refl, float(kind)]


def make_scenery(cmap: CityMap, style: CityStyle, terrain: Terrain, rng: np.random.Generator) -> np.ndarray:
    """All static objects of a city, (M, 12)."""
    pts, half, owner = [], [], []
    for k, f in enumerate(cmap.streets):
        pts.append(f.centre)
        half.append(np.full(len(f.centre), f.half_width))
        owner.append(np.full(len(f.centre), k))
    tree = cKDTree(np.concatenate(pts))
    half_all, owner_all = np.concatenate(half), np.concatenate(owner)
    hmax = float(half_all.max())

    def clear(c: np.ndarray, radius: float, own: int, own_radius: float | None = None) -> bool:
        """Off every road: clear of its own street's carriageway and of other streets' sidewalks."""
        idx = tree.query_ball_point(c, radius + hmax + style.sidewalk_m)
        if not idx:
            return True
        d = np.linalg.norm(tree.data[idx] - c, axis=1)
        mine = owner_all[idx] == own
        r = np.where(mine, radius if own_radius is None else own_radius, radius)
        need = r + half_all[idx] + np.where(mine, 0.2, style.sidewalk_m)
        return bool(np.all(d > need))

    rows: list[list[float]] = []
    for k, f in enumerate(cmap.streets):
        t = np.gradient(f.centre, axis=0)
        for side in (-1.0, 1.0):
            s = f.a + rng.uniform(2.0, 8.0)
            pole_next = f.a + rng.uniform(5.0, 30.0)
            while s < f.b - 4.0:
                i = int(np.clip(np.searchsorted(f.s, s), 0, len(f.s) - 1))
                c0, nrm = f.centre[i], f.normals[i] * side
                yaw = float(np.arctan2(t[i, 1], t[i, 0]))
                edge = f.half_width + style.sidewalk_m
                u = rng.uniform()
                p_build = style.building_density / (style.building_density + style.tree_density + 1e-9)
                if u < p_build:
                    front, depth = rng.uniform(8.0, 20.0), rng.uniform(10.0, 24.0)
                    c = c0 + nrm * (edge + rng.uniform(1.0, 5.0) + depth / 2)
                    if clear(c, 0.5 * np.hypot(front, depth), k, depth / 2):
                        col = style.building_palette[int(rng.integers(len(style.building_palette)))]
                        col = tuple(float(np.clip(x * rng.uniform(0.85, 1.1), 0, 255)) for x in col)
                        h = rng.uniform(*style.building_height_m)
                        z0 = float(terrain.height(c[0], c[1])) - 1.0
                        rows.append(box(c[0], c[1], z0, yaw, front / 2, depth / 2, h + 1.0, col, 0.25, KIND_BUILDING))
                    s += front + rng.uniform(0.5, 10.0 / max(style.building_density, 0.05))
                else:
                    c = c0 + nrm * (edge - 0.9)
                    crown = rng.uniform(1.2, 2.2)
                    if clear(c, crown, k):
                        z0 = float(terrain.height(c[0], c[1]))
                        trunk = rng.uniform(1.8, 3.0)
                        rows.append(box(c[0], c[1], z0 - 0.3, 0.0, 0.15, 0.15, trunk + 0.5, (92, 70, 50), 0.2,
                                        KIND_PLAIN))
                        green = (rng.uniform(40, 80), rng.uniform(85, 130), rng.uniform(30, 60))
                        rows.append(box(c[0], c[1], z0 + trunk, rng.uniform(0, np.pi), crown, crown,
                                        rng.uniform(2.0, 4.5), green, 0.3, KIND_FOLIAGE))
                    s += rng.uniform(4.0, 10.0 / max(style.tree_density, 0.05))
                if s > pole_next:
                    j = int(np.clip(np.searchsorted(f.s, pole_next), 0, len(f.s) - 1))
                    p = f.centre[j] + f.normals[j] * side * (f.half_width + 0.6)
                    zp = float(terrain.height(p[0], p[1]))
                    if clear(p, 0.1, k):
                        rows.append(box(p[0], p[1], zp - 0.3, 0.0, 0.1, 0.1, 7.3, (120, 122, 125), 0.35,
                                        KIND_PLAIN))
                    pole_next += rng.uniform(28.0, 40.0)
    return np.asarray(rows, dtype=np.float64).reshape(-1, OBJECT_COLUMNS)
