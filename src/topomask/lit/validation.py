"""Validation scoring: decode raw outputs into submissions and score them in every topology mode.

Attached to :class:`topomask.lit.module.TopoMaskModule` as ``val_scorer``; called with the merged
raw outputs of a validation epoch. Every output type (``bezier``, ``mask``, ``fusion``) is decoded
with the mask representation's decoder, optionally written as an OpenLane-V2 submission pickle
(atomically), and scored by :func:`topomask.metrics.evaluate_modes` in each topology mode
(``v1.1``, ``remapped``, ``fixed``).
"""

from __future__ import annotations

import os
from collections.abc import Hashable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from topomask.io import write_pickle_atomic
from topomask.lit.predictions import OUTPUT_TYPES, decode_options, submission
from topomask.metrics import TOPOLOGY_MODES, evaluate_modes
from topomask.raster import BevGrid


def _numpy(frame: Mapping[str, Any]) -> dict[str, np.ndarray]:
    return {k: v.detach().cpu().numpy() if hasattr(v, "detach") else np.asarray(v) for k, v in frame.items()}


class ValidationScorer:
    """Decode + score callable.

    Args:
        ground_truth: OpenLane-V2 GT ``{key: frame}`` of the validation frames (extra frames are ignored).
        grid: the BEV grid of the raw outputs.
        output_types: subset of ``("bezier", "mask", "fusion")``.
        topology_modes: subset of ``("v1.1", "remapped", "fixed")``.
        decode: ``conf/decode`` settings (τ, proposals, post-processing, points, offset / height use).
        min_score: class-confidence threshold of predicted lanes.
        out_dir: where submissions are written as ``<output_type>.pkl`` (None = not written).
    """

    def __init__(self, ground_truth: Mapping[Hashable, Any], grid: BevGrid,
                 output_types: Sequence[str] = OUTPUT_TYPES, topology_modes: Sequence[str] = tuple(TOPOLOGY_MODES),
                 decode: Mapping[str, Any] | None = None, min_score: float = 0.0,
                 out_dir: str | os.PathLike[str] | None = None) -> None:
        unknown = [t for t in output_types if t not in OUTPUT_TYPES]
        if unknown:
            raise ValueError(f"unknown output types {unknown}; valid: {list(OUTPUT_TYPES)}")
        self.ground_truth, self.grid = ground_truth, grid
        self.output_types, self.topology_modes = tuple(output_types), tuple(topology_modes)
        self.options, self.use_offset, self.use_height = decode_options(decode or {})
        self.min_score = min_score
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.last: dict[str, dict[str, dict[str, Any]]] = {}

    def __call__(self, raw: Mapping[Hashable, Mapping[str, Any]]) -> dict[str, float]:
        """Flat metrics ``{"<output>/<mode>/<metric>": value}``; the full results stay in :attr:`last`."""
        frames = {key: _numpy(frame) for key, frame in raw.items()}
        missing = [k for k in frames if k not in self.ground_truth]
        if missing:
            raise KeyError(f"validation frames without ground truth: {missing[:3]}")
        gt = {key: self.ground_truth[key] for key in frames}
        flat: dict[str, float] = {}
        self.last = {}
        for output_type in self.output_types:
            sub = submission(frames, self.grid, output_type, self.options, self.use_offset, self.use_height,
                             self.min_score)
            if self.out_dir is not None:
                write_pickle_atomic(self.out_dir / f"{output_type}.pkl", sub)
            results = evaluate_modes(gt, sub, self.topology_modes)
            self.last[output_type] = results
            for mode, metrics in results.items():
                for name, value in metrics.items():
                    if isinstance(value, (int, float, np.floating)):
                        flat[f"{output_type}/{mode}/{name}"] = float(value)
        return flat
