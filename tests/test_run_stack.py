"""The harness on topomask's own stack: tiny synthetic world -> GT -> tiny TopoMaskV3 -> records.

Two optimisation steps only: this checks the wiring (world and GT built on first use, training,
raw-output cache, Bezier / mask / fusion decoding, scoring in every topology mode, re-decoding
without the network, report, pictures), not the scores. The commands run in this process (their entry points
with their arguments; no interpreter start-up of ~7 s each).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shlex
from pathlib import Path

import pytest

import topomask.diagnose as diagnose
import topomask.report as report
import topomask.viz as viz
from tests.harness.toy_cli import InProcessRun, run_in_process

# sensor=camera: the threshold table below pins it (a camera-only paper table); the recipe's default camera+LiDAR
# path runs end to end through the harness in tests/test_generalization.py
ARGS = ["data=synthetic_tiny", "sensor=camera", "trainer.max_steps=2", "checkpoint_every_n_steps=1",
        "trainer.enable_progress_bar=false"]
METRICS = {"DET_l", "DET_l_ch", "TOP_ll", "OLS_l"}


def _run(args: list[str], cwd: Path, monkeypatch: pytest.MonkeyPatch) -> InProcessRun:
    """``python -m topomask.run <args>`` in ``cwd`` (runs and cache under it), in this process."""
    env = dict(os.environ, TOPOMASK_RUNS=str(cwd / "runs"), TOPOMASK_CACHE=str(cwd / "cache"))
    return run_in_process(args, cwd, monkeypatch, env=env)


@pytest.mark.slow
def test_tiny_run_on_the_real_stack(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    first = _run(ARGS, tmp_path, monkeypatch)
    for word in ("bezier", "mask", "fusion", "v1.1", "remapped", "fixed", "OLS_l", "record"):
        assert word in first.stdout
    runs = tmp_path / "runs"
    (train_record,) = runs.glob("train/*/final_metrics.json")
    # the training job's last lines: its evaluation record, then the viz command of its run (run below as printed)
    *_, record_line, viz_line = first.stdout.splitlines()
    (eval_record,) = runs.glob("train/*/eval/*/final_metrics.json")
    assert record_line == f"[topomask] trained: record {eval_record.relative_to(tmp_path)}"
    command = shlex.split(viz_line.removeprefix("[topomask] pictures: ").split("   ")[0])
    assert command == ["python", "-m", "topomask.viz", str(train_record.parent.relative_to(tmp_path))]
    trained = json.loads(train_record.read_text())
    assert trained["steps"] == 2 and trained["network_batches"] > 0
    assert list(trained["metrics"]) == ["bezier", "mask", "fusion", "empty", "constant", "retrieval"]
    retrieval = trained["metrics"]["retrieval"]["v1.1"]
    assert all(trained["metrics"]["empty"]["fixed"][m] == 0.0 for m in METRICS)
    assert "retrieval (baseline)" in first.stdout
    for modes in trained["metrics"].values():
        assert set(modes) == {"v1.1", "remapped", "fixed"}
        for values in modes.values():
            assert set(values) >= METRICS and all(0.0 <= values[m] <= 1.0 for m in METRICS)
    (prepared,) = runs.glob("prepare/*/final_metrics.json")
    stats = json.loads(prepared.read_text())["metrics"]
    assert stats["n_train"] > 0 and stats["n_val"] > 0 and 0.0 <= stats["overlap_5m"] <= 1.0
    # retrieval copies the nearest training frame's lanes: it matches lanes exactly where val overlaps train
    assert retrieval["DET_l"] > 0.0 or stats["overlap_5m"] == 0.0

    _run(["-m", "task=eval", "decode.tau=0.5,0.9", *ARGS], tmp_path, monkeypatch)
    evals = [json.loads(p.read_text()) for p in runs.glob("train/*/eval/*/final_metrics.json")]
    redecoded = [e for e in evals if e["config"]["decode"]["tau"] in (0.5, 0.9)]
    assert len(redecoded) == 2 and all(e["network_batches"] == 0 for e in redecoded)

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("TOPOMASK_RUNS", str(runs))
    monkeypatch.setenv("TOPOMASK_CACHE", str(tmp_path / "cache"))
    paths = report.build_table("threshold", ARGS, tmp_path / "reports", allow_partial=True, figures=1)
    md = paths["md"].read_text()
    assert "| 0.5 |" in md and "| 0.9 |" in md and "| 0.01 | -- |" in md
    linked = [line[line.index("(") + 1 : -1] for line in md.splitlines() if line.startswith("![")]
    assert len(linked) == 2 and all((tmp_path / "reports" / link).is_file() for link in linked)

    pictures = io.StringIO()  # the printed python -m topomask.viz command
    with contextlib.redirect_stdout(pictures):
        assert viz.main([*command[3:], "--output-type", "fusion", "--out", "figs"]) == 0
    written = [tmp_path / line for line in pictures.getvalue().split() if line.endswith(".png")]
    assert len(written) == 2 and all(p.stat().st_size > 1000 for p in written)

    # the extent diagnosis of the same run: every evaluation frame and GT lane, the confident predictions counted
    cfg, raw, gt = viz.run_inputs(train_record.parent, [])
    results = viz.decode_frames(cfg, raw, "mask")
    with contextlib.redirect_stdout(io.StringIO()) as printed:
        assert diagnose.main([str(train_record.parent), "--min-confidence", "0.1", "--json", "diag.json"]) == 0
    figures = json.loads((tmp_path / "diag.json").read_text())
    assert figures["frames"] == len(gt) > 0
    assert figures["gt_lanes"] == sum(len(f["annotation"]["lane_centerline"]) for f in gt.values()) > 0
    assert figures["predictions"] == sum(lane["confidence"] >= 0.1 for r in results.values()
                                         for lane in r["predictions"]["lane_centerline"])
    assert f"{figures['frames']} frames, {figures['gt_lanes']} GT lanes" in printed.getvalue()
    assert diagnose.main([str(tmp_path / "runs")]) == 1  # not a training run: a message, no traceback
