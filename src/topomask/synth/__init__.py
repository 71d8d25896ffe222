"""Embedded synthetic world: multi-city 3D road networks with ring cameras and LiDAR, written as
real Argoverse 2 sensor logs (see ``docs/synthetic-world.md``).

Public API: `make_config`, `WorldConfig`, `generate_world`, `world_root`, `is_complete`,
`config_hash`, `PRESETS`.
"""

from .config import PRESETS, WorldConfig, config_hash, make_config
from .world import generate_world, is_complete, world_root

__all__ = ["PRESETS", "WorldConfig", "config_hash", "generate_world", "is_complete", "make_config", "world_root"]
