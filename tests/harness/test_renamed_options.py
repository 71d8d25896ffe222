"""Renamed config options (``model=cpu`` is now ``model=cpu_recipe``, ...) are refused in one line that names the new
option, by every entry point, before Hydra composes anything (no training, no data; the runs carry the toy pipeline's
overrides, so a refusal that regressed would cost a toy run, not a real training)."""

from __future__ import annotations

from pathlib import Path

import pytest
from toy_cli import TOY, run_in_process

import topomask.findings as findings_cli
import topomask.harness.sweeps as sweeps_module
import topomask.report as report
from topomask.harness.sweeps import expand
from topomask.harness.validate import RENAMED, ConfigError, check_renamed, group_options

REPO = Path(__file__).resolve().parents[2]
OLD = sorted(RENAMED)


def _line(group: str, old: str) -> str:
    return f"[topomask] invalid config: {group}={old} was renamed {group}={RENAMED[(group, old)]}"


@pytest.mark.parametrize("group,old", OLD)
def test_the_old_option_is_gone_and_the_new_one_exists(group: str, old: str) -> None:
    assert old not in group_options(group) and RENAMED[(group, old)] in group_options(group)


@pytest.mark.parametrize("group,old", OLD)
@pytest.mark.parametrize("form", ["{g}={o}", "+{g}={o}", "{g}=paper,{o}", "{g}=choice({o},paper)"])
def test_every_override_form_names_the_new_option(group: str, old: str, form: str) -> None:
    with pytest.raises(ConfigError) as err:
        check_renamed(["-m", form.format(g=group, o=old)])
    assert str(err.value) == f"{group}={old} was renamed {group}={RENAMED[(group, old)]}"


def test_the_names_that_stay_pass() -> None:
    check_renamed(["recipe=cpu", "recipe=tiny", "+scale=cpu", "data=synthetic_tiny", "model=cpu_recipe",
                   "trainer=tiny_recipe", "bev=resnet18", "model.name=cpu", "te.size=tiny", "trainer.max_steps=1",
                   "model=glob(*)", "~model", "-m", "--help"])


@pytest.mark.parametrize("group,old", OLD)
def test_run_refuses_in_one_line(group: str, old: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    proc = run_in_process([f"{group}={old}", *TOY], tmp_path, monkeypatch, check=False)
    assert proc.returncode == 2 and proc.stderr.splitlines() == [_line(group, old)]
    assert not (tmp_path / "runs").exists()


def test_a_multirun_sweep_refuses_in_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    proc = run_in_process(["-m", "split=original,near", "model=cpu_recipe,tiny", *TOY], tmp_path, monkeypatch,
                          check=False)
    assert proc.returncode == 2 and proc.stderr.splitlines() == [_line("model", "tiny")]


def test_a_sweep_file_with_an_old_option_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    sweeps = tmp_path / "sweeps"
    sweeps.mkdir()
    (sweeps / "old.yaml").write_text("hydra:\n  sweeper:\n    params:\n      trainer: cpu\n")
    monkeypatch.setattr(sweeps_module, "SWEEPS_DIR", sweeps)
    proc = run_in_process(["sweeps=old", *TOY], tmp_path, monkeypatch, check=False)
    assert proc.returncode == 2 and proc.stderr.splitlines() == [_line("trainer", "cpu")]
    with pytest.raises(ConfigError, match=r"^trainer=cpu was renamed trainer=tiny_recipe$"):
        expand({"trainer": "cpu"}, [])  # what report, report --status and the sweep callback expand


def test_report_refuses_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert report.main(["sweeps=split_wise", "bev=tiny"]) == 2
    assert capsys.readouterr().err.splitlines() == [_line("bev", "tiny")]
    assert report.main(["--all", "--status", "model=cpu"]) == 2
    assert capsys.readouterr().err.splitlines() == [_line("model", "cpu")]


def test_findings_refuses_its_extra_overrides_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert findings_cli.main([str(REPO / "conf" / "findings" / "cpu.yaml"), "--dry-run", "--", "trainer=cpu"]) == 2
    assert capsys.readouterr().err.splitlines() == [_line("trainer", "cpu")]
