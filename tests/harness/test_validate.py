"""Config validation fails fast, naming the key and listing the valid choices."""

from __future__ import annotations

from pathlib import Path

import pytest
from toy_cli import TOY, run_cli

from topomask.harness.sweeps import compose_cell, composer
from topomask.harness.validate import ConfigError, group_options, validate


def _cell(*overrides: str):
    with composer():
        return compose_cell(list(overrides))


def test_default_config_is_valid() -> None:
    cell = _cell()
    validate(cell.cfg, cell.choices)


def test_unknown_split_fails_at_once_listing_the_splits(tmp_path: Path) -> None:
    proc = run_cli(["split=nowhere", *TOY], tmp_path, check=False)
    assert proc.returncode != 0
    for split in ("original", "near", "farA", "farB", "farC"):
        assert split in proc.stderr
    assert not (tmp_path / "runs" / "train").exists()


def test_split_name_outside_the_vocabulary_is_rejected() -> None:
    cell = _cell("split.name=middle")
    with pytest.raises(ConfigError, match=r"split.name='middle'.*original, near, farA, farB, farC"):
        validate(cell.cfg, cell.choices)


@pytest.mark.parametrize("group,option", [("attention", "bda"), ("matcher", "ml1m")])
def test_bezier_dependent_choice_without_bezier_head_fails(group: str, option: str) -> None:
    fixed = {"attention": "ma", "matcher": "mm"} | {group: option}
    cell = _cell(*(f"{g}={o}" for g, o in fixed.items()), "heads=base", "output=mask")
    with pytest.raises(ConfigError, match=rf"{group}={option} needs the Bezier head.*valid choices: heads.bezier=true"):
        validate(cell.cfg, cell.choices)


def test_bezier_outputs_without_bezier_head_fail() -> None:
    cell = _cell("attention=ma", "matcher=mm", "heads=base")
    with pytest.raises(ConfigError, match=r"output types \['bezier', 'fusion'\] need the Bezier head.*output=mask"):
        validate(cell.cfg, cell.choices)


def test_bda_run_without_bezier_head_exits_before_training(tmp_path: Path) -> None:
    args = ["attention=bda", "heads.bezier=false", "output=mask", *TOY]
    args.remove("pipeline.requires=[]")
    proc = run_cli(args, tmp_path, check=False)
    assert proc.returncode == 2
    assert "attention=bda needs the Bezier head" in proc.stderr and "attention=ma" in proc.stderr
    assert not (tmp_path / "runs" / "train").exists() and not (tmp_path / "runs" / "prepare").exists()


def test_missing_optional_group_option_is_caught() -> None:
    cell = _cell("model=enormous")
    with pytest.raises(ConfigError, match=r"model='enormous' is not a valid choice; valid choices: .*tiny"):
        validate(cell.cfg, cell.choices)


@pytest.mark.parametrize(
    "override,message",
    [
        ("decode.tau=1.5", r"decode.tau=1.5 must lie in \(0, 1\)"),
        ("decode.proposals=some", r"decode.proposals='some'.*none, single, multiple"),
        ("decode.postprocess=p9", r"decode.postprocess='p9'.*p4_arc"),
        ("decode.fit_axis=diagonal", r"decode.fit_axis='diagonal'.*label, principal"),
        ("decode.fit_axis=principal", None),
        ("topology=remapped", None),
        ("data=openlane_v2", r"data.root is required for data=openlane_v2"),
        ("task=predict", r"submission.country='': task=predict needs an ISO 3166 country name or code"),
        ("task=predict submission.country=Atlantis", r"submission.country='Atlantis': task=predict needs"),
        ("task=predict submission.country=DE predict.split=dev", r"predict.split='dev'.*train, val, test"),
        ("task=predict submission.country=Germany", None),
        ("data=openlane_v2 data.root=/olv2 range=r100",
         r"range=r100 on data=openlane_v2: the released OpenLane-V2 GT covers \+-50 m .*use data=av2_logs"),
        ("data=openlane_v2 data.root=/olv2 sensor=camera_lidar",
         r"sensor=camera_lidar on data=openlane_v2: OpenLane-V2 ships no LiDAR.*data=av2_logs"),
        ("data=openlane_v2 data.root=/olv2 sensor=camera split=farA",
         r"split=farA on data=openlane_v2 needs the TopoMaskV3 authors' split JSON.*split.release_file=/path"),
        ("data=openlane_v2 data.root=/olv2 sensor=camera split=farA split.release_file=/splits/farA.json",
         r"split=farA: /splits/farA.json: cannot read data_dict JSON"),
        ("data=openlane_v2 data.root=/olv2 sensor=camera split=near data.split_dir=/splits",
         r"split=near: /splits/data_dict_subset_A_near.json: cannot read data_dict JSON"),
        ("data=av2_logs data.root=/av2 te.enabled=true",
         r"te=on on data=av2_logs: Argoverse 2 maps carry no traffic elements.*use te=off"),
        ("data.representation=lane_divider te.enabled=true",
         r"te=on with data.representation=lane_divider: OpenLane-V2 associates traffic elements with centerlines"),
        ("te.enabled=true", None),
        ("data=openlane_v2 data.root=/olv2 sensor=camera",
         r"data.root=/olv2: no such folder; expected an OpenLane-V2 release: the devkit's collected pickles "
         r".*data_dict_subset_A_\{train,val\}.pkl .*<root>/\{train,val\}/<segment>/info/<timestamp>.json"),
    ],
)
def test_field_rules(override: str, message: str | None) -> None:
    cell = _cell(*override.split())
    if message is None:
        validate(cell.cfg, cell.choices)
        return
    with pytest.raises(ConfigError, match=message):
        validate(cell.cfg, cell.choices)


def test_group_options_reads_the_config_folders() -> None:
    assert group_options("split") == ["farA", "farB", "farC", "near", "original"]
    assert "split_wise" in group_options("sweeps")
