"""The Hydra configs conf/bev/{tiny,paper}.yaml and conf/sensor/*.yaml build the coded presets."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from topomask.model.bev import RING_CAMERAS, BevEncoder, build_encoder
from topomask.raster.grid import BevGrid

CONF = Path(__file__).resolve().parents[3] / "conf"


def compose_bev(*overrides: str):
    with initialize_config_dir(str(CONF), version_base="1.3"):
        return compose(overrides=list(overrides))


def architecture(encoder: BevEncoder) -> dict:
    """Everything that defines the network: module structure + parameter shapes, grid, depths, sensors."""
    return {
        "modules": repr(encoder),
        "shapes": [tuple(p.shape) for p in encoder.parameters()],
        "grid": encoder.grid,
        "depths": encoder.depths.tolist(),
        "cameras": encoder.camera_names,
        "lidar": encoder.use_lidar,
        "backend": encoder.pool_backend,
        "cache": encoder.tables.max_entries,
    }


@pytest.mark.parametrize("preset", ["tiny", "paper"])
@pytest.mark.parametrize("sensor", ["camera", "camera_lidar"])
def test_yaml_matches_preset(preset: str, sensor: str) -> None:
    cfg = compose_bev(f"+bev={preset}", f"+sensor={sensor}")
    assert list(cfg.sensor.cameras) == list(RING_CAMERAS)
    from_yaml = instantiate(cfg.bev)
    from_code = build_encoder(preset, use_lidar=sensor == "camera_lidar")
    assert architecture(from_yaml) == architecture(from_code)


def test_grid_follows_the_range_group() -> None:
    cfg = compose_bev("+bev=paper", "+sensor=camera", "+range=r100")
    assert instantiate(cfg.bev.grid) == BevGrid.long_range()
    cfg = compose_bev("+bev=tiny", "+sensor=camera", "+range=r100")
    grid = instantiate(cfg.bev.grid)
    assert (grid.height, grid.width, grid.resolution, grid.y_max) == (100, 52, 2.0, 52.0)
