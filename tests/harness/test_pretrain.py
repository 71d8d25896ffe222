"""The synthetic pre-training of ``bev.weights=synthetic`` (:mod:`topomask.harness.pretrain`): its world shares no
city, road network, drive or lane id with the default world; its training hash enters the fine-tune's; one job on
the tiny world, after ``task=pretrain`` made the pre-training run (its own record), starts from all of its weights,
and a rerun skips both; ``task=pretrain`` without ``bev.weights=synthetic`` is refused.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf
from toy_cli import run_in_process

from topomask.harness.hashing import train_hash
from topomask.harness.pipeline import builder
from topomask.harness.pretrain import load_pretrained, pretraining_config
from topomask.harness.records import read_record
from topomask.harness.sweeps import compose_cell, composer
from topomask.harness.validate import ConfigError, validate
from topomask.synth import config_hash, make_config
from topomask.synth.city import build_city
from topomask.synth.world import plan_logs

PRETRAIN_STEPS = 2
TINY = ["data=synthetic_tiny", "trainer.max_steps=2", f"pretrain.trainer.max_steps={PRETRAIN_STEPS}",
        "trainer.enable_progress_bar=false", "baselines.types=[]"]


def _cfg(*overrides: str):
    with composer():
        return compose_cell(list(overrides)).cfg


def _relative_lanes(city) -> set[tuple]:
    """Every lane's boundaries relative to its city's origin, to 0.1 m: the road network's shape wherever it lies."""
    origin = np.r_[city.origin, 0.0]
    return {tuple(np.round(np.r_[lane.left - origin, lane.right - origin], 1).ravel())
            for lane in city.cmap.lanes.values()}


def test_first_city_zero_keeps_the_default_world_document_and_hash() -> None:
    default = make_config("default")
    assert "first_city" not in default.to_dict()
    assert list(default.city_indices) == [0, 1, 2, 3, 4, 5]
    shifted = make_config("default", first_city=6)
    assert shifted.to_dict()["first_city"] == 6
    assert config_hash(shifted) != config_hash(default)


def test_first_city_beyond_the_city_codes_names_the_field() -> None:
    with pytest.raises(ValueError, match=r"first_city=7 .*0\.\.6"):
        make_config("default", first_city=7)


def test_the_pretraining_world_shares_no_city_network_drive_or_lane_with_the_default_world() -> None:
    """The default world's val and Far A-C folds are parts of its six cities; the pre-training world's six are
    others, each with its own network, lanes and drives. What they share: the six archetypes (index mod 6)."""
    default_cfg = make_config("default")
    pre_cfg = make_config("default", **OmegaConf.to_container(_cfg().pretrain.data.world))
    default = [build_city(default_cfg, i) for i in default_cfg.city_indices]
    pre = [build_city(pre_cfg, i) for i in pre_cfg.city_indices]
    assert {c.code for c in default} == {"AVN", "BRK", "CDR", "DLM", "EST", "FRN"}
    assert {c.code for c in pre} == {"GLN", "HRB", "IVR", "JNP", "KLM", "LRS"}
    assert sorted(c.style.archetype for c in pre) == sorted(c.style.archetype for c in default)
    default_ids = {i for c in default for i in c.cmap.lanes}
    pre_ids = {i for c in pre for i in c.cmap.lanes}
    assert default_ids and pre_ids and not default_ids & pre_ids
    default_shapes = set().union(*(_relative_lanes(c) for c in default))
    assert not default_shapes & set().union(*(_relative_lanes(c) for c in pre))
    default_logs = [p for c in default for p in plan_logs(default_cfg, c)]
    pre_logs = [p for c in pre for p in plan_logs(pre_cfg, c)]
    assert not {p.log_id for p in default_logs} & {p.log_id for p in pre_logs}
    assert all(set(p.lanes) <= pre_ids for p in pre_logs)  # every drive follows the pre-training cities' lanes


def test_the_pretraining_run_is_part_of_the_fine_tunes_hash() -> None:
    scratch, synthetic = _cfg(), _cfg("bev.weights=synthetic")
    assert train_hash(synthetic) != train_hash(scratch)
    longer = _cfg("bev.weights=synthetic", "pretrain.trainer.max_steps=3000")
    assert train_hash(longer) != train_hash(synthetic)
    # the pre-training job: the fine-tune's config with the node merged over it, and its own hash
    pre = pretraining_config(synthetic)
    assert pre.data.world.first_city == 6 and pre.bev.weights is None and pre.trainer.max_steps == 1500
    assert pre.sensor == synthetic.sensor and pre.model == synthetic.model
    assert train_hash(pre) not in (train_hash(scratch), train_hash(synthetic))
    assert train_hash(_cfg("bev.weights=synthetic", "seed=1")) != train_hash(synthetic)
    assert train_hash(pretraining_config(_cfg("bev.weights=synthetic", "seed=1"))) == train_hash(pre)


def test_pretraining_refuses_real_data_and_a_pretraining_of_itself() -> None:
    with composer():
        cell = compose_cell(["task=pretrain", "bev.weights=null"])
    with pytest.raises(ConfigError, match=re.escape("task=pretrain makes the start of bev.weights=synthetic, but "
                                                    "bev.weights=None: add bev.weights=synthetic")):
        validate(cell.cfg, cell.choices)
    with composer():
        cell = compose_cell(["task=pretrain", "bev.weights=synthetic"])
    validate(cell.cfg, cell.choices)
    with pytest.raises(ValueError, match=re.escape("data.source='openlane_v2'")):
        pretraining_config(_cfg("bev.weights=synthetic", "data=openlane_v2", "data.root=/nonexistent"))
    with pytest.raises(ValueError, match=re.escape("pretrain.bev.weights must not be `synthetic`")):
        pretraining_config(_cfg("bev.weights=synthetic", "pretrain.bev.weights=synthetic"))


@pytest.mark.slow
def test_task_pretrain_makes_the_start_a_job_loads_every_weight_of_and_a_rerun_skips_both(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    torch_threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        made = run_in_process([*TINY, "task=pretrain", "bev.weights=synthetic"], tmp_path, monkeypatch)
        (pre_dir,) = (tmp_path / "runs" / "train").iterdir()  # the pre-training only: the job is not trained
        first = run_in_process([*TINY, "bev.weights=synthetic"], tmp_path, monkeypatch)
        second = run_in_process([*TINY, "bev.weights=synthetic"], tmp_path, monkeypatch)
    finally:
        torch.set_num_threads(torch_threads)
    assert made.stdout.count("SKIP training") == 0 and "[topomask] trained: record" in made.stdout
    runs = sorted((tmp_path / "runs" / "train").iterdir())
    assert len(runs) == 2, runs
    records = {run.name: read_record(run) for run in runs}
    (fine_tune,) = [name for name, rec in records.items() if "pretrained" in rec.extra]
    (pre,) = set(records) - {fine_tune}
    assert pre == pre_dir.name
    facts = records[fine_tune].extra["pretrained"]
    assert facts["train_hash"] == pre and facts["left_out"] == [] and facts["loaded"] == facts["entries"] > 300
    assert records[pre].steps == PRETRAIN_STEPS and records[pre].metrics["mask"]  # its own evaluated record
    assert records[pre].config["data"]["world"] == {"first_city": 6}
    assert f"SKIP training {pre_dir}" in first.stdout  # task=pretrain made it: the job found it
    assert f"starts from the synthetic pre-training {pre_dir}" in first.stdout
    assert second.stdout.count("SKIP training") == 1 and "pre-training run first" not in second.stdout
    worlds = [json.loads(p.read_text()) for p in (tmp_path / "cache" / "synth").glob("*/world.json")]
    assert sorted(sorted(w["cities"]) for w in worlds) == [["AVN", "BRK", "CDR"], ["GLN", "HRB", "IVR"]]

    # the start is the pre-training's final state, entry for entry
    cfg = OmegaConf.create(records[fine_tune].config)
    module = builder(cfg, "module")(cfg)
    load_pretrained(module, tmp_path / "runs" / "train" / pre)
    saved = torch.load(tmp_path / "runs" / "train" / pre / "checkpoints" / "last.ckpt", map_location="cpu",
                       weights_only=True)["state_dict"]
    assert all(torch.equal(value, saved[key]) for key, value in module.state_dict().items())

    (tmp_path / "runs" / "train" / pre / "checkpoints" / "last.ckpt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match=r"last\.ckpt: not a readable Lightning checkpoint"):
        load_pretrained(module, tmp_path / "runs" / "train" / pre)
