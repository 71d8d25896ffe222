"""Cache of a trained run's raw per-query network outputs on an evaluation set.

The eval task re-decodes these under other decoding settings (τ, post-processing, proposals) and
re-scores them under other topology modes, so threshold / post-processing / proposal / remapping
tables never re-run the network. The cache lives in the training run's folder, keyed by the
evaluation data (``jobs.data_key``), and is written atomically: a half-written cache is never read.

Raw outputs are ``{frame_key: {name: np.ndarray}}`` as the LightningModule's ``predict_step``
returns them (tensors are moved to CPU numpy here).
"""

from __future__ import annotations

import pickle
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from topomask.io import write_pickle_atomic

RawOutputs = dict[Any, dict[str, Any]]
RAW_DIR = "raw_outputs"


def cache_path(trained_dir: Path, key: str) -> Path:
    return trained_dir / RAW_DIR / f"{key}.pkl"


def to_numpy(value: Any) -> Any:
    """Tensors (any device) -> numpy; containers recursively; everything else unchanged."""
    if hasattr(value, "detach") and hasattr(value, "cpu"):
        return value.detach().cpu().numpy()
    if isinstance(value, Mapping):
        return {k: to_numpy(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(to_numpy(v) for v in value)
    return value


def merge_batches(batches: Iterable[Mapping[Any, Mapping[str, Any]]]) -> RawOutputs:
    """Merge per-batch ``{frame_key: outputs}`` dicts; a frame key seen twice is an error."""
    merged: RawOutputs = {}
    for batch in batches:
        if not isinstance(batch, Mapping):
            raise TypeError(
                f"predict_step must return {{frame_key: {{name: array}}}} per batch, got {type(batch).__name__}"
            )
        for key, outputs in batch.items():
            if key in merged:
                raise ValueError(f"raw outputs: frame {key!r} returned twice by predict_step")
            merged[key] = to_numpy(dict(outputs))
    return merged


def load_or_compute(path: Path, compute: Callable[[], tuple[RawOutputs, int]]) -> tuple[RawOutputs, int]:
    """The cached raw outputs at ``path``, or ``compute()`` written there.

    ``compute`` returns (raw outputs, number of batches pushed through the network).
    Returns (raw outputs, network batches run now: 0 on a cache hit).
    """
    if path.is_file():
        with path.open("rb") as fh:
            raw = pickle.load(fh)
        return raw, 0
    raw, batches = compute()
    for key, outputs in raw.items():
        for name, value in outputs.items():
            if isinstance(value, np.ndarray) and value.dtype.kind == "f" and np.isnan(value).any():
                raise ValueError(f"raw outputs: frame {key!r} field {name!r} contains NaN")
    write_pickle_atomic(path, raw)
    return raw, batches
