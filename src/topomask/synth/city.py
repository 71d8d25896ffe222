"""One synthetic city: style, terrain, streets, HD map, lane graph, zones; texture and scenery on demand.

Each city lives in its own frame (like AV2 cities), its lattice centred at a random origin a few
kilometres from (0, 0). Every component draws from its own random stream
``default_rng([seed, component, city])``, so changing one never reshuffles another.
The validation and test zones are two rotated rectangles (each ~half the city), in the city frame,
for the geographically disjoint splits; a drive belongs to a zone when all of it lies inside.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .config import CITY_CODES, WorldConfig
from .lanes import CityMap, build_city_map
from .network import StreetNetwork, make_network
from .routes import LaneGraph
from .scenery import make_scenery
from .styles import CityStyle, sample_style
from .terrain import Terrain, make_terrain
from .texture import GroundTexture, build_texture

TEXTURE_MARGIN_M = 50.0
HEIGHT_GRID_RES_M = 2.0
HEIGHT_GRID_MARGIN_M = 320.0
STREAM_STYLE, STREAM_TERRAIN, STREAM_NETWORK, STREAM_MAP, STREAM_TEXTURE, STREAM_SCENERY = range(1, 7)


def city_group(index: int, n_cities: int, first_city: int = 0) -> int:
    """City group 0 / 1 / 2 of city ``index`` of a world of ``n_cities`` from ``first_city``, the analogues of
    AV2's PIT / MIA / REST, as equal as possible."""
    return min(2, (index - first_city) * 3 // n_cities)


@dataclass
class City:
    index: int
    code: str
    style: CityStyle
    terrain: Terrain
    network: StreetNetwork
    cmap: CityMap
    graph: LaneGraph
    origin: np.ndarray
    extent_m: float
    zones: dict[str, np.ndarray]  # "val" / "test" -> (4, 2) polygon, city metres
    seed: int
    texture_res: float
    _texture: GroundTexture | None = field(default=None, repr=False)
    _scenery: np.ndarray | None = field(default=None, repr=False)
    _height_grid: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    def rotate(self, local: np.ndarray) -> np.ndarray:
        """Lattice-local (P, 2) -> city frame."""
        c, s = np.cos(self.style.rotation_rad), np.sin(self.style.rotation_rad)
        return local @ np.array([[c, s], [-s, c]]) + self.origin

    @property
    def texture(self) -> GroundTexture:
        if self._texture is None:
            half = self.extent_m / 2 + TEXTURE_MARGIN_M + self.extent_m * self.style.node_jitter
            corner = self.rotate(np.array([[-half, -half]]))[0]
            rng = np.random.default_rng([self.seed, STREAM_TEXTURE, self.index])
            self._texture = build_texture(self.cmap, self.style, (corner[0], corner[1], self.style.rotation_rad),
                                          (2 * half, 2 * half), self.texture_res, rng)
        return self._texture

    @property
    def height_grid(self) -> tuple[np.ndarray, np.ndarray]:
        """Terrain z sampled every ``HEIGHT_GRID_RES_M`` over the city plus camera range: (grid (R, C), meta (3,))."""
        if self._height_grid is None:
            lo = self.network.nodes.min(axis=0) - HEIGHT_GRID_MARGIN_M
            hi = self.network.nodes.max(axis=0) + HEIGHT_GRID_MARGIN_M
            cols, rows = (np.ceil((hi - lo) / HEIGHT_GRID_RES_M)).astype(int) + 1
            xs = lo[0] + np.arange(cols) * HEIGHT_GRID_RES_M
            ys = lo[1] + np.arange(rows) * HEIGHT_GRID_RES_M
            grid = self.terrain.height(xs[None, :], ys[:, None])
            self._height_grid = (np.ascontiguousarray(grid), np.array([lo[0], lo[1], HEIGHT_GRID_RES_M]))
        return self._height_grid

    @property
    def scenery(self) -> np.ndarray:
        """Static objects (M, 12), see `scenery.py`."""
        if self._scenery is None:
            rng = np.random.default_rng([self.seed, STREAM_SCENERY, self.index])
            self._scenery = make_scenery(self.cmap, self.style, self.terrain, rng)
        return self._scenery

    def describe(self, n_cities: int, first_city: int = 0) -> dict:
        return {
            "index": self.index,
            "group": city_group(self.index, n_cities, first_city),
            "origin_m": self.origin.tolist(),
            "extent_m": self.extent_m,
            "style": self.style.to_dict(),
            "lane_segments": len(self.cmap.lanes),
            "junctions": len(self.cmap.junction_nodes),
        }


def build_city(cfg: WorldConfig, index: int) -> City:
    """Deterministically build city ``index`` of the world ``cfg`` (no texture / scenery yet)."""
    seed = cfg.seed
    style = sample_style(index, np.random.default_rng([seed, STREAM_STYLE, index]), cfg.lane_width_scale)
    terrain = make_terrain(np.random.default_rng([seed, STREAM_TERRAIN, index]), style.max_grade,
                           style.relief_wavelength_m)
    net_rng = np.random.default_rng([seed, STREAM_NETWORK, index])
    origin = net_rng.uniform(1000.0, 6000.0, size=2).round(1)
    net = make_network(style, cfg.city_extent_m, origin, net_rng)
    cmap = build_city_map(net, style, terrain, index, np.random.default_rng([seed, STREAM_MAP, index]))
    e = cfg.city_extent_m
    c, s = np.cos(style.rotation_rad), np.sin(style.rotation_rad)
    rot = np.array([[c, s], [-s, c]])

    def rect(u0: float, u1: float, v0: float, v1: float) -> np.ndarray:
        return np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]]) * e @ rot + origin

    zones = {"val": rect(-0.6, -0.02, -0.6, 0.1), "test": rect(0.02, 0.6, -0.1, 0.6)}
    return City(index, CITY_CODES[index], style, terrain, net, cmap, LaneGraph(cmap), origin, e, zones, seed,
                cfg.texture_resolution_m)
