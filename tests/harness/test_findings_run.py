"""``python -m topomask.findings``: the findings set's sweeps run in the file's order, each by the same command that
``manifest.json`` and ``report --status`` name; finished sweeps are skipped, failures are collected, not fatal."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from topomask.findings import main, run_findings, selected_sweeps, sweep_done
from topomask.harness.findings import FindingsSpec
from topomask.harness.resolvers import register_resolvers

REPO = Path(__file__).resolve().parents[2]
CPU_FINDINGS = REPO / "conf" / "findings" / "cpu.yaml"


@pytest.fixture(scope="module")
def spec() -> FindingsSpec:
    register_resolvers()
    return FindingsSpec.load(CPU_FINDINGS)


def test_dry_run_prints_each_sweeps_command_in_the_files_order(spec: FindingsSpec, capsys) -> None:
    assert main([str(CPU_FINDINGS), "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines == [spec.command(s) for s in spec.sweeps]
    assert lines[0] == "python -m topomask.run sweeps=dataset_splits +scale=cpu"  # task=prepare: no seed axis
    assert "python -m topomask.run sweeps=split_wise +scale=cpu seed=0,1,2 sensor=camera_lidar " \
           "split=original,near,farA" in lines


def test_extra_overrides_go_at_the_end_of_every_command(spec: FindingsSpec, capsys) -> None:
    assert main([str(CPU_FINDINGS), "--dry-run", "--only", "threshold", "--", "trainer.enable_progress_bar=False"]) == 0
    assert capsys.readouterr().out.splitlines() == [spec.command("threshold") + " trainer.enable_progress_bar=False"]


def test_an_unknown_sweep_is_refused_naming_the_file_and_the_choices(spec: FindingsSpec, capsys) -> None:
    with pytest.raises(ValueError, match=r"cpu\.yaml: --only split_wize: not a sweep .*metric_modes"):
        selected_sweeps(spec, ["split_wize"])
    with pytest.raises(SystemExit) as exit_:
        main([str(CPU_FINDINGS), "--only", "split_wize"])
    assert exit_.value.code == 2
    assert "split_wize" in capsys.readouterr().err


def test_a_missing_findings_file_is_refused(tmp_path: Path, capsys) -> None:
    with pytest.raises(SystemExit):
        main([str(tmp_path / "nope.yaml"), "--dry-run"])
    assert "nope.yaml: no such findings file" in capsys.readouterr().err


def test_done_sweeps_are_skipped_and_failed_ones_collected(spec: FindingsSpec) -> None:
    """postprocess is done (skipped); threshold exits 1; metric_modes exits 0 but leaves a cell without a record
    (a multirun goes on past a failed job); dataset_splits runs and completes."""
    before = {"postprocess": (18, 18), "threshold": (3, 33), "metric_modes": (0, 3), "dataset_splits": (0, 5)}
    after = {"threshold": (3, 33), "metric_modes": (2, 3), "dataset_splits": (5, 5)}
    ran: list[list[str]] = []

    def runner(argv: list[str]) -> int:
        ran.append(argv)
        return 1 if "sweeps=threshold" in argv else 0

    def done(_spec: FindingsSpec, sweep: str) -> tuple[int, int]:
        ran_it = any(f"sweeps={sweep}" in argv for argv in ran)
        return (after if ran_it else before)[sweep]

    order = ["postprocess", "threshold", "metric_modes", "dataset_splits"]
    failed = run_findings(spec, order, ["x=1"], runner=runner, done=done)
    assert failed == ["threshold", "metric_modes"]
    assert ran == [[sys.executable, "-m", "topomask.run", f"sweeps={s}", *spec.overrides(s), "x=1"]
                   for s in order[1:]]


def test_sweep_done_counts_records_in_the_runs_folder(spec: FindingsSpec, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("TOPOMASK_RUNS", str(tmp_path))
    assert sweep_done(spec, "metric_modes") == (0, 3)
