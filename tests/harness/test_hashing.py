"""Training runs are keyed by their training-relevant config only."""

from __future__ import annotations

from topomask.harness.hashing import eval_hash, train_hash
from topomask.harness.sweeps import compose_cell, composer, sweep_cells


def _hashes(*overrides: str) -> tuple[str, str]:
    with composer():
        cfg = compose_cell(list(overrides)).cfg
    trained = train_hash(cfg)
    return trained, eval_hash(cfg, trained)


def test_eval_time_keys_do_not_change_the_training_hash() -> None:
    base_train, base_eval = _hashes()
    for override in ("decode.tau=0.5", "topology=remapped", "logger=tensorboard", "launcher=joblib",
                     "sweep_name=other", "trainer.enable_progress_bar=false", "paths.runs_dir=/elsewhere"):
        assert _hashes(override)[0] == base_train, override
    assert _hashes("decode.tau=0.5")[1] != base_eval


def test_training_keys_change_the_training_hash() -> None:
    base = _hashes()[0]
    for override in ("split=near", "seed=1", "range=r100", "trainer.max_steps=7", "sensor=camera", "recipe=tiny"):
        assert _hashes(override)[0] != base, override


def test_the_same_training_is_shared_between_tables() -> None:
    """split_wise(original) == sensor table(original, camera, r50) == the default run with sensor=camera (the
    camera-only tables pin the sensor; the CPU recipe's default is camera_lidar)."""
    split_wise = {c.cfg.split.name: train_hash(c.cfg) for c in sweep_cells("split_wise")}
    sensor = {
        (c.cfg.split.name, c.cfg.sensor.name, c.cfg.range.name): train_hash(c.cfg)
        for c in sweep_cells("sensor_modalities_long_range")
    }
    thresholds = {train_hash(c.cfg) for c in sweep_cells("threshold")}
    camera_default = _hashes("sensor=camera")[0]
    assert split_wise["original"] == sensor[("original", "camera", "r50")] == camera_default != _hashes()[0]
    assert split_wise["near"] == sensor[("near", "camera", "r50")]
    assert thresholds == {camera_default}
    # what sweeps/split_wise.yaml says: its trainings are `-m sensor=camera split=...`'s, not `-m split=...`'s
    assert split_wise["near"] == _hashes("sensor=camera", "split=near")[0] != _hashes("split=near")[0]


def test_override_order_and_explicit_defaults_do_not_matter() -> None:
    assert _hashes("split=near", "seed=3")[0] == _hashes("seed=3", "split=near")[0]
    assert _hashes("split=original", "range=r50")[0] == _hashes()[0]


def test_a_new_data_version_changes_the_training_hash_and_data_key(toy_runs) -> None:
    from toy_cli import TOY

    from topomask.harness.jobs import data_key

    with composer():
        v1 = compose_cell([*TOY]).cfg
        v2 = compose_cell([*TOY, "+toy.data_version=2"]).cfg
    assert train_hash(v1) != train_hash(v2) and data_key(v1) != data_key(v2)


def test_the_default_fingerprint_follows_the_synthetic_world_version() -> None:
    from topomask.harness.stack import fingerprint
    from topomask.synth import config_hash, make_config

    with composer():
        cfg = compose_cell([]).cfg
        other = compose_cell(["data.world_seed=1"]).cfg
    assert fingerprint(cfg) != fingerprint(other)
    assert config_hash(make_config("default", seed=0)) != config_hash(make_config("default", seed=1))


def test_the_traffic_element_branch_off_leaves_the_lane_only_hash_unchanged() -> None:
    """te=off hashes as a config without the `te` group at all (the lane-only config before the branch existed),
    so every lane-only run keeps its hash and record; switching the branch on makes it another training."""
    from omegaconf import OmegaConf, open_dict

    with composer():
        default = compose_cell([]).cfg
        off = compose_cell(["te=off"]).cfg
        on = compose_cell(["te.enabled=true"]).cfg
    without = OmegaConf.create(OmegaConf.to_container(default))
    with open_dict(without):
        del without["te"]
    assert train_hash(default) == train_hash(off) == train_hash(without)
    assert train_hash(on) != train_hash(default)
