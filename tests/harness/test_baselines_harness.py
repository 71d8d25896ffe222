"""Baselines in the harness: every eval record scores them on the same GT frames as the learned outputs,
old records get them added without decoding or the network, and the tables show them on request."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import toy_pipeline
from toy_cli import TOY, toy_env

from topomask.harness.records import RECORD_FILE, read_record, write_record
from topomask.harness.summary import results_table
from topomask.harness.sweeps import sweep_cells
from topomask.harness.tasks import TASKS

BASELINES = ("empty", "constant", "retrieval")
METRICS = ("DET_l", "DET_l_ch", "TOP_ll", "OLS_l")


def _toy_accuracy(cfg, pred: dict) -> float:
    gt = toy_pipeline.ground_truth(cfg)
    return float(np.mean([pred[k] == gt[k] for k in gt]))


def test_eval_records_hold_the_baselines_and_old_records_get_them_added(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    counter = tmp_path / "network_calls.txt"
    for key, value in (toy_env(tmp_path) | {"TOPOMASK_TOY_COUNTER": str(counter)}).items():
        monkeypatch.setenv(key, value)
    monkeypatch.syspath_prepend(str(Path(__file__).parent))
    monkeypatch.chdir(tmp_path)
    (cell,) = sweep_cells(None, ["split=farA", *TOY])
    result = TASKS["train"](cell.cfg)
    record = json.loads(result.record_path.read_text())
    metrics = record["metrics"]
    assert list(metrics) == ["bezier", "mask", "fusion", *BASELINES]
    for name in BASELINES:
        assert set(metrics[name]) == {"v1.1", "remapped", "fixed"}
        assert all(0.0 <= metrics[name]["v1.1"][m] <= 1.0 for m in METRICS)
    # Scored by the pipeline's evaluator on the ground_truth frames: the toy's accuracy of each baseline.
    x_train, y_train = toy_pipeline._frames(cell.cfg, "train")
    x_val, _ = toy_pipeline._frames(cell.cfg, "val")
    nearest = np.linalg.norm(x_val[:, None] - x_train[None], axis=-1).argmin(axis=1)
    retrieval = _toy_accuracy(cell.cfg, {i: float(y_train[j]) for i, j in enumerate(nearest)})
    assert metrics["retrieval"]["v1.1"]["DET_l"] == pytest.approx(retrieval)
    assert metrics["retrieval"]["fixed"]["TOP_ll"] == pytest.approx(0.9 * retrieval)
    assert metrics["empty"]["v1.1"]["DET_l"] == pytest.approx(_toy_accuracy(cell.cfg, dict.fromkeys(range(16), 0.0)))
    assert set(record["extra"]["baselines"]) == set(BASELINES)
    assert "retrieval (baseline)" in results_table(metrics)

    # A record written before baselines existed: a rerun adds them, keeps everything else, runs nothing.
    job = result.record_path.parent
    old = read_record(job)
    stripped = {k: v for k, v in old.metrics.items() if k not in BASELINES}
    write_record(job, type(old)(**{**old.to_dict(), "metrics": stripped, "extra": {}}))
    calls = counter.read_text()
    again = TASKS["train"](cell.cfg)
    assert again.action == "skipped" and counter.read_text() == calls
    updated = json.loads((job / RECORD_FILE).read_text())
    assert updated["metrics"] == metrics and updated["config_hash"] == old.config_hash
    assert updated["network_batches"] == old.network_batches and "baselines" in updated["timings_s"]
    assert not (job / "running.json").exists() and not (job / "failed.json").exists()

    # Baselines are not in the eval hash: a run without them finds the same record.
    (plain,) = sweep_cells(None, ["split=farA", *TOY, "baselines.types=[]"])
    assert TASKS["eval"](plain.cfg).record_path == result.record_path


def test_bad_baseline_names_fail_before_any_work(toy_runs: Path) -> None:
    (cell,) = sweep_cells(None, [*TOY, "baselines.types=[empty,retreival]"])
    with pytest.raises(ValueError, match=r"unknown baseline\(s\) \['retreival'\]; valid choices: empty, constant"):
        TASKS["train"](cell.cfg)
    assert not toy_runs.exists()  # nothing prepared, nothing trained
    (cell,) = sweep_cells(None, ["task=eval", *TOY, "baselines.types=[mask]"])
    with pytest.raises(ValueError, match=r"unknown baseline\(s\) \['mask'\]"):
        TASKS["eval"](cell.cfg)


def test_the_printed_table_gives_a_baseline_one_row_where_every_topology_mode_scores_alike() -> None:
    """The empty baseline scores 0 in every mode: one ``all modes`` row. The constant baseline's TOP_ll differs
    between modes: a row per mode. A learned output keeps a row per mode even where they agree."""
    modes = ("v1.1", "remapped", "fixed")
    same = {"DET_l": 0.25, "TOP_ll": 0.1, "OLS_l": 0.2}
    metrics = {"mask": {m: dict(same) for m in modes},
               "empty": {m: {"DET_l": 0.0, "TOP_ll": 0.0, "OLS_l": 0.0} for m in modes},
               "constant": {m: {**same, "TOP_ll": t} for m, t in zip(modes, (0.1, 0.2, 0.3))}}
    rows = [line.split() for line in results_table(metrics).splitlines()[2:]]  # below the two header lines
    assert rows == [["mask", "v1.1", "25.0", "10.0", "20.0"], ["remapped", "25.0", "10.0", "20.0"],
                    ["fixed", "25.0", "10.0", "20.0"],
                    ["empty", "(baseline)", "all", "modes", "0.0", "0.0", "0.0"],
                    ["constant", "(baseline)", "v1.1", "25.0", "10.0", "20.0"], ["remapped", "25.0", "20.0", "20.0"],
                    ["fixed", "25.0", "30.0", "20.0"]]
