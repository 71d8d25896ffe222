"""The Hydra configs conf/bev/{resnet18,paper}.yaml and conf/sensor/*.yaml build the coded presets; bev=paper
defaults to the ImageNet backbone weights."""

from __future__ import annotations

from pathlib import Path
from urllib.error import URLError

import pytest
import torchvision.models._api as torchvision_weights_api
from hydra import compose, initialize_config_dir
from hydra.errors import InstantiationException
from hydra.utils import instantiate

from topomask.model.bev import PRESETS, RING_CAMERAS, BevEncoder, build_encoder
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


@pytest.mark.parametrize("option,preset", [("resnet18", "tiny"), ("paper", "paper")])
@pytest.mark.parametrize("sensor", ["camera", "camera_lidar"])
def test_yaml_matches_preset(option: str, preset: str, sensor: str) -> None:
    """conf/bev/<option>.yaml builds the Python preset ``preset``."""
    cfg = compose_bev(f"+bev={option}", f"+sensor={sensor}")
    assert cfg.bev.weights == PRESETS[preset]["weights"]
    cfg = compose_bev(f"+bev={option}", f"+sensor={sensor}", "bev.weights=null")  # no download here
    assert list(cfg.sensor.cameras) == list(RING_CAMERAS)
    from_yaml = instantiate(cfg.bev)
    from_code = build_encoder(preset, use_lidar=sensor == "camera_lidar", weights=None)
    assert architecture(from_yaml) == architecture(from_code)


def test_paper_defaults_to_imagenet_weights_and_fails_clearly_offline(monkeypatch, tmp_path) -> None:
    """bev=paper asks torchvision for the ResNet-50 ImageNet file; without it the error says how to provide it."""
    def no_network(url: str, *args, **kwargs) -> dict:
        raise URLError("[Errno -2] Name or service not known")

    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    monkeypatch.setattr(torchvision_weights_api, "load_state_dict_from_url", no_network)
    cfg = compose_bev("+bev=paper", "+sensor=camera")
    assert cfg.bev.weights == "imagenet" and PRESETS["paper"]["weights"] == "imagenet"
    with pytest.raises(InstantiationException, match=r"bev\.weights=/path/to/resnet50_state_dict\.pth"):
        instantiate(cfg.bev)
    with pytest.raises(RuntimeError, match=r"bev\.weights=imagenet.*hub/checkpoints/resnet50-0676ba61\.pth"):
        build_encoder("paper")


def test_grid_follows_the_range_group() -> None:
    cfg = compose_bev("+bev=paper", "+sensor=camera", "+range=r100")
    assert instantiate(cfg.bev.grid) == BevGrid.long_range()  # the grid alone: no backbone, no weights
    cfg = compose_bev("+bev=resnet18", "+sensor=camera", "+range=r100")
    grid = instantiate(cfg.bev.grid)
    assert (grid.height, grid.width, grid.resolution, grid.y_max) == (100, 52, 2.0, 52.0)
