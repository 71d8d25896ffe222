"""City styles: the knobs that make one synthetic city look and drive unlike another.

Six archetypes (cycled when more cities are asked for) span what differs between AV2's cities
(Pittsburgh's hills and narrow one-lane streets, Miami's flat multi-lane arterials with medians
and turn pockets, suburban curved streets without edge lines, ...). Each city draws its exact
values from its archetype's ranges with its own random stream, so two cities of one archetype
still differ.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class CityStyle:
    """One city's style. Lengths in metres, speeds in m/s, colours RGB 0-255."""

    archetype: str
    layout: str  # "grid" or "organic"
    block_m: float
    rotation_rad: float
    node_jitter: float  # node displacement, fraction of a block
    curvature: float  # lateral Bezier control offset, fraction of a street's length
    edge_removal: float  # share of interior streets removed (makes T-junctions and bends)
    lane_width_m: float
    arterial_lanes: int  # lanes per direction on arterial streets (1-3)
    arterial_every: int  # every n-th grid line is an arterial
    median_m: float  # painted median width on arterials (0: none)
    turn_pockets: bool
    centre_mark: str  # AV2 mark type between opposite directions
    edge_mark: str  # AV2 mark type at the road edge
    dash_m: float
    gap_m: float
    crosswalk_probability: float
    crosswalk_style: str  # "zebra" or "lines"
    stop_lines: bool
    max_grade: float  # terrain Lipschitz bound (0.08 = 8 %)
    relief_wavelength_m: float
    speed_mps: float
    sidewalk_m: float
    building_density: float  # buildings per 10 m of street side
    building_height_m: tuple[float, float]
    tree_density: float  # trees per 10 m of street side
    asphalt_rgb: tuple[int, int, int]
    ground_rgb: tuple[int, int, int]
    sidewalk_rgb: tuple[int, int, int]
    building_palette: tuple[tuple[int, int, int], ...]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _rgb(rng: np.random.Generator, base: tuple[int, int, int], spread: int) -> tuple[int, int, int]:
    common = int(rng.integers(-spread, spread + 1))
    tint = rng.integers(-(spread // 4), spread // 4 + 1, size=3)
    return tuple(int(np.clip(c + common + t, 0, 255)) for c, t in zip(base, tint))  # type: ignore[return-value]


ARCHETYPES = ("downtown_grid", "hilly_grid", "suburban_organic", "arterial_boulevard", "old_town_organic", "mixed_grid")


def sample_style(city_index: int, rng: np.random.Generator, lane_width_scale: float) -> CityStyle:
    """Draw the style of city ``city_index`` (archetype ``city_index % 6``) from ``rng``."""
    arch = ARCHETYPES[city_index % len(ARCHETYPES)]
    rot = _u(rng, -np.pi / 4, np.pi / 4)
    warm = ((176, 160, 140), (150, 140, 130), (190, 180, 160), (120, 110, 105), (200, 190, 175))
    cool = ((140, 150, 160), (170, 175, 180), (110, 115, 125), (200, 200, 205), (95, 100, 110))
    bright = ((235, 225, 205), (240, 240, 235), (225, 200, 175), (210, 230, 235), (245, 220, 200))
    common: dict[str, Any] = {"archetype": arch, "rotation_rad": rot}
    if arch == "downtown_grid":
        s = dict(
            layout="grid", block_m=_u(rng, 80, 95), node_jitter=0.02, curvature=0.0, edge_removal=0.08,
            lane_width_m=_u(rng, 3.2, 3.4), arterial_lanes=2, arterial_every=2, median_m=0.0, turn_pockets=False,
            centre_mark="DOUBLE_SOLID_YELLOW", edge_mark="SOLID_WHITE", dash_m=3.0, gap_m=9.0,
            crosswalk_probability=0.9, crosswalk_style="zebra", stop_lines=True, max_grade=0.02,
            relief_wavelength_m=400.0, speed_mps=_u(rng, 8.0, 10.0), sidewalk_m=4.0, building_density=0.45,
            building_height_m=(12.0, 45.0), tree_density=0.08, asphalt_rgb=_rgb(rng, (78, 78, 80), 6),
            ground_rgb=_rgb(rng, (150, 148, 140), 8), sidewalk_rgb=_rgb(rng, (175, 172, 165), 8),
            building_palette=cool,
        )
    elif arch == "hilly_grid":
        s = dict(
            layout="grid", block_m=_u(rng, 95, 120), node_jitter=0.06, curvature=0.03, edge_removal=0.15,
            lane_width_m=_u(rng, 3.1, 3.3), arterial_lanes=1, arterial_every=3, median_m=0.0, turn_pockets=False,
            centre_mark="SOLID_YELLOW", edge_mark="NONE", dash_m=3.0, gap_m=9.0,
            crosswalk_probability=0.6, crosswalk_style="lines", stop_lines=True, max_grade=0.08,
            relief_wavelength_m=260.0, speed_mps=_u(rng, 7.0, 9.0), sidewalk_m=2.5, building_density=0.35,
            building_height_m=(6.0, 14.0), tree_density=0.25, asphalt_rgb=_rgb(rng, (70, 70, 74), 6),
            ground_rgb=_rgb(rng, (86, 112, 62), 10), sidewalk_rgb=_rgb(rng, (160, 156, 150), 8),
            building_palette=warm,
        )
    elif arch == "suburban_organic":
        s = dict(
            layout="organic", block_m=_u(rng, 120, 150), node_jitter=0.22, curvature=0.12, edge_removal=0.2,
            lane_width_m=_u(rng, 3.6, 3.8), arterial_lanes=1, arterial_every=2, median_m=0.0, turn_pockets=False,
            centre_mark="DASHED_YELLOW", edge_mark="NONE", dash_m=3.0, gap_m=9.0,
            crosswalk_probability=0.25, crosswalk_style="lines", stop_lines=False, max_grade=0.04,
            relief_wavelength_m=320.0, speed_mps=_u(rng, 10.0, 12.0), sidewalk_m=1.8, building_density=0.12,
            building_height_m=(4.0, 8.0), tree_density=0.35, asphalt_rgb=_rgb(rng, (90, 88, 86), 6),
            ground_rgb=_rgb(rng, (96, 130, 66), 10), sidewalk_rgb=_rgb(rng, (185, 180, 170), 8),
            building_palette=bright,
        )
    elif arch == "arterial_boulevard":
        s = dict(
            layout="grid", block_m=_u(rng, 140, 160), node_jitter=0.02, curvature=0.0, edge_removal=0.1,
            lane_width_m=_u(rng, 3.5, 3.7), arterial_lanes=3, arterial_every=2, median_m=3.6, turn_pockets=True,
            centre_mark="DOUBLE_SOLID_YELLOW", edge_mark="SOLID_WHITE", dash_m=3.0, gap_m=9.0,
            crosswalk_probability=0.7, crosswalk_style="zebra", stop_lines=True, max_grade=0.006,
            relief_wavelength_m=500.0, speed_mps=_u(rng, 12.0, 14.0), sidewalk_m=3.0, building_density=0.2,
            building_height_m=(5.0, 25.0), tree_density=0.3, asphalt_rgb=_rgb(rng, (98, 96, 92), 6),
            ground_rgb=_rgb(rng, (120, 140, 80), 10), sidewalk_rgb=_rgb(rng, (200, 196, 186), 8),
            building_palette=bright,
        )
    elif arch == "old_town_organic":
        s = dict(
            layout="organic", block_m=_u(rng, 75, 90), node_jitter=0.18, curvature=0.1, edge_removal=0.3,
            lane_width_m=_u(rng, 2.9, 3.1), arterial_lanes=1, arterial_every=4, median_m=0.0, turn_pockets=False,
            centre_mark="DOUBLE_SOLID_YELLOW", edge_mark="SOLID_WHITE", dash_m=2.0, gap_m=4.0,
            crosswalk_probability=0.5, crosswalk_style="zebra", stop_lines=False, max_grade=0.06,
            relief_wavelength_m=220.0, speed_mps=_u(rng, 6.5, 8.0), sidewalk_m=2.0, building_density=0.55,
            building_height_m=(7.0, 16.0), tree_density=0.05, asphalt_rgb=_rgb(rng, (64, 62, 62), 6),
            ground_rgb=_rgb(rng, (140, 120, 96), 10), sidewalk_rgb=_rgb(rng, (168, 150, 128), 8),
            building_palette=warm,
        )
    else:  # mixed_grid
        s = dict(
            layout="grid", block_m=_u(rng, 105, 125), node_jitter=0.08, curvature=0.04, edge_removal=0.12,
            lane_width_m=_u(rng, 3.4, 3.6), arterial_lanes=2, arterial_every=2, median_m=3.4, turn_pockets=True,
            centre_mark="DOUBLE_SOLID_YELLOW", edge_mark="SOLID_WHITE", dash_m=3.0, gap_m=6.0,
            crosswalk_probability=0.5, crosswalk_style="lines", stop_lines=True, max_grade=0.03,
            relief_wavelength_m=300.0, speed_mps=_u(rng, 9.0, 11.0), sidewalk_m=2.5, building_density=0.25,
            building_height_m=(5.0, 20.0), tree_density=0.2, asphalt_rgb=_rgb(rng, (84, 84, 86), 6),
            ground_rgb=_rgb(rng, (104, 126, 72), 10), sidewalk_rgb=_rgb(rng, (178, 176, 170), 8),
            building_palette=cool,
        )
    s["lane_width_m"] = float(s["lane_width_m"]) * lane_width_scale
    if s["median_m"] > 0:
        s["median_m"] = s["lane_width_m"]
    return CityStyle(**common, **s)
