"""Helpers of the end-to-end tests on topomask's own stack (``tests/test_run_stack_oracle.py``,
``tests/test_sweep_cells.py``, ``tests/test_lane_dividers.py``).

* One folder per test session holds the tiny synthetic world, its GT (every range / split asked for,
  built on first use by :mod:`topomask.harness.stack`) and the runs, so the three modules build the world once.
* :func:`compose` makes a job config exactly as ``python -m topomask.run <overrides>`` composes it, on the tiny
  world with the tiny model, no baselines, and the session folder's ``paths``.
* :func:`trained_run`: the one real training job of these tests (``range=r100 sensor=camera_lidar``, one
  optimisation step), shared by the sweep-cell and the oracle tests.
* :func:`oracle_raw`: a perfect network's raw outputs (docs/model.md, "Raw outputs") from the raster targets the
  datamodule builds for each val frame, for the harness's raw-output cache.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from omegaconf import DictConfig

from topomask.harness import raw_cache, stack
from topomask.harness.jobs import data_key
from topomask.harness.records import read_record
from topomask.harness.sweeps import Cell, compose_cell, composer
from topomask.harness.tasks import TASKS
from topomask.model.targets import LaneTargets

BASE = ("data=synthetic_tiny", "model=tiny_recipe", "trainer.enable_progress_bar=false", "baselines.types=[]")
"""Overrides of every job here: the tiny world and the smallest model preset; no baselines (not under test)."""
JOB = ("sweeps=sensor_modalities_long_range", "split=original", "range=r100", "sensor=camera_lidar",
       "trainer.max_steps=1")
"""The one real training job: the long-range camera + LiDAR cell of ``sweeps=sensor_modalities_long_range``."""
NUM_DIRECTIONS = 4
_SESSION: dict[str, Any] = {}


def session_root(factory: pytest.TempPathFactory) -> Path:
    """The session's folder of world, GT and runs (made on the first call, the same folder afterwards)."""
    if "root" not in _SESSION:
        _SESSION["root"] = factory.mktemp("e2e-stack")
    return _SESSION["root"]


def path_overrides(root: Path) -> list[str]:
    """``paths.*`` overrides that put runs and caches (world, GT, raw outputs) under ``root``."""
    return [f"paths.runs_dir={root / 'runs'}", f"paths.cache_dir={root / 'cache'}"]


def compose(root: Path, *overrides: str) -> Cell:
    """The job config of ``BASE + overrides`` (keys BASE does not set), runs and caches under ``root``."""
    with composer():
        return compose_cell([*BASE, *overrides, *path_overrides(root)])


def recompose(cell: Cell, *overrides: str) -> Cell:
    """``cell``'s job with ``overrides`` added (keys ``cell`` does not set, e.g. ``task=eval decode.tau=0.5``)."""
    with composer():
        return compose_cell([*cell.overrides, *overrides])


@dataclass(frozen=True)
class TrainedRun:
    """The shared training job: its config, folder, train record, and the network's raw outputs as cached."""

    cell: Cell
    job_dir: Path
    record: Any
    network_raw: raw_cache.RawOutputs


def trained_run(root: Path) -> TrainedRun:
    """Train :data:`JOB` once per session through ``TASKS["train"]`` (fit, raw-output cache, evaluation, record)."""
    if "trained" not in _SESSION:
        cell = compose(root, *JOB)
        result = TASKS["train"](cell.cfg, list(cell.overrides))
        assert result.trained_dir is not None and result.action == "trained"
        # in memory: the oracle tests replace the file
        network_raw = dict(raw_cache.RawCache(raw_cache.cache_path(result.trained_dir, data_key(cell.cfg))))
        _SESSION["trained"] = TrainedRun(cell, result.trained_dir, read_record(result.trained_dir), network_raw)
    return _SESSION["trained"]


def oracle_frame(targets: LaneTargets, mask_prob: np.ndarray, offsets: bool = True,
                 heights: bool = True) -> dict[str, np.ndarray]:
    """A perfect network's raw outputs for one frame's ``L`` target lanes, one query per lane.

    Args:
        targets: the frame's raster targets on the BEV grid (``H x W`` cells).
        mask_prob: ``(L,)`` probability given to each lane's mask pixels (0 outside the mask): 1 is a certain
            perfect mask; a lower value keeps the shape but drops the lane from the mask path at ``tau`` above it.
        offsets, heights: include the dense offset / height fields (heads on).

    Returns:
        ``scores (L,)`` 1, ``labels (L,)`` the target quad directions, ``class_probs (L, 5)`` one-hot,
        ``query_index (L,)``, ``masks (L, H, W)`` float16 probabilities, ``offsets (L, 2, H, W)`` float16 pixels
        ``(dr, dc)``, ``heights (L, H, W)`` float16 normalised, ``beziers (L, 4, 3)`` float32 normalised control
        points, ``topology (L, L)`` float32, the GT lane-lane adjacency (row = predecessor).
    """
    n = len(targets)
    if np.shape(mask_prob) != (n,):
        raise ValueError(f"oracle_frame: mask_prob must have shape ({n},) (one per lane), got {np.shape(mask_prob)}")
    labels = targets.labels.numpy()
    frame = {
        "scores": np.ones(n, dtype=np.float32),
        "labels": labels.astype(np.int64),
        "class_probs": np.eye(NUM_DIRECTIONS + 1, dtype=np.float32)[labels],
        "query_index": np.arange(n, dtype=np.int64),
        "masks": (targets.masks.numpy() * np.asarray(mask_prob, dtype=np.float32)[:, None, None]).astype(np.float16),
        "beziers": targets.beziers.numpy().astype(np.float32),
        "topology": targets.topology.numpy().astype(np.float32),
    }
    if offsets:
        frame["offsets"] = targets.offsets.numpy().astype(np.float16)
    if heights:
        frame["heights"] = targets.heights.numpy().astype(np.float16)
    return frame


def oracle_raw(cfg: DictConfig, uncertain_prob: float = 1.0) -> raw_cache.RawOutputs:
    """Oracle raw outputs ``{frame_key: outputs}`` of every val frame of ``cfg``, from the targets its datamodule
    builds (``data.representation``'s lines on ``cfg``'s grid); odd-numbered lanes get mask probability
    ``uncertain_prob``, the others 1. Offsets / heights are included when ``cfg.heads`` has those heads."""
    datamodule = stack.datamodule(cfg)
    datamodule.setup("validate")
    dataset = datamodule.datasets["val"]
    raw = {}
    for key in dataset.keys:
        targets = dataset.targets(key)
        prob = np.where(np.arange(len(targets)) % 2 == 1, uncertain_prob, 1.0)
        raw[key] = oracle_frame(targets, prob, bool(cfg.heads.offset), bool(cfg.heads.height))
    return raw
