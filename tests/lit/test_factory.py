"""The module builds from the composed Hydra config (conf/run.yaml) through the harness's stack."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir

from topomask.harness import stack
from topomask.harness.resolvers import CONF_DIR, register_resolvers


def composed(*overrides: str):
    register_resolvers()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="run", overrides=list(overrides))


@pytest.mark.parametrize("overrides,attention,bezier,lidar,cost_reg", [
    (["model=tiny_recipe", "attention=ma", "matcher=mm", "heads=base", "sensor=camera_lidar"], "ma", False, True, 0.0),
    (["model=tiny_recipe", "attention=bda", "matcher=ml1m", "heads=default", "sensor=camera"], "bda", True, False, 5.0),
    (["recipe=paper", "attention=bda", "matcher=ml1m", "heads.offset=false", "bev.weights=null"], "bda", True, False,
     5.0),
])
def test_module_from_composed_config(overrides, attention, bezier, lidar, cost_reg) -> None:
    cfg = composed(*overrides)
    module = stack.module(cfg)
    assert module.decoder.attention == attention and module.decoder.bezier_head == bezier
    assert module.bev_encoder.use_lidar == lidar
    assert module.criterion.matcher.cost_bezier == cost_reg
    assert module.decoder.offset_head == ("heads.offset=false" not in overrides)
    assert module.decoder.decoder.query_feat.num_embeddings == (200 if "recipe=paper" in overrides else 20)


def test_composed_invalid_switches_fail_clearly() -> None:
    with pytest.raises(ValueError, match="attention=bda needs the Bezier head"):
        stack.module(composed("model=tiny_recipe", "attention=bda", "matcher=mm", "heads=base"))
