"""Reading the AV2 per-log vector map (``map/log_map_archive_*.json``) without the ``av2`` package.

Schema (argoverse/av2-api ``src/av2/map/lane_segment.py``, ``map_primitives.py``): top-level dicts
``lane_segments``, ``drivable_areas`` and ``pedestrian_crossings`` keyed by id strings; points are
``{x, y, z}`` dicts in the AV2 city frame, metres.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from topomask.av2.errors import Av2FormatError

MAP_GLOB = "log_map_archive_*.json"
_CITY_RE = re.compile(r"____([A-Z]{3})_city_")


@dataclass
class LaneSegment:
    """One AV2 lane segment; boundaries run in the direction of travel (city frame, metres, float64)."""

    id: int
    is_intersection: bool
    lane_type: str
    left_boundary: np.ndarray
    right_boundary: np.ndarray
    left_mark_type: str
    right_mark_type: str
    successors: list[int] = field(default_factory=list)
    predecessors: list[int] = field(default_factory=list)
    left_neighbor_id: int | None = None
    right_neighbor_id: int | None = None


@dataclass
class ArgoverseMap:
    """The vector map of one AV2 log.

    Attributes:
        log_id: the log folder's name.
        city_name: three-letter AV2 city code from the map file name (ATX, DTW, MIA, PAO, PIT, WDC),
            or ``"UNKNOWN"`` when the file name carries none.
        lane_segments: id -> :class:`LaneSegment`.
        drivable_areas: id -> (N, 3) polygon, city frame, metres.
        pedestrian_crossings: id -> ``(edge1 (2, 3), edge2 (2, 3))``, city frame, metres.
        path: the map JSON that was read.
    """

    log_id: str
    city_name: str
    lane_segments: dict[int, LaneSegment]
    drivable_areas: dict[int, np.ndarray]
    pedestrian_crossings: dict[int, tuple[np.ndarray, np.ndarray]]
    path: Path


def find_map_file(log_dir: str | os.PathLike[str]) -> Path:
    """The single ``map/log_map_archive_*.json`` of a log folder; :class:`Av2FormatError` if none or several."""
    log_dir = Path(log_dir)
    found = sorted((log_dir / "map").glob(MAP_GLOB))
    if len(found) != 1:
        what = "no map file" if not found else f"{len(found)} map files"
        raise Av2FormatError(f"{what} matching {MAP_GLOB} (expected exactly one)", path=log_dir / "map",
                             log_id=log_dir.name)
    return found[0]


def city_from_map_name(path: Path) -> str:
    """The AV2 city code in ``log_map_archive_<log>____<CITY>_city_<n>.json``, else ``"UNKNOWN"``."""
    match = _CITY_RE.search(path.name)
    return match.group(1) if match else "UNKNOWN"


class _Fields:
    """Typed field access that raises :class:`Av2FormatError` naming the record and field."""

    def __init__(self, path: Path, log_id: str) -> None:
        self.path = path
        self.log_id = log_id

    def fail(self, where: str, expected: str) -> Av2FormatError:
        return Av2FormatError(f"{where}: expected {expected}", path=self.path, log_id=self.log_id)

    def get(self, record: Any, key: str, where: str) -> Any:
        if not isinstance(record, dict) or key not in record:
            raise self.fail(f"{where}.{key}", "the field to be present")
        return record[key]

    def points(self, record: Any, key: str, where: str, min_points: int = 1) -> np.ndarray:
        raw = self.get(record, key, where)
        try:
            pts = np.array([[p["x"], p["y"], p["z"]] for p in raw], dtype=np.float64)
        except (TypeError, KeyError, ValueError) as exc:
            raise self.fail(f"{where}.{key}", "a list of {x, y, z} points in metres") from exc
        if len(pts) < min_points or not np.all(np.isfinite(pts)):
            raise self.fail(f"{where}.{key}", f"at least {min_points} finite {{x, y, z}} points, got {len(pts)}")
        return pts

    def ids(self, record: Any, key: str, where: str) -> list[int]:
        raw = self.get(record, key, where)
        if not isinstance(raw, list) or not all(isinstance(v, int) for v in raw):
            raise self.fail(f"{where}.{key}", "a list of integer lane ids")
        return list(raw)

    def optional_id(self, record: Any, key: str, where: str) -> int | None:
        raw = record.get(key) if isinstance(record, dict) else None
        if raw is not None and not isinstance(raw, int):
            raise self.fail(f"{where}.{key}", "an integer lane id or null")
        return raw

    def section(self, doc: Any, key: str) -> dict[str, Any]:
        if not isinstance(doc, dict) or not isinstance(doc.get(key), dict):
            raise self.fail(key, "a top-level dict keyed by id")
        return doc[key]


def _parse_lane(fields: _Fields, key: str, rec: Any) -> LaneSegment:
    where = f"lane_segments[{key}]"
    lane_id = fields.get(rec, "id", where)
    if not isinstance(lane_id, int):
        raise fields.fail(f"{where}.id", "an integer")
    return LaneSegment(
        id=lane_id,
        is_intersection=bool(fields.get(rec, "is_intersection", where)),
        lane_type=str(fields.get(rec, "lane_type", where)),
        left_boundary=fields.points(rec, "left_lane_boundary", where),
        right_boundary=fields.points(rec, "right_lane_boundary", where),
        left_mark_type=str(fields.get(rec, "left_lane_mark_type", where)),
        right_mark_type=str(fields.get(rec, "right_lane_mark_type", where)),
        successors=fields.ids(rec, "successors", where),
        predecessors=fields.ids(rec, "predecessors", where),
        left_neighbor_id=fields.optional_id(rec, "left_neighbor_id", where),
        right_neighbor_id=fields.optional_id(rec, "right_neighbor_id", where),
    )


def parse_map_file(path: str | os.PathLike[str], log_id: str | None = None) -> ArgoverseMap:
    """Parse one AV2 map JSON (any location); ``log_id`` defaults to the grandparent folder's name."""
    path = Path(path)
    log_id = log_id if log_id is not None else path.parent.parent.name
    fields = _Fields(path, log_id)
    try:
        doc = json.loads(path.read_bytes())
    except FileNotFoundError as exc:
        raise Av2FormatError("map file not found", path=path, log_id=log_id) from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise Av2FormatError(f"malformed JSON ({exc})", path=path, log_id=log_id) from exc
    lanes = {}
    for key, rec in fields.section(doc, "lane_segments").items():
        lane = _parse_lane(fields, key, rec)
        lanes[lane.id] = lane
    areas = {
        int(fields.get(rec, "id", f"drivable_areas[{key}]")): fields.points(
            rec, "area_boundary", f"drivable_areas[{key}]", min_points=3
        )
        for key, rec in fields.section(doc, "drivable_areas").items()
    }
    crossings = {
        int(fields.get(rec, "id", f"pedestrian_crossings[{key}]")): (
            fields.points(rec, "edge1", f"pedestrian_crossings[{key}]", min_points=2),
            fields.points(rec, "edge2", f"pedestrian_crossings[{key}]", min_points=2),
        )
        for key, rec in fields.section(doc, "pedestrian_crossings").items()
    }
    return ArgoverseMap(log_id, city_from_map_name(path), lanes, areas, crossings, path)


def read_map(log_dir: str | os.PathLike[str]) -> ArgoverseMap:
    """Read ``<log_dir>/map/log_map_archive_*.json``.

    Raises:
        Av2FormatError: no or several map files, malformed JSON, or a field of the wrong type
            (the message names the log, the file and the field).
    """
    log_dir = Path(log_dir)
    return parse_map_file(find_map_file(log_dir), log_id=log_dir.name)
