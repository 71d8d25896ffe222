"""OpenLane-V2 file formats: per-frame info JSON, ``data_dict`` split JSON and collected pickles.

Formats follow OpenDriveLab/OpenLane-V2 (``data/README.md`` "Meta Data", ``preprocessing/collect.py``):

* **frame** (in memory and in pickles)::

      {version, segment_id, timestamp: int,
       meta_data: {source: 'argoverse2' | 'topomask-synth', source_id: <AV2 log id>, city: <city code>},
       sensor: {<camera>: {image_path, extrinsic: {rotation (3, 3), translation (3,)},   # camera -> ego
                           intrinsic: {K (3, 3), distortion (3,)}}},                      # float64
       pose: {rotation (3, 3), translation (3,)},                                        # ego -> city, float64
       lidar_path,                                                                       # topomask's own
       annotation: {lane_centerline: [{id, points float32 (K, 3), is_intersection_or_connector}],
                    traffic_element: [{id, category, attribute, points float32 (2, 2)}],
                    topology_lclc int8 (L, L), topology_lcte int8 (L, T),
                    lane_divider: [{id, points float32 (K, 3), is_intersection_or_connector}]}}  # topomask's own

  ``image_path`` and ``lidar_path`` are POSIX paths relative to the dataset's data root (for generated
  data: the ``--logs`` folder, recorded in ``manifest.json``), or ``None`` where the log has no such file.
* **info JSON** ``<root>/<segment_id>/info/<timestamp>.json``: the frame with arrays as nested lists.
  Points are rounded to 0.1 mm to keep files small.
* **data_dict JSON** ``{"train": {segment_id: ["<timestamp>.json", ...]}, "val": {...}, "test": {...}}``.
* **collection pickle**: ``{(part, segment_id, str(timestamp)): frame}``; ``preprocess.py`` keeps every
  point for train and every 20th (201 -> 11) for val and test. Written *portably*: numeric arrays are
  pickled as ``numpy.array(numpy.ndarray(shape, dtype_str, bytes))``, names that exist in NumPy 1.x and
  2.x alike, so the official devkit (which pins ``numpy<1.24``) loads them. A plain NumPy 2 pickle
  refers to ``numpy._core`` and does not load under NumPy 1.23.
"""

from __future__ import annotations

import io
import json
import os
import pickle
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from topomask.io import load_pickle, write_atomic, write_json_atomic

FRAME_VERSION = "topomask-gt-1"
PARTS = ("train", "val", "test")
LINE_KEYS = ("lane_centerline", "lane_divider")
JSON_DECIMALS = 4

FrameKey = tuple[str, str, str]


class OpenLaneFormatError(ValueError):
    """A file or frame does not match the OpenLane-V2 format; the message names the file or frame and field."""


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        if np.issubdtype(obj.dtype, np.floating):
            return np.round(obj.astype(np.float64), JSON_DECIMALS).tolist()
        return obj.tolist()
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def frame_to_json(frame: Mapping[str, Any]) -> dict[str, Any]:
    """The frame with arrays as nested lists (floats rounded to 0.1 mm / 1e-4)."""
    return _jsonable(dict(frame))


def _matrix(value: Any, rows: int, cols: int, dtype: type) -> np.ndarray:
    """A (rows, cols) matrix from nested lists; JSON cannot tell an empty (L, 0) from (0, 0)."""
    arr = np.asarray(value, dtype=dtype)
    return arr.reshape(rows, cols) if arr.size == 0 else arr


def frame_from_json(doc: dict[str, Any]) -> dict[str, Any]:
    """Convert a parsed info JSON to pickle conventions in place (what ``collect.py`` does) and return it."""
    if "pose" in doc:
        doc["pose"] = {k: np.asarray(v, dtype=np.float64) for k, v in doc["pose"].items()}
    for cam in doc.get("sensor", {}).values():
        for para in ("intrinsic", "extrinsic"):
            if para in cam:
                cam[para] = {k: np.asarray(v, dtype=np.float64) for k, v in cam[para].items()}
    ann = doc.get("annotation")
    if ann is not None:
        for key in LINE_KEYS:
            for item in ann.get(key, []):
                item["points"] = np.asarray(item["points"], dtype=np.float32).reshape(-1, 3)
        for item in ann.get("traffic_element", []):
            item["points"] = np.asarray(item["points"], dtype=np.float32)
        n, t = len(ann.get("lane_centerline", [])), len(ann.get("traffic_element", []))
        ann["topology_lclc"] = _matrix(ann.get("topology_lclc", []), n, n, np.int8)
        ann["topology_lcte"] = _matrix(ann.get("topology_lcte", []), n, t, np.int8)
    return doc


def info_json_path(root: str | os.PathLike[str], segment_id: str, timestamp: int | str) -> Path:
    """``<root>/<segment_id>/info/<timestamp>.json``."""
    return Path(root) / str(segment_id) / "info" / f"{timestamp}.json"


def write_info_json(root: str | os.PathLike[str], frame: Mapping[str, Any]) -> Path:
    """Write one frame's info JSON atomically; returns its path."""
    path = info_json_path(root, frame["segment_id"], frame["timestamp"])
    return write_json_atomic(path, frame_to_json(frame), indent=None, separators=(",", ":"))


def read_info_json(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read one info JSON into a frame (pickle conventions)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_bytes())
    except (OSError, json.JSONDecodeError) as exc:
        raise OpenLaneFormatError(f"{path}: cannot read info JSON ({exc})") from exc
    if not isinstance(doc, dict):
        raise OpenLaneFormatError(f"{path}: expected a JSON object")
    return frame_from_json(doc)


def subsample_lines(frame: Mapping[str, Any], interval: int) -> dict[str, Any]:
    """A copy of ``frame`` whose centerline and divider points keep every ``interval``-th point (201 -> 11 at 20)."""
    out = dict(frame)
    ann = frame.get("annotation")
    if ann is None or interval == 1:
        return out
    out["annotation"] = dict(ann)
    for key in LINE_KEYS:
        if key in ann:
            out["annotation"][key] = [{**item, "points": item["points"][::interval]} for item in ann[key]]
    return out


def read_data_dict(path: str | os.PathLike[str]) -> dict[str, dict[str, list[int]]]:
    """Parse a ``data_dict`` split JSON into ``{part: {segment_id: [timestamp_ns, ...]}}``.

    Accepts any subset of train/val/test (the far folds have an empty test).

    Raises:
        OpenLaneFormatError: not JSON, unknown section, or a frame name that is not ``<digits>[.json]``.
    """
    path = Path(path)
    try:
        doc = json.loads(path.read_bytes())
    except (OSError, json.JSONDecodeError) as exc:
        raise OpenLaneFormatError(f"{path}: cannot read data_dict JSON ({exc})") from exc
    if not isinstance(doc, dict) or not set(doc) <= set(PARTS):
        found = sorted(doc) if isinstance(doc, dict) else type(doc).__name__
        raise OpenLaneFormatError(f"{path}: expected sections among {list(PARTS)}, found {found}")
    parsed: dict[str, dict[str, list[int]]] = {}
    for part, segments in doc.items():
        if not isinstance(segments, dict):
            raise OpenLaneFormatError(f"{path}: section {part!r}: expected {{segment_id: [frame names]}}")
        parsed[part] = {}
        for segment_id, names in segments.items():
            stamps = []
            for name in names if isinstance(names, list) else [None]:
                stem = str(name).removesuffix(".json")
                if not stem.isdigit():
                    raise OpenLaneFormatError(
                        f"{path}: {part}/{segment_id}: frame name {name!r} (expected '<timestamp_ns>.json')"
                    )
                stamps.append(int(stem))
            parsed[part][str(segment_id)] = stamps
    return parsed


def write_data_dict(path: str | os.PathLike[str], data_dict: Mapping[str, Mapping[str, Iterable[int]]]) -> Path:
    """Write ``{part: {segment_id: [timestamps]}}`` as an OpenLane-V2 data_dict JSON (all three sections)."""
    doc = {
        part: {seg: [f"{int(t)}.json" for t in stamps] for seg, stamps in sorted(data_dict.get(part, {}).items())}
        for part in PARTS
    }
    return write_json_atomic(path, doc, indent=4)


def collect(
    frames: Iterable[tuple[str, Mapping[str, Any]]], eval_interval: int = 20, train_interval: int = 1
) -> dict[FrameKey, dict[str, Any]]:
    """Key frames by ``(part, segment_id, str(timestamp))``; val/test keep every ``eval_interval``-th point."""
    out: dict[FrameKey, dict[str, Any]] = {}
    for part, frame in frames:
        interval = train_interval if part == "train" else eval_interval
        out[(part, str(frame["segment_id"]), str(frame["timestamp"]))] = subsample_lines(frame, interval)
    return out


class _ArrayBytes:
    """An array to be pickled as ``numpy.ndarray(shape, dtype_str, bytes)`` (read-only when loaded)."""

    __slots__ = ("array",)

    def __init__(self, array: np.ndarray) -> None:
        self.array = array


class PortablePickler(pickle.Pickler):
    """Pickles numeric NumPy arrays through names common to NumPy 1.x and 2.x (see the module docstring).

    An array becomes ``numpy.array(<read-only ndarray over its bytes>)``, so loading gives an ordinary
    writable array of the same dtype and shape. Other objects pickle as usual (protocol 4).
    """

    def reducer_override(self, obj: Any) -> Any:
        if type(obj) is np.ndarray and obj.dtype.kind in "biufc":
            return np.array, (_ArrayBytes(obj if obj.flags.c_contiguous else obj.copy(order="C")),)
        if type(obj) is _ArrayBytes:
            a = obj.array
            return np.ndarray, (a.shape, a.dtype.str, a.tobytes())
        return NotImplemented


def dumps_portable(obj: Any) -> bytes:
    """``pickle.dumps`` with :class:`PortablePickler` (protocol 4)."""
    buffer = io.BytesIO()
    PortablePickler(buffer, protocol=4).dump(obj)
    return buffer.getvalue()


def write_collection(path: str | os.PathLike[str], collection: Mapping[FrameKey, Any]) -> Path:
    """Pickle a collection atomically and portably (loads under the devkit's NumPy 1.23 and under NumPy 2)."""
    return write_atomic(path, lambda fh: PortablePickler(fh, protocol=4).dump(dict(collection)))


def read_collection(path: str | os.PathLike[str], cities: Mapping[str, str] | None = None
                    ) -> dict[FrameKey, dict[str, Any]]:
    """Load a collected pickle (ours or the official release) and check its keys.

    Args:
        path: the pickle.
        cities: AV2 log id -> city code; fills ``meta_data.city`` where a frame lacks it (official
            frames do), ``"UNKNOWN"`` for logs not in it. ``None`` leaves frames as stored.
    """
    path = Path(path)
    with path.open("rb") as fh:
        obj = load_pickle(fh)
    if not isinstance(obj, dict) or not all(isinstance(k, tuple) and len(k) == 3 for k in obj):
        raise OpenLaneFormatError(f"{path}: expected a dict keyed by (split, segment_id, timestamp) tuples")
    if cities is not None:
        for frame in obj.values():
            meta = frame.setdefault("meta_data", {})
            meta.setdefault("city", cities.get(meta.get("source_id", ""), "UNKNOWN"))
    return obj


def validate_frame(key: Any, frame: Mapping[str, Any], points_per_line: int | None = None) -> None:
    """Check one frame against the OpenLane-V2 GT spec (what the devkit's collect/evaluate rely on).

    Raises:
        OpenLaneFormatError: naming the frame key and the field.
    """

    def fail(field: str, expected: str) -> OpenLaneFormatError:
        return OpenLaneFormatError(f"frame {key}: {field}: expected {expected}")

    for field in ("segment_id", "timestamp", "meta_data", "sensor", "pose", "annotation"):
        if field not in frame:
            raise fail(field, "the field to be present")
    meta = frame["meta_data"]
    if not {"source", "source_id"} <= set(meta):
        raise fail("meta_data", "source and source_id")
    for name in ("rotation", "translation"):
        shape = (3, 3) if name == "rotation" else (3,)
        value = frame["pose"].get(name)
        if not isinstance(value, np.ndarray) or value.dtype != np.float64 or value.shape != shape:
            raise fail(f"pose.{name}", f"float64 array {shape}")
    for cam, entry in frame["sensor"].items():
        if "image_path" not in entry:
            raise fail(f"sensor.{cam}.image_path", "the field to be present")
        for para, fields in (("intrinsic", {"K": (3, 3), "distortion": (3,)}),
                             ("extrinsic", {"rotation": (3, 3), "translation": (3,)})):
            for name, shape in fields.items():
                value = entry[para].get(name)
                if not isinstance(value, np.ndarray) or value.dtype != np.float64 or value.shape != shape:
                    raise fail(f"sensor.{cam}.{para}.{name}", f"float64 array {shape}")
    ann = frame["annotation"]
    lanes = ann.get("lane_centerline")
    if not isinstance(lanes, list):
        raise fail("annotation.lane_centerline", "a list")
    ids = set()
    for key_name in ("lane_centerline", "lane_divider", "traffic_element"):
        for i, item in enumerate(ann.get(key_name, [])):
            if item.get("id") in ids:
                raise fail(f"annotation.{key_name}[{i}].id", "ids unique within the frame")
            ids.add(item.get("id"))
            pts = item.get("points")
            if key_name == "traffic_element":
                if not isinstance(pts, np.ndarray) or pts.dtype != np.float32 or pts.shape != (2, 2):
                    raise fail(f"annotation.traffic_element[{i}].points", "float32 array (2, 2)")
                continue
            want = f"float32 array ({points_per_line or 'K'}, 3)"
            if not isinstance(pts, np.ndarray) or pts.dtype != np.float32 or pts.ndim != 2 or pts.shape[1] != 3:
                raise fail(f"annotation.{key_name}[{i}].points", want)
            if points_per_line is not None and len(pts) != points_per_line:
                raise fail(f"annotation.{key_name}[{i}].points", want)
            if not isinstance(item.get("is_intersection_or_connector"), bool):
                raise fail(f"annotation.{key_name}[{i}].is_intersection_or_connector", "a bool")
    n_lanes, n_te = len(lanes), len(ann.get("traffic_element", []))
    for name, shape in (("topology_lclc", (n_lanes, n_lanes)), ("topology_lcte", (n_lanes, n_te))):
        value = ann.get(name)
        if not isinstance(value, np.ndarray) or value.dtype != np.int8 or value.shape != shape:
            raise fail(f"annotation.{name}", f"int8 array {shape}")
        if value.size and not np.isin(value, (0, 1)).all():
            raise fail(f"annotation.{name}", "entries 0 or 1")


def validate_collection(collection: Mapping[Any, Mapping[str, Any]], points_per_line: int | None = None) -> None:
    """:func:`validate_frame` on every frame; also checks keys are ``(part, segment_id, timestamp)`` strings."""
    for key, frame in collection.items():
        if not (isinstance(key, tuple) and len(key) == 3 and all(isinstance(k, str) for k in key)):
            raise OpenLaneFormatError(f"frame {key!r}: key: expected (split, segment_id, timestamp) strings")
        if key[1] != str(frame.get("segment_id")) or key[2] != str(frame.get("timestamp")):
            raise OpenLaneFormatError(f"frame {key}: key does not match segment_id/timestamp of the frame")
        validate_frame(key, frame, points_per_line)


def read_openlane_release(
    root: str | os.PathLike[str],
    data_dict: Mapping[str, Mapping[str, Iterable[int]]],
    folder: Mapping[str, str] | None = None,
    cities: Mapping[str, str] | None = None,
) -> dict[FrameKey, dict[str, Any]]:
    """Load official OpenLane-V2 info JSONs (``<root>/<split>/<segment>/info/<ts>.json``) into frames.

    Args:
        root: the OpenLane-V2 data root (e.g. ``data/OpenLane-V2``).
        data_dict: parsed data_dict (:func:`read_data_dict`) naming the frames to read.
        folder: part -> sub-folder (default: the part's own name; the TopoMaskV3 fork uses ``merged``).
        cities: AV2 log id -> city code, to fill ``meta_data.city`` (official frames do not carry it);
            ``"UNKNOWN"`` where not given.

    Returns:
        ``{(part, segment_id, timestamp): frame}`` with full-resolution points, as in the info files.
    """
    out: dict[FrameKey, dict[str, Any]] = {}
    for part, segments in data_dict.items():
        sub = (folder or {}).get(part, part)
        for segment_id, stamps in segments.items():
            for ts in stamps:
                frame = read_info_json(info_json_path(Path(root) / sub, segment_id, ts))
                meta = frame.setdefault("meta_data", {})
                meta.setdefault("city", (cities or {}).get(meta.get("source_id", ""), "UNKNOWN"))
                out[(part, str(segment_id), str(ts))] = frame
    return out
