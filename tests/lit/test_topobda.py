"""``arch=topobda``: the Bezier-only TopoBDA model of the paper's LiDAR-gain and centerline vs lane-divider tables.

TopoBDA (Kalfaoglu et al. 2024) is Bezier deformable attention, the mask-L1 mix matcher, an instance-mask
auxiliary loss and a Bezier output; it has none of TopoMaskV3's dense offset / height heads. The mask head
stays in the network as the training-time auxiliary (ML1M costs the predicted masks), but its masks are
never an output.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from tests.harness.toy_cli import run_in_process
from topomask.harness import stack
from topomask.harness.hashing import train_hash
from topomask.harness.sweeps import compose_cell, composer, sweep_cells
from topomask.harness.validate import ConfigError, validate

TOPOBDA_TABLES = ("lidar_gains", "centerline_vs_lane_divider")


def _cell(*overrides: str):
    with composer():
        return compose_cell(list(overrides))


def _topobda_module(cfg):
    """The module ``cfg`` builds, checked to be TopoBDA's."""
    module = stack.module(cfg)
    decoder = module.decoder
    heads = decoder.decoder.heads
    assert decoder.attention == "bda" and decoder.bezier_head
    assert not decoder.offset_head and not decoder.height_head
    assert heads.offset_embed is None and heads.height_embed is None
    assert heads.bezier_embed is not None and heads.mask_embed is not None
    assert module.criterion.matcher.uses_bezier
    return module


@pytest.mark.parametrize("name", TOPOBDA_TABLES)
def test_topobda_tables_build_the_bezier_only_model(name: str) -> None:
    cells = sweep_cells(name)
    for cell in cells:
        validate(cell.cfg, cell.choices)
        assert cell.choices["arch"] == "topobda" and cell.choices["heads"] == "topobda"
        assert (cell.cfg.attention.name, cell.cfg.matcher.name) == ("bda", "ml1m")
        assert list(cell.cfg.output.types) == ["bezier"]
    for use_lidar, cell in {bool(c.cfg.sensor.use_lidar): c for c in cells}.items():
        assert _topobda_module(cell.cfg).bev_encoder.use_lidar == use_lidar


def test_lidar_gains_no_longer_shares_the_topomaskv3_trainings() -> None:
    topobda = {train_hash(c.cfg) for c in sweep_cells("lidar_gains")}
    topomaskv3 = {train_hash(c.cfg) for c in sweep_cells("sensor_modalities_long_range")}
    assert len(topobda) == len(topomaskv3) == 8 and not topobda & topomaskv3


@pytest.mark.parametrize("size,queries", [("model=tiny_recipe", 20), ("recipe=paper", 200)])
def test_the_size_is_still_picked_by_model(size: str, queries: int) -> None:
    cell = _cell("sweeps=lidar_gains", "arch=topobda", size)
    assert cell.cfg.model.decoder.num_queries == queries
    assert cell.choices["heads"] == "topobda" and not cell.cfg.heads.offset and not cell.cfg.heads.height


def test_arch_is_hashed_through_the_groups_it_selects() -> None:
    """The default arch selects nothing (the default run keeps its hash); topobda equals its choices by hand."""
    default, explicit = _cell(), _cell("arch=topomaskv3")
    assert default.choices["arch"] == "topomaskv3" and "arch" not in default.cfg
    assert train_hash(default.cfg) == train_hash(explicit.cfg)
    by_hand = _cell("attention=bda", "matcher=ml1m", "heads=topobda", "output=bezier")
    topobda = _cell("arch=topobda")
    assert train_hash(topobda.cfg) == train_hash(by_hand.cfg) != train_hash(default.cfg)


@pytest.mark.parametrize("overrides,message", [
    (("arch=topobda", "attention=ma"), "arch=topobda needs attention=bda, but attention=ma"),
    (("arch=topobda", "heads=default"), "arch=topobda needs heads=topobda, but heads=default"),
    (("arch=topobda", "experiment=enh_bda"), "experiment=enh_bda selects those groups too"),
])
def test_an_overridden_topobda_fails_before_training(overrides: tuple[str, ...], message: str) -> None:
    cell = _cell(*overrides)
    with pytest.raises(ConfigError, match=message):
        validate(cell.cfg, cell.choices)


@pytest.mark.slow
def test_topobda_trains_one_step_on_the_tiny_world(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``python -m topomask.run arch=topobda ...`` end to end, by its entry point in this process."""
    env = dict(os.environ, TOPOMASK_RUNS=str(tmp_path / "runs"), TOPOMASK_CACHE=str(tmp_path / "cache"))
    args = ["data=synthetic_tiny", "arch=topobda", "sensor=camera", "trainer.max_steps=1",
            "trainer.enable_progress_bar=false"]
    run_in_process(args, tmp_path, monkeypatch, env=env)
    (record_path,) = (tmp_path / "runs").glob("train/*/final_metrics.json")
    record = json.loads(record_path.read_text())
    assert record["steps"] == 1
    assert record["config"]["heads"] == {"offset": False, "height": False, "bezier": True}
    assert record["config"]["attention"]["name"] == "bda" and record["config"]["matcher"]["name"] == "ml1m"
    learned = [o for o in record["metrics"] if o not in ("empty", "constant", "retrieval")]
    assert learned == ["bezier"]
    scores = record["metrics"]["bezier"]["remapped"]
    assert scores["frames"] > 0 and all(0.0 <= scores[m] <= 1.0 for m in ("DET_l", "DET_l_ch", "TOP_ll", "OLS_l"))
