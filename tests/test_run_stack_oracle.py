"""The oracle through the harness: a perfect network's raw outputs, put into a trained run's raw-output cache, are
re-decoded and re-scored by ``task=eval`` (``topomask.harness.tasks.evaluate``) on the real stack.

The run is the shared one-step training of ``tests/e2e_stack.py`` (tiny world, ``range=r100
sensor=camera_lidar``); its cache is overwritten with :func:`e2e_stack.oracle_raw`: the datamodule's raster
targets of every val frame as the network's outputs (masks, offsets, heights, Bezier control points, the GT
lane-lane topology). Every even-numbered lane has mask probability 1 and every odd-numbered one 0.9 (a perfect
mask, less sure), so ``decode.tau`` decides which lanes the mask path keeps: at tau 0.5 all of them, at 0.99
only the certain ones, while the Bezier path ignores tau and fusion falls back to the Bezier path (TopoMaskV3's
fusion of the two outputs, paper §3.5) where a mask is empty. The oracle measures the representation and the
harness, not learning: detection and topology must be (near) perfect wherever the mask is kept.
"""

from __future__ import annotations

from pathlib import Path

import lightning.pytorch as pl
import pytest
from omegaconf import OmegaConf

from tests.e2e_stack import TrainedRun, oracle_raw, recompose, session_root, trained_run
from topomask.harness import raw_cache
from topomask.harness.jobs import data_key
from topomask.harness.pipeline import builder
from topomask.harness.tasks import TASKS, _load_trained, score

UNCERTAIN_PROB = 0.9
"""Mask probability of every odd-numbered oracle lane: kept at tau 0.5, dropped from the mask path at 0.99."""
OUTPUTS = ("bezier", "mask", "fusion")
MODES = ("v1.1", "remapped", "fixed")


@pytest.fixture(scope="module")
def oracle_run(tmp_path_factory: pytest.TempPathFactory) -> TrainedRun:
    """The shared trained run with the oracle's raw outputs in its cache (in place of the network's)."""
    run = trained_run(session_root(tmp_path_factory))
    raw = oracle_raw(run.cell.cfg, UNCERTAIN_PROB)
    assert set(raw) == set(run.network_raw)
    raw_cache.write_frames(raw_cache.cache_path(run.job_dir, data_key(run.cell.cfg)), raw)
    return run


def _eval(run: TrainedRun, tau: float) -> dict[str, dict[str, dict[str, float]]]:
    """``task=eval decode.tau=<tau>`` of ``run``: ``metrics[output][mode][metric]``, checked to come from the cache."""
    cell = recompose(run.cell, "task=eval", f"decode.tau={tau}")
    result = TASKS[cell.cfg.task](cell.cfg, list(cell.overrides))
    assert result.action == "evaluated" and result.trained_dir == run.job_dir
    assert result.record.network_batches == 0 and result.record.config["decode"]["tau"] == tau
    return result.record.metrics


@pytest.mark.slow
def test_oracle_raw_outputs_score_perfectly_through_task_eval(oracle_run: TrainedRun) -> None:
    low, high = _eval(oracle_run, 0.5), _eval(oracle_run, 0.99)
    assert set(low) == set(OUTPUTS)
    for output in OUTPUTS:
        for mode in MODES:
            assert low[output][mode]["DET_l"] >= 0.99, (output, mode, low[output][mode])
            assert low[output][mode]["TOP_ll"] >= 0.99, (output, mode, low[output][mode])
    # tau 0.99 drops the odd-numbered lanes from the mask path only
    assert high != low
    assert high["mask"]["v1.1"]["DET_l"] < 0.75, high["mask"]["v1.1"]
    assert high["bezier"] == low["bezier"]
    assert high["fusion"]["v1.1"]["DET_l"] >= 0.99, high["fusion"]["v1.1"]


def _live_network_outputs(run: TrainedRun) -> dict:
    """The trained network's raw outputs on the val frames as ``predict_step`` returns them (dense, in memory)."""
    train_cfg = OmegaConf.create(run.record.config)
    trainer = pl.Trainer(accelerator="cpu", logger=False, enable_progress_bar=False, enable_model_summary=False)
    batches = trainer.predict(_load_trained(train_cfg, run.job_dir), datamodule=builder(run.cell.cfg, "datamodule")(
        run.cell.cfg))
    return {key: raw_cache.to_numpy(dict(frame)) for batch in batches for key, frame in batch.items()}


@pytest.mark.slow
@pytest.mark.parametrize(("tau", "proposals"), [(0.01, "multiple"), (0.5, "multiple"), (0.95, "multiple"),
                                               (0.01, "single"), (0.5, "single")])
def test_the_sparse_cache_scores_as_the_dense_outputs(oracle_run: TrainedRun, tmp_path: Path, tau: float,
                                                      proposals: str) -> None:
    """Every metric of every output type and topology mode, decoded from the cache file (sparse: only the pixels at
    probability >= 0.01), equals the metric decoded from the outputs in memory: the oracle's and the trained
    network's (one step: masks near 0.5 almost everywhere, the densest case). The single-proposal decoder reads
    offsets and heights between mask pixels too (:func:`topomask.harness.raw_cache.single_proposal_cells`)."""
    cfg = recompose(oracle_run.cell, "task=eval", f"decode.tau={tau}", f"decode.proposals={proposals}").cfg
    oracle_cache = raw_cache.RawCache(raw_cache.cache_path(oracle_run.job_dir, data_key(cfg)))
    assert score(cfg, oracle_cache) == score(cfg, oracle_raw(cfg, UNCERTAIN_PROB))
    live = _live_network_outputs(oracle_run)
    network_cache = raw_cache.write_frames(tmp_path / "network.frames", live)
    assert network_cache.min_prob == 0.01 and set(network_cache) == set(live)
    assert score(cfg, network_cache) == score(cfg, live)
