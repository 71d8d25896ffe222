"""Every sweep file resolves and validates; a smoke run of each produces its table end to end."""

from __future__ import annotations

import shlex
from pathlib import Path

import pytest
from omegaconf import OmegaConf
from toy_cli import TOY

import topomask.report as report
from topomask.harness.hashing import EVAL_KEYS, eval_view
from topomask.harness.sweeps import sweep_cells, sweep_file
from topomask.harness.tables import TableSpec
from topomask.harness.tasks import TASKS
from topomask.harness.validate import group_options, validate

SWEEPS = group_options("sweeps")
PAPER_TABLES = {
    "proposal_configurations": 3, "multiple_proposal_ablation": 4, "multiple_proposal_ablation_train": 4,
    "mask_head_enhancements": 4, "sensor_modalities_long_range": 8, "split_wise": 5, "near_split_comparison": 1,
    "postprocess": 6, "threshold": 11, "centerline_vs_lane_divider": 10, "enhancements_across_heads": 3,
    "lidar_gains": 8, "metric_modes": 1, "dataset_splits": 5, "original_sota": 1,
}
OWN_TABLES = {"main_job": 3}
"""Tables of this project, not of the paper (no paper label): the main job over seeds 0-2."""
TABLES = PAPER_TABLES | OWN_TABLES


def test_one_sweep_file_per_paper_table() -> None:
    assert sorted(SWEEPS) == sorted(TABLES)


@pytest.mark.parametrize("name", SWEEPS)
def test_sweep_resolves_and_every_cell_validates(name: str) -> None:
    sweep = sweep_file(name)
    spec = TableSpec.from_config(sweep.report, source=name)
    assert spec.name == name and bool(spec.paper_label) == (name not in OWN_TABLES)
    cells = sweep_cells(name)
    assert len(cells) == TABLES[name]
    for cell in cells:
        assert cell.cfg.sweep_name == name
        validate(cell.cfg, cell.choices)
        # eval_view resolves only its keys: it must give what resolving the whole config gives (no eval hash moves)
        full = OmegaConf.to_container(cell.cfg, resolve=True, throw_on_missing=False)
        assert eval_view(cell.cfg, "t") == {**{key: full.get(key) for key in EVAL_KEYS}, "train_hash": "t"}


def test_enhancement_rows_differ_only_in_the_enhancements() -> None:
    cells = {c.choices["experiment"]: c for c in sweep_cells("mask_head_enhancements")}
    assert cells["enh_base"].cfg.heads.bezier is False and list(cells["enh_base"].cfg.output.types) == ["mask"]
    assert (cells["enh_aux_bezier"].choices["attention"], cells["enh_aux_bezier"].choices["matcher"]) == ("ma", "mm")
    assert cells["enh_ml1m"].choices["matcher"] == "ml1m" and cells["enh_ml1m"].choices["attention"] == "ma"
    assert (cells["enh_bda"].choices["attention"], cells["enh_bda"].choices["matcher"]) == ("bda", "ml1m")


@pytest.mark.slow
def test_smoke_every_sweep_produces_its_table(toy_runs: Path, tmp_path: Path) -> None:
    overrides = [o for o in TOY if not o.startswith("trainer.max_steps")] + ["trainer.max_steps=2"]
    out = tmp_path / "reports"
    for name in SWEEPS:
        cells = sweep_cells(name, overrides)
        for cell in cells:
            TASKS[cell.cfg.task](cell.cfg, list(cell.overrides))
        paths = report.build_table(name, overrides, out, allow_partial=False)
        for kind in ("csv", "tex", "md", "png"):
            assert paths[kind].is_file() and paths[kind].stat().st_size > 0, (name, kind)
        assert "\\toprule" in paths["tex"].read_text()


def test_a_table_is_one_run_command_and_one_report_command(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``python -m topomask.run sweeps=<table>`` then ``python -m topomask.report sweeps=<table>``, each by its entry
    point in this process (``run_in_process``: the same arguments without two interpreters' start-up). The job's
    last lines name its record and the ``viz`` command of its training run; the sweep's last line is the report
    command, which is run here as printed."""
    from toy_cli import run_in_process

    proc = run_in_process(["sweeps=near_split_comparison", *TOY], tmp_path, monkeypatch)  # the sweep sets MULTIRUN
    assert "sweep summary: 1 done" in proc.stdout
    (trained,) = (tmp_path / "runs" / "train").iterdir()
    (record,) = trained.glob("eval/*/final_metrics.json")
    lines = proc.stdout.splitlines()
    assert f"[topomask] trained: record {record.relative_to(tmp_path)}" in lines
    viz = next(line for line in lines if line.startswith("[topomask] pictures: "))
    assert viz.split(": ", 1)[1].split("   ")[0] == f"python -m topomask.viz runs/train/{trained.name}"
    table = lines[-1]
    assert table.startswith("[topomask] table: python -m topomask.report ") and table.endswith(
        "(writes reports/near_split_comparison.{csv,tex,md,png})")
    command = shlex.split(table.split(": ", 1)[1].split("   ")[0])
    assert command[:3] == ["python", "-m", "topomask.report"]
    assert report.main([*command[3:], "--figures", "0"]) == 0
    prepared = run_in_process(["task=prepare", "split=near", "sensor=camera", *TOY], tmp_path, monkeypatch)
    (prepare_record,) = (tmp_path / "runs" / "prepare").glob("*/final_metrics.json")
    assert prepared.stdout.splitlines()[-1] == (f"[topomask] skipped: record {prepare_record.relative_to(tmp_path)} "
                                                "(the split's counts); GT (and a generated world) cached under cache")
    md = (tmp_path / "reports" / "near_split_comparison.md").read_text()
    assert "TopoMaskV3 (M) (ours)" in md and "TopoNet †" in md


def test_a_cell_composed_again_is_reused_as_a_copy_of_its_own(monkeypatch: pytest.MonkeyPatch) -> None:
    """:func:`compose_cell` composes an override list once per process (while ``conf/`` is unchanged) and gives
    every caller an equal config it may change without changing anyone else's."""
    from omegaconf import OmegaConf, open_dict

    from topomask.harness import sweeps
    from topomask.harness.sweeps import compose_cell, composer

    calls: list[tuple[str, ...]] = []
    real = sweeps._compose
    monkeypatch.setattr(sweeps, "_compose", lambda overrides: calls.append(tuple(overrides)) or real(overrides))
    overrides = ["sweeps=split_wise", "split=near", "decode.tau=0.31"]  # composed by no other test
    with composer():
        first, second = compose_cell(overrides), compose_cell(overrides)
    assert calls == [tuple(overrides)]
    assert OmegaConf.to_yaml(first.cfg) == OmegaConf.to_yaml(second.cfg) and first.choices == second.choices
    assert OmegaConf.is_struct(second.cfg) and first.cfg is not second.cfg
    with open_dict(second.cfg):
        second.cfg.decode.tau = 0.9
    second.choices["split"] = "farA"
    with composer():
        third = compose_cell(overrides)
    assert (third.cfg.decode.tau, third.choices["split"], first.cfg.decode.tau) == (0.31, "near", 0.31)
    monkeypatch.setattr(sweeps, "_conf_state", lambda: (("a file of conf/ changed", 0, 0),))
    with composer():
        assert OmegaConf.to_yaml(compose_cell(overrides).cfg) == OmegaConf.to_yaml(first.cfg)
    assert len(calls) == 2  # composed again
