"""Configuration of the synthetic world: presets, validation and the cache key.

Every quantity is in metres, seconds or pixels as its name says. A config is a frozen
dataclass tree; `config_hash` hashes its canonical JSON (plus the generator version), so two
runs with the same seed and config share one cache folder.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

#: Bump when the generator's output changes for the same config (invalidates caches).
GENERATOR_VERSION = "4"

#: Version of the traffic-element generator (`traffic.py`); enters the cache key only when
#: ``WorldConfig.traffic_elements`` is on, so lane-only worlds keep their hash and bytes.
TE_VERSION = "1"

#: Three-letter city codes, in the style of AV2's PIT / MIA / ATX / PAO / WDC / DTW.
CITY_CODES = ("AVN", "BRK", "CDR", "DLM", "EST", "FRN", "GLN", "HRB", "IVR", "JNP", "KLM", "LRS")

MIN_IMAGE_SHORT_SIDE_PX = 32


@dataclass(frozen=True)
class CameraConfig:
    """Ring-camera rig. ``scale`` multiplies AV2's native 2048 x 1550 resolution and focal lengths."""

    scale: float = 1.0 / 16.0
    jpeg_quality: int = 90


@dataclass(frozen=True)
class LidarConfig:
    """Spinning multi-beam LiDAR (one unit, mounted like AV2's ``up_lidar``)."""

    beams: int = 32
    azimuth_steps: int = 540
    max_range_m: float = 200.0
    min_elevation_deg: float = -25.0
    max_elevation_deg: float = 15.0


@dataclass(frozen=True)
class WorldConfig:
    """The whole synthetic world: cities, drives and sensors.

    ``lane_width_scale`` multiplies every city's style lane width (1.0 keeps the styles'
    3.0-3.8 m); ``city_extent_m`` is the side of the square each city's street network covers.
    ``traffic_elements`` adds traffic lights and road signs (`traffic.py`) and their per-keyframe
    front-camera boxes (``<log>/topomask_traffic_elements.json``); off, the world is the lane-only one.
    ``first_city`` is the index of the world's first city: its cities are ``first_city .. first_city +
    n_cities - 1``, each with the code, archetype (index mod 6) and random streams of that index. A world
    with ``first_city=6`` and 6 cities (GLN .. LRS) shares no city, road network, drive or lane id with the
    default one (AVN .. FRN), only the six archetypes' ranges: the synthetic pre-training world.
    """

    preset: str = "default"
    seed: int = 0
    n_cities: int = 6
    logs_per_city: int = 8
    keyframes_per_log: int = 32
    keyframe_interval_s: float = 0.5
    city_extent_m: float = 440.0
    lane_width_scale: float = 1.0
    revisit_probability: float = 0.5
    zone_log_fraction: float = 0.3
    map_crop_radius_m: float = 120.0
    ground_height_margin_m: float = 40.0
    texture_resolution_m: float = 0.1
    workers: int = 2
    camera: CameraConfig = field(default_factory=CameraConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    traffic_elements: bool = False
    first_city: int = 0

    def to_dict(self) -> dict[str, Any]:
        """The config as a dict; ``traffic_elements`` only when on and ``first_city`` only when not 0, so a
        lane-only world from city 0's ``world.json`` and cache key are byte-identical to those of worlds generated
        before the fields existed."""
        d = dataclasses.asdict(self)
        if not self.traffic_elements:
            d.pop("traffic_elements")
        if self.first_city == 0:
            d.pop("first_city")
        return d

    @property
    def city_indices(self) -> range:
        """The indices of the world's cities (into :data:`CITY_CODES`)."""
        return range(self.first_city, self.first_city + self.n_cities)


PRESETS: dict[str, dict[str, Any]] = {
    "default": {},
    "tiny": {
        "n_cities": 3,
        "logs_per_city": 2,
        "keyframes_per_log": 6,
        "city_extent_m": 300.0,
        "map_crop_radius_m": 80.0,
    },
}


def _require(ok: bool, name: str, valid: str, value: Any) -> None:
    if not ok:
        raise ValueError(f"synthetic world: parameter {name}={value!r} is out of range; valid: {valid}")


def validate(cfg: WorldConfig) -> WorldConfig:
    """Fail fast on a bad config, naming the parameter and its valid range. Returns ``cfg``."""
    _require(cfg.preset in PRESETS, "preset", f"one of {sorted(PRESETS)}", cfg.preset)
    _require(isinstance(cfg.seed, int) and cfg.seed >= 0, "seed", "an integer >= 0", cfg.seed)
    _require(
        3 <= cfg.n_cities <= len(CITY_CODES),
        "n_cities",
        f"3..{len(CITY_CODES)} (three city groups are needed for the far folds)",
        cfg.n_cities,
    )
    _require(
        isinstance(cfg.first_city, int) and 0 <= cfg.first_city <= len(CITY_CODES) - cfg.n_cities,
        "first_city",
        f"an integer in 0..{len(CITY_CODES) - cfg.n_cities} (first_city + n_cities <= {len(CITY_CODES)} city codes)",
        cfg.first_city,
    )
    _require(cfg.logs_per_city >= 1, "logs_per_city", ">= 1", cfg.logs_per_city)
    _require(2 <= cfg.keyframes_per_log <= 200, "keyframes_per_log", "2..200", cfg.keyframes_per_log)
    _require(0.05 <= cfg.keyframe_interval_s <= 2.0, "keyframe_interval_s", "0.05..2.0 s", cfg.keyframe_interval_s)
    _require(200.0 <= cfg.city_extent_m <= 1500.0, "city_extent_m", "200..1500 m", cfg.city_extent_m)
    _require(
        0.7 <= cfg.lane_width_scale <= 1.5,
        "lane_width_scale",
        "0.7..1.5 (lane widths 2.1..5.7 m; a negative or zero width is not a lane)",
        cfg.lane_width_scale,
    )
    _require(0.0 <= cfg.revisit_probability <= 1.0, "revisit_probability", "0..1", cfg.revisit_probability)
    _require(0.0 <= cfg.zone_log_fraction <= 1.0, "zone_log_fraction", "0..1", cfg.zone_log_fraction)
    _require(30.0 <= cfg.map_crop_radius_m <= 400.0, "map_crop_radius_m", "30..400 m", cfg.map_crop_radius_m)
    _require(
        5.0 <= cfg.ground_height_margin_m <= 400.0, "ground_height_margin_m", "5..400 m", cfg.ground_height_margin_m
    )
    _require(
        0.05 <= cfg.texture_resolution_m <= 0.25, "texture_resolution_m", "0.05..0.25 m", cfg.texture_resolution_m
    )
    _require(cfg.workers >= 1, "workers", ">= 1", cfg.workers)
    _require(isinstance(cfg.traffic_elements, bool), "traffic_elements", "true or false", cfg.traffic_elements)
    short_side = round(1550 * cfg.camera.scale)
    _require(
        short_side >= MIN_IMAGE_SHORT_SIDE_PX and cfg.camera.scale <= 1.0,
        "camera.scale",
        f"{MIN_IMAGE_SHORT_SIDE_PX / 1550:.4f}..1.0 (image short side >= {MIN_IMAGE_SHORT_SIDE_PX} px; "
        f"{cfg.camera.scale} gives {short_side} px)",
        cfg.camera.scale,
    )
    _require(50 <= cfg.camera.jpeg_quality <= 100, "camera.jpeg_quality", "50..100", cfg.camera.jpeg_quality)
    _require(4 <= cfg.lidar.beams <= 128, "lidar.beams", "4..128", cfg.lidar.beams)
    _require(90 <= cfg.lidar.azimuth_steps <= 4096, "lidar.azimuth_steps", "90..4096", cfg.lidar.azimuth_steps)
    _require(150.0 <= cfg.lidar.max_range_m <= 300.0, "lidar.max_range_m", "150..300 m", cfg.lidar.max_range_m)
    _require(
        -60.0 <= cfg.lidar.min_elevation_deg < cfg.lidar.max_elevation_deg <= 45.0,
        "lidar.min_elevation_deg/max_elevation_deg",
        "-60 <= min < max <= 45 degrees",
        (cfg.lidar.min_elevation_deg, cfg.lidar.max_elevation_deg),
    )
    return cfg


def make_config(preset: str = "default", seed: int = 0, **overrides: Any) -> WorldConfig:
    """Build a validated config from a preset name, a seed and field overrides.

    ``camera`` / ``lidar`` overrides may be dicts of their fields.
    """
    if preset not in PRESETS:
        raise ValueError(f"synthetic world: parameter preset={preset!r} is out of range; valid: {sorted(PRESETS)}")
    values: dict[str, Any] = {**PRESETS[preset], **overrides}
    for key, cls in (("camera", CameraConfig), ("lidar", LidarConfig)):
        if isinstance(values.get(key), dict):
            values[key] = cls(**values[key])
    return validate(WorldConfig(preset=preset, seed=seed, **values))


def config_hash(cfg: WorldConfig) -> str:
    """16-hex-digit cache key of ``cfg`` (worker count excluded: it does not change the output).

    With ``traffic_elements`` off the hashed document is the one of generator version 4 before traffic
    elements existed (the field is left out by ``to_dict``), so lane-only worlds keep their hash; on, the
    field and ``TE_VERSION`` enter it.
    """
    d = cfg.to_dict()
    d.pop("workers")
    doc: dict[str, Any] = {"generator": GENERATOR_VERSION, "config": d}
    if cfg.traffic_elements:
        doc["traffic_elements_version"] = TE_VERSION
    blob = json.dumps(doc, sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:16]
