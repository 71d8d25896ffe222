"""OpenLane-V2 submission files: check, load and write them as the test server's devkit expects.

:func:`check_submission` mirrors, rule by rule, ``check_results`` of the official devkit
(``openlanev2==2.1.0``, ``openlanev2/centerline/preprocessing/check.py``; our own code, written from
reading it):

* a dict; the meta keys ``method``, ``e-mail``, ``institution / company``, ``country / region`` (a str
  each; the country a valid ISO 3166 name or code) and ``authors`` (a list of at most 10). A missing
  meta key is only a warning there (the file is not a *valid* submission), and it is a returned warning
  here; a present key of the wrong type is an error in both;
* ``results``: a dict of frames, each ``{'predictions': {...}}`` with ``lane_centerline`` and
  ``traffic_element`` lists whose instances hold ``id``, ``points``, ``confidence`` (traffic elements
  also ``attribute``); lane points an ``(P, 3)`` array, traffic-element points ``(2, 2)``; ids unique
  within a frame across lanes and traffic elements together; ``topology_lclc`` an ``(#lc, #lc)`` array
  and ``topology_lcte`` an ``(#lc, #te)`` array.

It is stricter where the devkit's evaluation (or its NumPy 1.x pickle loading) would fail or silently
mis-score later, so that such a file is refused when written rather than on the server:

* frame keys are ``(split, segment_id, timestamp)`` tuples of str, and with ``gt_keys`` the frames are
  exactly the GT's;
* points are finite floating-point arrays with at least one point; confidences are finite real numbers;
  ids are int or str; traffic-element attributes are integers in 0..12; topology matrices are numeric with
  entries in [0, 1];
* ``e2e`` (bool) and ``team`` (str), which the server's form asks for but ``check_results`` does not
  read, are checked and warned about like the other meta keys.

Errors are :class:`SubmissionFormatError` naming the source, the frame key and the field and saying
what was expected.
"""

from __future__ import annotations

import logging
import math
import operator
import os
from collections.abc import Iterable, Mapping
from numbers import Integral, Real
from pathlib import Path
from typing import Any

import numpy as np
from iso3166 import countries

from topomask.gt.formats import PortablePickler
from topomask.io import load_pickle, write_atomic

LANE = "lane_centerline"
TRAFFIC = "traffic_element"
TOPOLOGY = ("topology_lclc", "topology_lcte")
#: meta keys whose value must be a str (``country / region`` also an ISO 3166 country)
STR_META_KEYS = ("method", "e-mail", "institution / company", "country / region", "team")
#: the meta keys ``check_results`` reads (``e2e`` and ``team`` are asked by the test server's form only)
DEVKIT_META_KEYS = ("method", "e-mail", "institution / company", "country / region", "authors")
MAX_AUTHORS = 10
N_TRAFFIC_ATTRIBUTES = 13

log = logging.getLogger(__name__)


class SubmissionFormatError(ValueError):
    """A submission the devkit would reject (or mis-score); the message names source, frame key and field."""


def _fail(source: str, where: str, message: str) -> SubmissionFormatError:
    return SubmissionFormatError(f"{source}: {where}: {message}")


def _type_name(value: Any) -> str:
    return type(value).__name__


def _missing_meta(source: str, key: str) -> str:
    why = ("the devkit accepts the file but does not count it as a valid submission" if key in DEVKIT_META_KEYS
           else "the test server's form asks for it; the devkit does not read it")
    return f"{source}: missing meta key {key!r} ({why})"


def _check_country(value: str, source: str) -> None:
    """Raise unless ``value`` is an ISO 3166 country name or code (``iso3166``, as the devkit checks it)."""
    where = "meta key 'country / region'"
    if not value.strip():
        raise _fail(source, where, "expected a valid ISO 3166 country name or code, got ''")
    try:
        countries.get(value)
    except (KeyError, ValueError):
        raise _fail(source, where, f"expected a valid ISO 3166 country name or code, got {value!r}") from None


def check_meta(submission: Mapping[str, Any], source: str = "submission") -> list[str]:
    """The meta-key rules of ``check_results``; returns the warnings (missing keys).

    Raises:
        SubmissionFormatError: a present meta key of the wrong type, an invalid country, too many authors.
    """
    warnings = []
    for key in STR_META_KEYS:
        if key not in submission:
            warnings.append(_missing_meta(source, key))
            continue
        value = submission[key]
        if not isinstance(value, str):
            raise _fail(source, f"meta key {key!r}", f"expected a str, got {_type_name(value)}")
        if key == "country / region":
            _check_country(value, source)
    if "authors" not in submission:
        warnings.append(_missing_meta(source, "authors"))
    else:
        authors = submission["authors"]
        if not isinstance(authors, list):
            raise _fail(source, "meta key 'authors'", f"expected a list, got {_type_name(authors)}")
        if len(authors) > MAX_AUTHORS:
            raise _fail(source, "meta key 'authors'", f"expected at most {MAX_AUTHORS} authors, got {len(authors)}")
    if "e2e" not in submission:
        warnings.append(_missing_meta(source, "e2e"))
    elif not isinstance(submission["e2e"], bool):
        raise _fail(source, "meta key 'e2e'", f"expected a bool, got {_type_name(submission['e2e'])}")
    return warnings


def check_key(key: Any, source: str) -> None:
    """A frame key must be a ``(split, segment_id, timestamp)`` tuple of three str."""
    if not (isinstance(key, tuple) and len(key) == 3 and all(isinstance(part, str) for part in key)):
        raise _fail(source, f"frame {key!r}", "expected a frame key (split, segment_id, timestamp), a tuple of "
                                              "three str")


def _points(value: Any, where: str, source: str, shape: str, ok: bool) -> None:
    """``value`` must be a finite floating-point array; ``ok`` says whether its shape is ``shape``."""
    if not isinstance(value, np.ndarray):
        raise _fail(source, where, f"'points' expected a numpy array {shape}, got {_type_name(value)}")
    if not ok:
        raise _fail(source, where, f"'points' expected shape {shape}, got {value.shape}")
    if value.dtype.kind != "f":
        raise _fail(source, where, f"'points' expected a floating-point array, got dtype {value.dtype}")
    if not np.isfinite(value).all():
        raise _fail(source, where, "'points' expected finite numbers, found NaN or inf")


def _confidence(value: Any, where: str, source: str) -> None:
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(float(value)):
        raise _fail(source, where, f"'confidence' expected a finite real number, got {value!r}")


def check_instance(item: Any, kind: str, where: str, source: str) -> Any:
    """One lane (``kind`` = ``lane_centerline``) or traffic element; returns its id."""
    if not isinstance(item, dict):
        raise _fail(source, where, f"expected a dict, got {_type_name(item)}")
    required = ("id", "points", "confidence", "attribute") if kind == TRAFFIC else ("id", "points", "confidence")
    missing = [k for k in required if k not in item]
    if missing:
        raise _fail(source, where, f"missing key {missing[0]!r}")
    instance_id = item["id"]
    if isinstance(instance_id, bool) or not isinstance(instance_id, (Integral, str)):
        raise _fail(source, where, f"'id' expected an int or a str, got {instance_id!r}")
    where = f"{where} (id {instance_id!r})"
    points = item["points"]
    if kind == LANE:
        shape_ok = isinstance(points, np.ndarray) and points.ndim == 2 and points.shape[1] == 3 and len(points) > 0
        _points(points, where, source, "(P >= 1, 3)", shape_ok)
    else:
        _points(points, where, source, "(2, 2)", isinstance(points, np.ndarray) and points.shape == (2, 2))
        attribute = item["attribute"]
        if isinstance(attribute, bool) or not isinstance(attribute, Integral) or not (
                0 <= int(attribute) < N_TRAFFIC_ATTRIBUTES):
            raise _fail(source, where, f"'attribute' expected an integer in 0..{N_TRAFFIC_ATTRIBUTES - 1}, "
                                       f"got {attribute!r}")
    _confidence(item["confidence"], where, source)
    return instance_id


def check_matrix(value: Any, name: str, shape: tuple[int, int], meaning: str, where: str, source: str) -> None:
    """A topology matrix: a numeric array of ``shape`` (``meaning`` names its axes) with entries in [0, 1]."""
    if not isinstance(value, np.ndarray):
        raise _fail(source, f"{where}, {name}", f"expected a numpy array {meaning}, got {_type_name(value)}")
    if value.shape != shape:
        raise _fail(source, f"{where}, {name}", f"expected shape {meaning} = {shape}, got {value.shape}")
    if value.dtype.kind not in "biuf":
        raise _fail(source, f"{where}, {name}", f"expected a numeric array, got dtype {value.dtype}")
    if value.size and not (np.isfinite(value).all() and value.min() >= 0 and value.max() <= 1):
        raise _fail(source, f"{where}, {name}", "expected confidences in [0, 1] (finite)")


def check_frame(key: Any, value: Any, source: str) -> None:
    """One ``results`` entry: ``{'predictions': {lane_centerline, traffic_element, topology_lclc, topology_lcte}}``.

    Raises:
        SubmissionFormatError: the first rule the frame breaks.
    """
    where = f"frame {key!r}"
    if not isinstance(value, dict):
        raise _fail(source, where, f"expected a dict {{'predictions': ...}}, got {_type_name(value)}")
    if "predictions" not in value:
        raise _fail(source, where, "missing key 'predictions'")
    predictions = value["predictions"]
    if not isinstance(predictions, dict):
        raise _fail(source, f"{where}, predictions", f"expected a dict, got {_type_name(predictions)}")
    counts, seen = {}, {}
    for kind in (LANE, TRAFFIC):
        if kind not in predictions:
            raise _fail(source, f"{where}, predictions", f"missing key {kind!r}")
        items = predictions[kind]
        if not isinstance(items, list):
            raise _fail(source, f"{where}, {kind}", f"expected a list, got {_type_name(items)}")
        for index, item in enumerate(items):
            instance_id = check_instance(item, kind, f"{where}, {kind}[{index}]", source)
            if instance_id in seen:
                raise _fail(source, f"{where}, {kind}[{index}]", f"duplicate id {instance_id!r} (ids must be unique "
                                                                 f"across the lanes and traffic elements of a frame; "
                                                                 f"first used by {seen[instance_id]})")
            seen[instance_id] = f"{kind}[{index}]"
        counts[kind] = len(items)
    for name in TOPOLOGY:
        if name not in predictions:
            raise _fail(source, f"{where}, predictions", f"missing key {name!r}")
    n_lc, n_te = counts[LANE], counts[TRAFFIC]
    check_matrix(predictions["topology_lclc"], "topology_lclc", (n_lc, n_lc), "(#lane_centerline, #lane_centerline)",
                 where, source)
    check_matrix(predictions["topology_lcte"], "topology_lcte", (n_lc, n_te), "(#lane_centerline, #traffic_element)",
                 where, source)


def _describe(keys: list[Any]) -> str:
    shown = ", ".join(repr(k) for k in keys[:3])
    return shown + (f" and {len(keys) - 3} more" if len(keys) > 3 else "")


def check_frame_set(results: Mapping[Any, Any], gt_keys: Iterable[Any], source: str) -> None:
    """The submission's frames must be exactly the GT's."""
    gt = list(gt_keys)
    gt_set, pred_set = set(gt), set(results)
    missing = [k for k in gt if k not in pred_set]
    extra = [k for k in results if k not in gt_set]
    parts = []
    if missing:
        parts.append(f"{len(missing)} GT frame(s) without predictions ({_describe(missing)})")
    if extra:
        parts.append(f"{len(extra)} frame(s) not in the GT ({_describe(extra)})")
    if parts:
        raise _fail(source, "results", "expected exactly the GT's frames: " + "; ".join(parts))


def check_submission(submission: Mapping[str, Any], gt_keys: Iterable[Any] | None = None,
                     source: str = "submission") -> list[str]:
    """Check a submission as the devkit's ``check_results`` does, and stricter (see the module docstring).

    Args:
        submission: ``{method, e2e, team, authors, e-mail, institution / company, country / region,
            results: {(split, segment_id, timestamp): {'predictions': ...}}}``.
        gt_keys: the frame keys of the ground truth (or of the split predicted); the submission must hold
            exactly these. ``None`` skips that rule.
        source: what to call the submission in messages (its file name).

    Returns:
        Warnings (missing meta keys; an unverified country), empty for a complete submission.

    Raises:
        SubmissionFormatError: the first rule broken, naming ``source``, the frame key and the field.
    """
    if not isinstance(submission, dict):
        raise SubmissionFormatError(f"{source}: expected a submission dict, got {_type_name(submission)}")
    warnings = check_meta(submission, source)
    if "results" not in submission:
        raise SubmissionFormatError(f"{source}: missing key 'results'")
    results = submission["results"]
    if not isinstance(results, dict):
        raise _fail(source, "results", f"expected a dict keyed by (split, segment_id, timestamp), "
                                       f"got {_type_name(results)}")
    for key, value in results.items():
        check_key(key, source)
        check_frame(key, value, source)
    if gt_keys is not None:
        check_frame_set(results, gt_keys, source)
    return warnings


def load_submission(path: str | os.PathLike[str], gt_keys: Iterable[Any] | None = None) -> dict[str, Any]:
    """Unpickle a submission file and check it (:func:`check_submission`); warnings are logged.

    Raises:
        SubmissionFormatError: a missing or unreadable file, or a submission that breaks a rule.
    """
    path = Path(path)
    if not path.is_file():
        raise SubmissionFormatError(f"{path}: submission file does not exist")
    try:
        with path.open("rb") as fh:
            submission = load_pickle(fh)
    except Exception as exc:  # pickle raises many types on corrupt input
        raise SubmissionFormatError(f"{path}: not a readable pickle: {exc}") from exc
    for warning in check_submission(submission, gt_keys, source=str(path)):
        log.warning(warning)
    return submission


class _ScalarBytes:
    """A NumPy scalar to be pickled as ``numpy.frombuffer(bytes, dtype_str)`` (a one-element array)."""

    __slots__ = ("scalar",)

    def __init__(self, scalar: np.generic) -> None:
        self.scalar = scalar


class _SubmissionPickler(PortablePickler):
    """:class:`~topomask.gt.formats.PortablePickler` that also writes NumPy scalars portably.

    A NumPy 2 scalar (e.g. an ``np.float32`` confidence) pickles through ``numpy._core``, which the
    devkit's NumPy 1.x cannot import; it is written as ``operator.getitem(numpy.frombuffer(bytes, dtype), 0)``,
    names common to both, and loads as the same scalar type and value.
    """

    def reducer_override(self, obj: Any) -> Any:
        if isinstance(obj, np.generic) and obj.dtype.kind in "biufc":
            return operator.getitem, (_ScalarBytes(obj), 0)
        if type(obj) is _ScalarBytes:
            return np.frombuffer, (obj.scalar.tobytes(), obj.scalar.dtype.str)
        return super().reducer_override(obj)


def write_submission(path: str | os.PathLike[str], submission: Mapping[str, Any],
                     gt_keys: Iterable[Any] | None = None) -> Path:
    """Check ``submission`` (:func:`check_submission`; warnings are logged), then pickle it atomically so that
    it loads under NumPy 1.x (the devkit's) and 2.x alike.

    Raises:
        SubmissionFormatError: a submission that breaks a rule (nothing is written).
    """
    for warning in check_submission(submission, gt_keys, source=str(path)):
        log.warning(warning)
    return write_atomic(path, lambda fh: _SubmissionPickler(fh, protocol=4).dump(submission))
