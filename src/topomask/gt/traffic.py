"""Traffic-element ground truth from a log's side file ``topomask_traffic_elements.json``.

AV2 logs carry no traffic elements; a synthetic world with ``traffic_elements`` on writes, per log, the
visible lights and signs of every keyframe as front-camera boxes with their lane association
(``topomask.synth.traffic_boxes``, format in ``docs/traffic-elements.md``). A log without the file keeps
``traffic_element: []`` and ``topology_lcte`` (L, 0), exactly as before.

``topology_lcte[i, t] = 1`` iff frame centerline ``i`` is the piece of a merged chain that reaches the
chain's end inside the range box (the stop line) and the chain's last lane segment is one that element
``t`` controls: the controlled lanes are approach lanes, which always end a chain (their successors are
junction connectors, with another ``is_intersection`` flag).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from topomask.av2 import Av2FormatError

SIDE_FILE = "topomask_traffic_elements.json"
SIDE_FORMAT = "topomask-traffic-elements"
SIDE_VERSION = 1
N_ATTRIBUTES = 13
CATEGORIES = (1, 2)
"""OpenLane-V2 categories: 1 traffic light, 2 road sign."""


@dataclass(frozen=True)
class FrameElement:
    """One visible element of a keyframe: ``points`` (2, 2) float32 ``[[x1, y1], [x2, y2]]`` front-image pixels."""

    id: int
    category: int
    attribute: int
    points: np.ndarray


@dataclass(frozen=True)
class TrafficLog:
    """A log's side file: ``frames`` timestamp (ns) -> visible elements; ``controls`` element id -> lane ids."""

    path: Path
    frames: dict[int, list[FrameElement]]
    controls: dict[int, frozenset[int]]

    def at(self, timestamp_ns: int) -> list[FrameElement]:
        """The elements visible at ``timestamp_ns`` ([] for a keyframe the file does not list)."""
        return self.frames.get(int(timestamp_ns), [])


def _field(doc: dict[str, Any], key: str, kind: type | tuple[type, ...], where: str, path: Path, log_id: str,
           expected: str) -> Any:
    value = doc.get(key) if isinstance(doc, dict) else None
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        raise Av2FormatError(f"{where}{key}: expected {expected}, got {value!r}"[:300], path=path, log_id=log_id)
    return value


def read_traffic_log(log_dir: Path) -> TrafficLog | None:
    """The log's side file, or None where there is none.

    Raises:
        Av2FormatError: the file is not valid JSON or a field is missing or malformed (named with the expectation).
    """
    path = Path(log_dir) / SIDE_FILE
    if not path.is_file():
        return None
    log_id = Path(log_dir).name
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise Av2FormatError(f"not valid JSON ({exc})", path=path, log_id=log_id) from exc
    if not isinstance(doc, dict) or doc.get("format") != SIDE_FORMAT or doc.get("version") != SIDE_VERSION:
        raise Av2FormatError(f"expected format {SIDE_FORMAT!r} version {SIDE_VERSION}", path=path, log_id=log_id)
    controls: dict[int, frozenset[int]] = {}
    for k, item in enumerate(_field(doc, "elements", list, "", path, log_id, "a list")):
        where = f"elements[{k}]."
        te_id = _field(item, "id", int, where, path, log_id, "an integer")
        lanes = _field(item, "controls", list, where, path, log_id, "a list of lane-segment ids")
        if not all(isinstance(x, int) and not isinstance(x, bool) for x in lanes):
            raise Av2FormatError(f"{where}controls: expected integer lane-segment ids", path=path, log_id=log_id)
        controls[te_id] = frozenset(lanes)
    frames: dict[int, list[FrameElement]] = {}
    for ts, entries in _field(doc, "frames", dict, "", path, log_id, "a dict timestamp -> list").items():
        if not isinstance(entries, list) or not ts.isdigit():
            raise Av2FormatError(f"frames[{ts!r}]: expected a timestamp (ns) -> list", path=path, log_id=log_id)
        items = []
        for k, e in enumerate(entries):
            where = f"frames[{ts}][{k}]."
            te_id = _field(e, "id", int, where, path, log_id, "an integer")
            if te_id not in controls:
                raise Av2FormatError(f"{where}id: {te_id} is not in elements", path=path, log_id=log_id)
            category = _field(e, "category", int, where, path, log_id, "1 (light) or 2 (sign)")
            attribute = _field(e, "attribute", int, where, path, log_id, "an integer in 0..12")
            points = np.asarray(_field(e, "points", list, where, path, log_id, "[[x1, y1], [x2, y2]]"),
                                dtype=np.float32)
            if category not in CATEGORIES or not 0 <= attribute < N_ATTRIBUTES:
                raise Av2FormatError(f"{where}category/attribute: expected 1..2 / 0..12, got {category} / {attribute}",
                                     path=path, log_id=log_id)
            if points.shape != (2, 2) or not (points[0] < points[1]).all():
                raise Av2FormatError(f"{where}points: expected [[x1, y1], [x2, y2]] with x1 < x2, y1 < y2",
                                     path=path, log_id=log_id)
            items.append(FrameElement(te_id, category, attribute, points))
        frames[int(ts)] = items
    return TrafficLog(path, frames, controls)


def frame_traffic(elements: list[FrameElement], controls: dict[int, frozenset[int]], tails: list[int | None],
                  first_id: int) -> tuple[list[dict[str, Any]], np.ndarray]:
    """``(traffic_element items, topology_lcte (L, T) int8)`` of one frame.

    Args:
        elements: the frame's visible elements.
        controls: element id -> controlled lane-segment ids.
        tails: per frame centerline, its chain's last lane-segment id where the piece reaches the chain's end
            inside the box, else None.
        first_id: the first free id of the frame (elements get ``first_id``, ``first_id + 1``, ...).
    """
    items = [{"id": first_id + n, "category": e.category, "attribute": e.attribute, "points": e.points.copy()}
             for n, e in enumerate(elements)]
    lcte = np.zeros((len(tails), len(elements)), dtype=np.int8)
    for n, e in enumerate(elements):
        lanes = controls[e.id]
        for i, tail in enumerate(tails):
            if tail is not None and tail in lanes:
                lcte[i, n] = 1
    return items, lcte
