"""A failed job is recorded and reported; the rest of the sweep goes on; a rerun retries it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from toy_cli import TOY, run_in_process

import topomask.report as report


@pytest.mark.slow
def test_failed_job_is_reported_the_sweep_goes_on_and_a_rerun_retries(
    tmp_path: Path, toy_runs: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    sweep = ["-m", "split=original,near,farA", "sensor=camera", "+toy.fail_split=near", *TOY]  # split_wise pins camera
    proc = run_in_process(sweep, tmp_path, monkeypatch)  # the CLI in this process: no interpreter start-up
    log = proc.stdout + proc.stderr
    assert "job split=near" in log and "toy failure requested for split near" in log
    assert "sweep summary: 2 done, 1 failed" in proc.stdout
    runs = tmp_path / "runs"
    assert len(list(runs.glob("train/*/final_metrics.json"))) == 2
    failed = list(runs.glob("train/*/failed.json"))
    assert len(failed) == 1
    assert "toy failure requested" in json.loads(failed[0].read_text())["error"]
    assert not list(runs.glob("train/*/running.json"))

    code = report.main(["--status", "sweeps=split_wise", "+toy.fail_split=near", *TOY])
    out = capsys.readouterr().out
    assert code == 0
    lines = {line.split()[0]: line for line in out.splitlines() if line.startswith("split=")}
    assert "done" in lines["split=original"].split() and "done" in lines["split=farA"].split()
    assert "failed" in lines["split=near"].split() and "toy failure requested" in lines["split=near"]
    for split in ("farB", "farC"):
        assert "missing" in lines[f"split={split}"].split()
    assert "== split_wise: 2/5 done" in out

    rerun = run_in_process([a for a in sweep if not a.startswith("+toy.fail_split")], tmp_path, monkeypatch)
    assert "sweep summary: 3 done" in rerun.stdout
    assert rerun.stdout.count("SKIP training") == 2
    assert not list(runs.glob("train/*/failed.json"))
