"""The OpenLane-V2 centerline evaluator: DET_l, DET_l_ch, TOP_ll, OLS_l (+ DET_t, TOP_lt, OLS).

Identical in its numbers to the official devkit (``openlanev2==2.1.0``, metric V1.1) and to the
TopoBDA / TopoMaskV3 authors' ``DET_l_ch`` / ``OLS_l`` (``docs/reference/openlane-v2-metrics.md``, "The
authors' DET_l_ch and OLS_l"); adds the ``remapped`` and ``fixed`` topology modes (same file, "Topology
modes").

It streams: each frame is validated, measured and reduced to a few small arrays (matches and
confidences per threshold, per-vertex topology APs) before the next is read, so memory beyond the
inputs themselves stays bounded as frames grow. Frames are independent until the global AP ranking,
so ``workers > 1`` splits them over processes.

Ties: every ranking reproduces the devkit's ``np.argsort(-x)`` under its NumPy 1.23 pin
(:mod:`topomask.metrics.argsort`), in the devkit's GT-dict frame order, so tied confidences are
ordered as on the official servers, independent of the installed NumPy.
"""

from __future__ import annotations

import itertools
import math
import multiprocessing
import os
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
from tqdm import tqdm

from topomask.metrics.detection import RankedDetections, match_frame
from topomask.metrics.distances import iou_distance_matrix, lane_distance_matrices
from topomask.metrics.schema import N_TRAFFIC_ATTRIBUTES, Frame, Inputs, load_inputs
from topomask.metrics.topology import TOPOLOGY_MODES, get_mode, gt_to_prediction, vertex_aps

FRECHET_THRESHOLDS = (1.0, 2.0, 3.0)
"""DET_l thresholds in metres (relaxed Fréchet)."""
CHAMFER_THRESHOLDS = (0.5, 1.0, 1.5)
"""DET_l_ch thresholds in metres (relaxed Chamfer; TopoBDA / TopoMaskV3)."""
IOU_THRESHOLD = 0.75
"""DET_t threshold on the IoU distance ``1 - IoU``."""


@dataclass
class FrameResult:
    """What one frame contributes to the dataset-level metrics.

    Attributes:
        n_gt_lanes: number of GT lanes.
        lane_confidence: (P,) prediction confidences.
        frechet_match / chamfer_match: per threshold, (P,) matched GT index or -1.
        traffic: per attribute 0..12, ``(matched (P_a,), confidence (P_a,), n_gt_a)``.
        has_traffic_gt: whether the frame has GT traffic elements.
        lclc_aps / lcte_aps: per mode, per-vertex APs of this frame over the three Fréchet thresholds.
    """

    n_gt_lanes: int
    lane_confidence: np.ndarray
    frechet_match: list[np.ndarray]
    chamfer_match: list[np.ndarray]
    traffic: list[tuple[np.ndarray, np.ndarray, int]]
    has_traffic_gt: bool
    lclc_aps: dict[str, np.ndarray]
    lcte_aps: dict[str, np.ndarray]


def evaluate_frame(gt: Frame, pred: Frame, modes: Sequence[str]) -> FrameResult:
    """Measure one frame: distances, per-threshold matches and per-vertex topology APs."""
    chamfer, frechet = lane_distance_matrices(gt.lanes, pred.lanes)
    n_gt = len(gt.lanes)
    frechet_match = [match_frame(frechet, pred.lane_confidence, t) for t in FRECHET_THRESHOLDS]
    chamfer_match = [match_frame(chamfer, pred.lane_confidence, t) for t in CHAMFER_THRESHOLDS]

    iou = iou_distance_matrix(gt.traffic_boxes, pred.traffic_boxes)
    te_match = match_frame(iou, pred.traffic_confidence, IOU_THRESHOLD)
    if len(gt.traffic_boxes) or len(pred.traffic_boxes):
        traffic = []
        for attribute in range(N_TRAFFIC_ATTRIBUTES):
            g = gt.traffic_attribute == attribute
            p = pred.traffic_attribute == attribute
            conf = pred.traffic_confidence[p]
            traffic.append((match_frame(iou[g][:, p], conf, IOU_THRESHOLD), conf, int(g.sum())))
    else:  # no element on either side: every attribute's (empty) match, as the loop gives it, at a 13th of its cost
        traffic = [(te_match, pred.traffic_confidence, 0)] * N_TRAFFIC_ATTRIBUTES
    te_inverse = gt_to_prediction(te_match, len(gt.traffic_boxes))

    lclc_aps: dict[str, np.ndarray] = {}
    lcte_aps: dict[str, np.ndarray] = {}
    for name in modes:
        mode = TOPOLOGY_MODES[name]
        lclc_scores = mode.transform(pred.topology_lclc)
        lcte_scores = mode.transform(pred.topology_lcte)
        lclc, lcte = [], []
        for matched in frechet_match:
            lane_inverse = gt_to_prediction(matched, n_gt)
            if n_gt:
                lclc.append(vertex_aps(gt.topology_lclc, lclc_scores, lane_inverse, lane_inverse, mode))
                if len(gt.traffic_boxes):
                    lcte.append(vertex_aps(gt.topology_lcte, lcte_scores, lane_inverse, te_inverse, mode))
        lclc_aps[name] = np.concatenate(lclc) if lclc else np.zeros(0)
        lcte_aps[name] = np.concatenate(lcte) if lcte else np.zeros(0)
    return FrameResult(n_gt, pred.lane_confidence, frechet_match, chamfer_match, traffic,
                       bool(len(gt.traffic_boxes)), lclc_aps, lcte_aps)


class _Accumulator:
    """Pools :class:`FrameResult` objects, in GT-dict order, into dataset-level metrics."""

    def __init__(self, modes: Sequence[str]) -> None:
        self.modes = list(modes)
        self.frechet = [RankedDetections.empty() for _ in FRECHET_THRESHOLDS]
        self.chamfer = [RankedDetections.empty() for _ in CHAMFER_THRESHOLDS]
        self.traffic = [RankedDetections.empty() for _ in range(N_TRAFFIC_ATTRIBUTES)]
        self.lclc: dict[str, list[np.ndarray]] = {m: [] for m in self.modes}
        self.lcte: dict[str, list[np.ndarray]] = {m: [] for m in self.modes}
        self.has_traffic_gt = False
        self.frames = 0

    def add(self, r: FrameResult) -> None:
        for ranked, matched in zip(self.frechet, r.frechet_match):
            ranked.add(matched, r.lane_confidence, r.n_gt_lanes)
        for ranked, matched in zip(self.chamfer, r.chamfer_match):
            ranked.add(matched, r.lane_confidence, r.n_gt_lanes)
        for ranked, (matched, conf, n_gt) in zip(self.traffic, r.traffic):
            ranked.add(matched, conf, n_gt)
        for m in self.modes:
            self.lclc[m].append(r.lclc_aps[m])
            self.lcte[m].append(r.lcte_aps[m])
        self.has_traffic_gt |= r.has_traffic_gt
        self.frames += 1

    def compact(self) -> _Accumulator:
        """Concatenate the per-frame arrays (same order), so a worker returns a few arrays, not thousands."""
        for ranked in (*self.frechet, *self.chamfer, *self.traffic):
            ranked.compact()
        for pooled in (self.lclc, self.lcte):
            for m in self.modes:
                pooled[m] = [np.concatenate(pooled[m])] if pooled[m] else []
        return self

    def merge(self, other: _Accumulator) -> None:
        """Append ``other`` (the frames that follow this one's, in GT order): identical to adding them."""
        for mine, theirs in zip((*self.frechet, *self.chamfer, *self.traffic),
                                (*other.frechet, *other.chamfer, *other.traffic)):
            mine.extend(theirs)
        for m in self.modes:
            self.lclc[m].extend(other.lclc[m])
            self.lcte[m].extend(other.lcte[m])
        self.has_traffic_gt |= other.has_traffic_gt
        self.frames += other.frames

    def results(self) -> dict[str, dict[str, Any]]:
        lane_ranking = self.frechet[0].ranking()  # every lane threshold pools the same confidences
        det_l_per = [ranked.average_precision(lane_ranking) for ranked in self.frechet]
        det_ch_per = [ranked.average_precision(lane_ranking) for ranked in self.chamfer]
        det_l = float(np.asarray(det_l_per, dtype=np.float32).mean())
        det_l_ch = float(np.asarray(det_ch_per, dtype=np.float32).mean())
        det_t = float(np.asarray([r.average_precision() for r in self.traffic], dtype=np.float32).mean())
        out = {}
        for m in self.modes:
            top_ll = _mean_or_zero(self.lclc[m])
            metrics: dict[str, Any] = {
                "frames": self.frames,
                "DET_l": det_l,
                "DET_l_ch": det_l_ch,
                "TOP_ll": top_ll,
                "OLS_l": (det_l + det_l_ch + math.sqrt(top_ll)) / 3,
                "DET_l_per_threshold": {str(t): float(ap) for t, ap in zip(FRECHET_THRESHOLDS, det_l_per)},
                "DET_l_ch_per_threshold": {str(t): float(ap) for t, ap in zip(CHAMFER_THRESHOLDS, det_ch_per)},
                "topology": m,
            }
            if self.has_traffic_gt:
                top_lt = _mean_or_zero(self.lcte[m])
                metrics["DET_t"] = det_t
                metrics["TOP_lt"] = top_lt
                metrics["OLS"] = (det_l + det_t + math.sqrt(top_ll) + math.sqrt(top_lt)) / 4
            out[m] = metrics
        return out


def _mean_or_zero(chunks: list[np.ndarray]) -> float:
    values = np.concatenate(chunks) if chunks else np.zeros(0)
    return float(values.mean()) if values.size else 0.0


_WORKER_INPUTS: Inputs | None = None


def _evaluate_block(args: tuple[list[Any], tuple[str, ...]]) -> _Accumulator:
    """A worker's job: a contiguous block of frames pooled into one compact partial accumulator."""
    block, modes = args
    assert _WORKER_INPUTS is not None
    acc = _Accumulator(modes)
    for t in block:
        acc.add(evaluate_frame(_WORKER_INPUTS.gt_frame(t), _WORKER_INPUTS.pred_frame(t), modes))
    return acc.compact()


def _partial_results(inputs: Inputs, modes: tuple[str, ...], workers: int) -> Iterator[_Accumulator]:
    """Partial accumulators of consecutive frame blocks, in GT-dict order, from ``workers`` processes.

    The frames are cut into ``8 * workers`` contiguous blocks, evaluated in forked processes that
    inherit the inputs (nothing is pickled on the way in) and pooled there, so only a few arrays per
    block come back; merging the blocks in order gives exactly the serial result, ties included (the
    AP ranks the concatenation).
    """
    tokens = list(inputs.gt.keys())
    global _WORKER_INPUTS
    _WORKER_INPUTS = inputs
    bounds = np.linspace(0, len(tokens), 8 * workers + 1).astype(int)
    blocks = [tokens[a:b] for a, b in itertools.pairwise(bounds) if b > a]
    try:
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork")) as pool:
            yield from pool.map(_evaluate_block, [(block, modes) for block in blocks])
    finally:
        _WORKER_INPUTS = None


def evaluate_modes(
    ground_truth: Any,
    predictions: Any,
    modes: Sequence[str] = tuple(TOPOLOGY_MODES),
    *,
    workers: int = 1,
    progress: bool = False,
) -> dict[str, dict[str, Any]]:
    """Evaluate once, reporting the topology metrics in several modes.

    Args:
        ground_truth: GT pickle path or dict ``{token: {'annotation': ...}}``.
        predictions: submission pickle path, submission dict, or its ``results`` dict.
        modes: topology modes (``v1.1``, ``remapped``, ``fixed``).
        workers: processes to split frames over (``fork``; 1 = in process).
        progress: show a progress bar over frames.

    Returns:
        ``{mode: metrics}``; each metrics dict has ``DET_l, DET_l_ch, TOP_ll, OLS_l,
        DET_l_per_threshold, DET_l_ch_per_threshold, frames, topology`` and, when the GT has traffic
        elements, ``DET_t, TOP_lt, OLS``. Values are fractions in [0, 1].
    """
    modes = tuple(get_mode(m).name for m in modes)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    inputs = load_inputs(ground_truth, predictions)
    if workers > 1 and multiprocessing.get_start_method(allow_none=True) not in (None, "fork"):
        workers = 1 if os.name != "posix" else workers
    acc = _Accumulator(modes)
    with tqdm(total=len(inputs.gt), desc="evaluating frames", unit="frame", delay=1.0, disable=not progress) as bar:
        if workers > 1 and len(inputs.gt) >= 2 * workers:
            for partial in _partial_results(inputs, modes, workers):
                acc.merge(partial)
                bar.update(partial.frames)
        else:
            for token in inputs.gt:
                acc.add(evaluate_frame(inputs.gt_frame(token), inputs.pred_frame(token), modes))
                bar.update(1)
    return acc.results()


def evaluate(ground_truth: Any, predictions: Any, topology: str = "v1.1", *, workers: int = 1,
             progress: bool = False) -> dict[str, Any]:
    """Evaluate predictions against ground truth in one topology mode.

    See :func:`evaluate_modes` for the arguments and the returned keys.
    """
    return evaluate_modes(ground_truth, predictions, (topology,), workers=workers, progress=progress)[
        get_mode(topology).name
    ]
