"""Acceptance: an eval-only sweep over 5 thresholds runs the network zero times after the first."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from toy_cli import TOY, run_in_process, toy_env

from topomask.harness.sweeps import sweep_cells
from topomask.harness.tasks import TASKS


@pytest.mark.slow
def test_threshold_sweep_re_decodes_cached_raw_outputs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    counter = tmp_path / "network_calls.txt"
    env_extra = {"TOPOMASK_TOY_COUNTER": str(counter)}
    env = toy_env(tmp_path) | env_extra

    # the CLI in this process (no interpreter start-up): the network calls are counted in the file either way
    run_in_process(TOY, tmp_path, monkeypatch, env=env)  # train + evaluate once: the only network pass
    first_pass = counter.read_text().splitlines()
    assert len(first_pass) == 4  # 16 val frames / batch 4

    sweep = ["-m", "task=eval", "decode.tau=0.1,0.3,0.5,0.7,0.9", *TOY]
    run_in_process(sweep, tmp_path, monkeypatch, env=env)
    assert counter.read_text().splitlines() == first_pass  # zero network calls after the first

    records = [json.loads(p.read_text()) for p in (tmp_path / "runs").glob("train/*/eval/*/final_metrics.json")]
    evals = [r for r in records if r["config"]["decode"]["tau"] in (0.1, 0.3, 0.5, 0.7, 0.9)]
    assert len(evals) == 5
    assert all(r["network_batches"] == 0 for r in evals)
    assert len({r["train_hash"] for r in records}) == 1
    mask_det = {r["config"]["decode"]["tau"]: r["metrics"]["mask"]["v1.1"]["DET_l"] for r in evals}
    assert len(set(mask_det.values())) > 1  # really re-decoded under each τ

    # The tasks themselves from here on (same composition as the CLI; the environment and folder are still the
    # runs'): a rerun skips every evaluation ...
    cells = sweep_cells(None, sweep[1:])
    assert [TASKS["eval"](c.cfg).action for c in cells] == ["skipped"] * 5

    # ... and without the cache, eval restores the trained weights and runs the network exactly once more.
    (cache,) = (tmp_path / "runs").glob("train/*/raw_outputs/*.frames")
    cache.unlink()
    (cell,) = sweep_cells(None, ["task=eval", "decode.tau=0.4", *TOY])
    TASKS["eval"](cell.cfg)
    assert len(counter.read_text().splitlines()) == 2 * len(first_pass)
    (fresh,) = [json.loads(p.read_text()) for p in (tmp_path / "runs").glob("train/*/eval/*/final_metrics.json")
                if json.loads(p.read_text())["config"]["decode"]["tau"] == 0.4]
    assert fresh["network_batches"] == 4
    same_tau = next(r for r in evals if r["config"]["decode"]["tau"] == 0.5)["metrics"]["bezier"]
    assert fresh["metrics"]["bezier"] == same_tau  # restored weights reproduce the trained model's outputs


def test_eval_without_a_trained_run_fails_clearly(toy_runs: Path) -> None:
    (cell,) = sweep_cells(None, ["task=eval", *TOY])
    with pytest.raises(FileNotFoundError, match="no finished training run to evaluate"):
        TASKS["eval"](cell.cfg)
    assert not (toy_runs / "train").exists()
