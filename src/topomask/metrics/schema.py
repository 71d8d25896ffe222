"""Loading and validating OpenLane-V2 ground truth and submissions.

Formats: ``docs/reference/openlane-v2-metrics.md``, "Inputs" (devkit ``collect.py`` output and ``check.py`` rules).

Every error is an :class:`EvaluationInputError` naming the source file (when there is one), the
frame token, the instance id and what was expected. Nothing is dropped silently: a frame or an
instance the evaluator cannot score is an error, not a skip.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from topomask.io import load_pickle

LANE = "lane_centerline"
TRAFFIC = "traffic_element"
TOPO_LCLC = "topology_lclc"
TOPO_LCTE = "topology_lcte"
N_TRAFFIC_ATTRIBUTES = 13


class EvaluationInputError(ValueError):
    """Malformed ground truth or predictions."""


@dataclass
class Frame:
    """One frame's validated lanes, traffic elements and topology (GT or predictions).

    Attributes:
        token: the frame key ``(split, segment_id, timestamp)``.
        lanes: lane polylines, each (K, 3), ego frame, metres (the dtype given).
        lane_confidence: (L,) float64 (predictions only; empty for GT).
        traffic_boxes: (T, 2, 2) boxes ``[[x1, y1], [x2, y2]]`` in front-image pixels.
        traffic_attribute: (T,) int64 attribute in 0..12.
        traffic_confidence: (T,) float64 (predictions only).
        topology_lclc: (L, L), GT int8 0/1 or predicted confidences in [0, 1].
        topology_lcte: (L, T), as above.
    """

    token: Any
    lanes: list[np.ndarray]
    lane_confidence: np.ndarray
    traffic_boxes: np.ndarray
    traffic_attribute: np.ndarray
    traffic_confidence: np.ndarray
    topology_lclc: np.ndarray
    topology_lcte: np.ndarray
    lane_ids: list[Any] = field(default_factory=list)


def _load_pickle(source: str | os.PathLike[str], what: str) -> Any:
    path = Path(source)
    if not path.is_file():
        raise EvaluationInputError(f"{what} file {path} does not exist")
    try:
        with path.open("rb") as fh:
            return load_pickle(fh)
    except Exception as exc:  # pickle raises many types on corrupt input
        raise EvaluationInputError(f"{what} file {path} is not a readable pickle: {exc}") from exc


def _where(source: str | None, token: Any) -> str:
    return f"{source + ': ' if source else ''}frame {token!r}"


def _require(mapping: Any, key: str, where: str) -> Any:
    if type(mapping) is not dict and not isinstance(mapping, Mapping):
        raise EvaluationInputError(f"{where}: expected a dict, got {type(mapping).__name__}")
    try:
        return mapping[key]
    except KeyError:
        raise EvaluationInputError(f"{where}: missing key {key!r}") from None


def _points(value: Any, where: str, shape_last: tuple[int, ...], min_rows: int) -> np.ndarray:
    """Check type and shape of one instance's points (finiteness is checked per frame, see ``_finite``)."""
    if not isinstance(value, np.ndarray):
        raise EvaluationInputError(f"{where}: 'points' must be a numpy array, got {type(value).__name__}")
    if value.ndim != 1 + len(shape_last) or value.shape[1:] != shape_last or value.shape[0] < min_rows:
        dims = ", ".join(str(d) for d in shape_last)
        raise EvaluationInputError(
            f"{where}: 'points' must have shape (K >= {min_rows}, {dims}), got {value.shape}"
        )
    if value.dtype.kind not in "fiu":
        raise EvaluationInputError(f"{where}: 'points' must be numeric, got dtype {value.dtype}")
    return value


def _all_finite(arrays: list[np.ndarray]) -> bool:
    """One vectorised NaN/inf check over a frame's instances' points."""
    return not arrays or bool(np.isfinite(np.concatenate(arrays)).all())


def _finite(arrays: list[np.ndarray], wheres: list[str]) -> None:
    """:func:`_all_finite`; on failure, name the first bad instance."""
    if not _all_finite(arrays):
        bad = next(k for k, a in enumerate(arrays) if not np.isfinite(a).all())
        raise EvaluationInputError(f"{wheres[bad]}: 'points' must be finite numbers (found NaN/inf)")


def _confidence(item: Mapping[str, Any], where: str) -> float:
    value = _require(item, "confidence", where)
    try:
        conf = float(value)
    except (TypeError, ValueError):
        raise EvaluationInputError(f"{where}: 'confidence' must be a number, got {value!r}") from None
    if not math.isfinite(conf):
        raise EvaluationInputError(f"{where}: 'confidence' must be finite, got {conf}")
    return conf


def _matrix(value: Any, where: str, name: str, shape: tuple[int, int], is_prediction: bool) -> np.ndarray:
    if not isinstance(value, np.ndarray):
        raise EvaluationInputError(f"{where}: {name!r} must be a numpy array, got {type(value).__name__}")
    if value.shape != shape:
        raise EvaluationInputError(f"{where}: {name!r} must have shape {shape} (list order), got {value.shape}")
    if value.size:
        if not np.issubdtype(value.dtype, np.number) and value.dtype != bool:
            raise EvaluationInputError(f"{where}: {name!r} must be numeric, got dtype {value.dtype}")
        finite = np.all(np.isfinite(value))
        if not finite or value.min() < 0 or value.max() > 1:
            kind = "confidences in [0, 1]" if is_prediction else "0/1 entries"
            raise EvaluationInputError(f"{where}: {name!r} must hold {kind}")
        if not is_prediction and not np.all((value == 0) | (value == 1)):
            raise EvaluationInputError(f"{where}: {name!r} must hold 0/1 entries")
    return value


def _unique_id(item: Any, where: str, index: int, seen: dict[Any, str], kind: str) -> tuple[Any, str]:
    """Read an instance's id, reject duplicates within the frame, and return ``(id, where)``."""
    instance_id = _require(item, "id", f"{where}[{index}]")
    item_where = f"{where} id {instance_id!r}"
    if instance_id in seen:
        raise EvaluationInputError(f"{item_where}: duplicate id (ids must be unique across lanes and "
                                   f"traffic elements of a frame; first used by a {seen[instance_id]})")
    seen[instance_id] = kind
    return instance_id, item_where


_MISSING = object()


def _instances_fast(items: list[Any], shape_last: tuple[int, ...], min_rows: int, confidence: bool,
                    ids: list[Any]) -> tuple[list[np.ndarray], list[float]] | None:
    """The points (and confidences) of well-formed instances, appending their ids to ``ids``; None as soon as one
    check of :func:`_unique_id`, :func:`_points` or :func:`_confidence` would fail (the caller then takes the
    path that names the instance). Formats no message, which took 40 % of an 80-frame evaluation."""
    points, confidences = [], []
    ndim = 1 + len(shape_last)
    for item in items:
        if type(item) is not dict:
            return None
        value, instance_id = item.get("points"), item.get("id", _MISSING)
        if (instance_id is _MISSING or type(value) is not np.ndarray or value.ndim != ndim
                or value.shape[1:] != shape_last or value.shape[0] < min_rows or value.dtype.kind not in "fiu"):
            return None
        if confidence:
            conf = item.get("confidence")
            if not isinstance(conf, (float, np.floating)) or not math.isfinite(conf):
                return None
            confidences.append(float(conf))
        points.append(value)
        ids.append(instance_id)
    return points, confidences


def _parse_frame_fast(token: Any, content: Any, is_prediction: bool) -> Frame | None:
    """:func:`parse_frame` for a frame every check of which passes, or None (then parse_frame's own checks name
    what is wrong). Accepts a subset of what parse_frame accepts (plain dicts and lists, ndarray points, float
    confidences, int attributes) and returns the same :class:`Frame`."""
    if type(content) is not dict:
        return None
    lanes_raw, traffic_raw = content.get(LANE), content.get(TRAFFIC)
    if type(lanes_raw) is not list or (type(traffic_raw) is not list and (is_prediction or traffic_raw is not None)):
        return None
    traffic_raw = traffic_raw or []
    ids: list[Any] = []
    lanes = _instances_fast(lanes_raw, (3,), 1 if is_prediction else 2, is_prediction, ids)
    if lanes is None or not _all_finite(lanes[0]):
        return None
    n_lane_ids = len(ids)
    traffic = _instances_fast(traffic_raw, (2,), 2, is_prediction, ids)
    if traffic is None or not _all_finite(traffic[0]):
        return None
    try:
        if len(set(ids)) != len(ids):
            return None
    except TypeError:  # an unhashable id
        return None
    attrs = [item.get("attribute") for item in traffic_raw]
    if any(type(a) is not int or not 0 <= a < N_TRAFFIC_ATTRIBUTES for a in attrs):
        return None
    boxes = traffic[0]
    if any(b.shape[0] != 2 for b in boxes):
        return None
    n_lanes, n_te = len(lanes[0]), len(boxes)
    if TOPO_LCLC not in content or (is_prediction and TOPO_LCTE not in content):
        return None
    where = "frame"  # _matrix formats a message only on failure, which then falls back
    try:
        lclc = _matrix(content[TOPO_LCLC], where, TOPO_LCLC, (n_lanes, n_lanes), is_prediction)
        lcte = (_matrix(content[TOPO_LCTE], where, TOPO_LCTE, (n_lanes, n_te), is_prediction)
                if TOPO_LCTE in content else np.zeros((n_lanes, n_te), dtype=np.int8))
    except EvaluationInputError:
        return None
    return Frame(
        token=token,
        lanes=lanes[0],
        lane_confidence=np.asarray(lanes[1], dtype=np.float64),
        traffic_boxes=np.asarray(boxes).reshape(n_te, 2, 2),
        traffic_attribute=np.asarray(attrs, dtype=np.int64),
        traffic_confidence=np.asarray(traffic[1], dtype=np.float64),
        topology_lclc=lclc,
        topology_lcte=lcte,
        lane_ids=ids[:n_lane_ids],
    )


def parse_frame(token: Any, content: Any, *, is_prediction: bool, source: str | None = None) -> Frame:
    """Validate one frame's ``annotation`` (GT) or ``predictions`` dict into a :class:`Frame`.

    GT frames may omit ``traffic_element`` and ``topology_lcte`` (the geographic splits have no
    traffic-element GT for some frames); they then count as having no traffic elements.

    A well-formed frame takes :func:`_parse_frame_fast`; any other goes through the checks below, which raise
    the error naming the file, frame, instance and field (or accept it, e.g. a ``Mapping`` that is not a dict).
    """
    fast = _parse_frame_fast(token, content, is_prediction)
    return fast if fast is not None else _parse_frame_checked(token, content, is_prediction, source)


def _parse_frame_checked(token: Any, content: Any, is_prediction: bool, source: str | None) -> Frame:
    """:func:`parse_frame` instance by instance, each check naming the file, frame, instance and field."""
    where = _where(source, token)
    lanes_raw = _require(content, LANE, where)
    if not isinstance(lanes_raw, list):
        raise EvaluationInputError(f"{where}: {LANE!r} must be a list, got {type(lanes_raw).__name__}")
    traffic_raw = content.get(TRAFFIC, None) if not is_prediction else _require(content, TRAFFIC, where)
    traffic_raw = [] if traffic_raw is None else traffic_raw
    if not isinstance(traffic_raw, list):
        raise EvaluationInputError(f"{where}: {TRAFFIC!r} must be a list, got {type(traffic_raw).__name__}")

    seen: dict[Any, str] = {}
    lanes, lane_conf, lane_ids, lane_where = [], [], [], []
    for k, item in enumerate(lanes_raw):
        lane_id, item_where = _unique_id(item, f"{where}, {LANE}", k, seen, "lane")
        lanes.append(_points(_require(item, "points", item_where), item_where, (3,), 1 if is_prediction else 2))
        lane_ids.append(lane_id)
        lane_where.append(item_where)
        if is_prediction:
            lane_conf.append(_confidence(item, item_where))

    _finite(lanes, lane_where)

    boxes, attrs, te_conf, te_where = [], [], [], []
    for k, item in enumerate(traffic_raw):
        _, item_where = _unique_id(item, f"{where}, {TRAFFIC}", k, seen, "traffic element")
        boxes.append(_points(_require(item, "points", item_where), item_where, (2,), 2))
        te_where.append(item_where)
        if boxes[-1].shape[0] != 2:
            raise EvaluationInputError(f"{item_where}: 'points' must have shape (2, 2), got {boxes[-1].shape}")
        attr = _require(item, "attribute", item_where)
        if not isinstance(attr, (int, np.integer)) or not 0 <= int(attr) < N_TRAFFIC_ATTRIBUTES:
            raise EvaluationInputError(f"{item_where}: 'attribute' must be an integer in 0..12, got {attr!r}")
        attrs.append(int(attr))
        if is_prediction:
            te_conf.append(_confidence(item, item_where))

    _finite(boxes, te_where)
    n_lanes, n_te = len(lanes), len(boxes)
    if is_prediction or TOPO_LCLC in content:
        lclc = _matrix(_require(content, TOPO_LCLC, where), where, TOPO_LCLC, (n_lanes, n_lanes), is_prediction)
    else:
        raise EvaluationInputError(f"{where}: missing key {TOPO_LCLC!r}")
    if is_prediction or TOPO_LCTE in content:
        lcte = _matrix(_require(content, TOPO_LCTE, where), where, TOPO_LCTE, (n_lanes, n_te), is_prediction)
    else:
        lcte = np.zeros((n_lanes, n_te), dtype=np.int8)
    return Frame(
        token=token,
        lanes=lanes,
        lane_confidence=np.asarray(lane_conf, dtype=np.float64),
        traffic_boxes=np.asarray(boxes).reshape(n_te, 2, 2),
        traffic_attribute=np.asarray(attrs, dtype=np.int64),
        traffic_confidence=np.asarray(te_conf, dtype=np.float64),
        topology_lclc=lclc,
        topology_lcte=lcte,
        lane_ids=lane_ids,
    )


@dataclass
class Inputs:
    """Raw GT frames and raw prediction frames, keyed by token, with their source names."""

    gt: Mapping[Any, Any]
    pred: Mapping[Any, Any]
    gt_source: str | None
    pred_source: str | None

    def gt_frame(self, token: Any) -> Frame:
        where = _where(self.gt_source, token)
        return parse_frame(token, _require(self.gt[token], "annotation", where), is_prediction=False,
                           source=self.gt_source)

    def pred_frame(self, token: Any) -> Frame:
        where = _where(self.pred_source, token)
        return parse_frame(token, _require(self.pred[token], "predictions", where), is_prediction=True,
                           source=self.pred_source)


def _describe(tokens: list[Any]) -> str:
    shown = ", ".join(repr(t) for t in tokens[:3])
    return shown + (f" and {len(tokens) - 3} more" if len(tokens) > 3 else "")


def load_inputs(ground_truth: Any, predictions: Any) -> Inputs:
    """Resolve paths or in-memory objects into :class:`Inputs`, checking the top-level structure.

    Args:
        ground_truth: path to the GT pickle, or the dict ``{token: {'annotation': ...}}``.
        predictions: path to a submission pickle, a submission dict (with ``results``), or the
            ``results`` dict ``{token: {'predictions': ...}}`` itself.

    Raises:
        EvaluationInputError: on unreadable files, wrong structure, or differing frame sets.
    """
    gt_source = str(ground_truth) if isinstance(ground_truth, (str, os.PathLike)) else None
    pred_source = str(predictions) if isinstance(predictions, (str, os.PathLike)) else None
    gt = _load_pickle(ground_truth, "ground-truth") if gt_source else ground_truth
    pred = _load_pickle(predictions, "predictions") if pred_source else predictions
    if not isinstance(gt, Mapping):
        raise EvaluationInputError(f"{gt_source or 'ground truth'}: expected a dict keyed by frame token, "
                                   f"got {type(gt).__name__}")
    if not isinstance(pred, Mapping):
        raise EvaluationInputError(f"{pred_source or 'predictions'}: expected a submission dict, "
                                   f"got {type(pred).__name__}")
    if "results" in pred:
        pred = pred["results"]
        if not isinstance(pred, Mapping):
            raise EvaluationInputError(f"{pred_source or 'predictions'}: 'results' must be a dict keyed by "
                                       f"frame token, got {type(pred).__name__}")
    missing = [t for t in gt if t not in pred]
    extra = [t for t in pred if t not in gt]
    if missing or extra:
        parts = []
        if missing:
            parts.append(f"{len(missing)} GT frame(s) have no prediction ({_describe(missing)})")
        if extra:
            parts.append(f"{len(extra)} predicted frame(s) are not in the GT ({_describe(extra)})")
        raise EvaluationInputError(f"{pred_source or 'predictions'}: the frame sets differ: " + "; ".join(parts))
    return Inputs(gt=gt, pred=pred, gt_source=gt_source, pred_source=pred_source)
