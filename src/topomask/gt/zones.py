"""Geographic zone definitions for the Near and Far splits.

Zone file (JSON; the synthetic world writes the same two keys into ``<world_root>/world.json``)::

    {"zones": {"<CITY>": {"val": [[[x, y], ...], ...], "test": [[[x, y], ...], ...]}},
     "far_folds": {"farA": {"train": ["<CITY>", ...], "val": ["<CITY>", ...]}, "farB": {...}, "farC": {...}}}

Polygons are in the AV2 city frame of that city, metres. ``far_folds`` is optional; without it the
real-AV2 folds of Lilja et al. (``far_extrapolation_splits/argoverse2``) are used.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.path import Path as MplPath

AV2_REST = ("ATX", "DTW", "PAO", "WDC")
AV2_FAR_FOLDS: dict[str, dict[str, list[str]]] = {
    "farA": {"train": ["MIA", "PIT"], "val": list(AV2_REST)},
    "farB": {"train": ["MIA", *AV2_REST], "val": ["PIT"]},
    "farC": {"train": ["PIT", *AV2_REST], "val": ["MIA"]},
}
"""City hold-out folds on real AV2 (Lilja et al. far README; TopoMaskV3 Table "splits"): REST = ATX, DTW, PAO, WDC."""


class ZoneFormatError(ValueError):
    """A zone file does not match the format above; the message names the file and the field."""


@dataclass
class ZoneSet:
    """Val/test zone polygons per city plus the Far folds.

    Attributes:
        zones: city -> part (``val``/``test``) -> list of (V, 2) float64 polygons, city frame, metres.
        far_folds: fold name -> ``{"train": [cities], "val": [cities]}``.
        source: where it was read from.
    """

    zones: dict[str, dict[str, list[np.ndarray]]]
    far_folds: dict[str, dict[str, list[str]]] = field(default_factory=lambda: dict(AV2_FAR_FOLDS))
    source: str = ""

    def part_of(self, city: str, trajectory_xy: np.ndarray) -> str:
        """Lilja's rule: ``val`` (else ``test``) if the whole (T, 2) trajectory lies inside one val (test) polygon."""
        for part in ("val", "test"):
            for polygon in self.zones.get(city, {}).get(part, []):
                if polygon_contains_all(polygon, trajectory_xy):
                    return part
        return "train"


def polygon_contains_all(polygon: np.ndarray, points_xy: np.ndarray) -> bool:
    """All (T, 2) points strictly inside the (V, 2) polygon (even-odd rule, ``matplotlib.path``).

    Lilja et al. test ``polygon.contains(LineString)`` with shapely; testing the densely sampled vertices
    (10 Hz, <= 2 m apart) is the same for convex zones and differs for concave ones only if the path
    cuts a corner between two samples.
    """
    if len(points_xy) == 0:
        return False
    return bool(MplPath(np.asarray(polygon, dtype=np.float64)).contains_points(np.asarray(points_xy)).all())


def _polygons(value: object, where: str, path: Path) -> list[np.ndarray]:
    if not isinstance(value, list):
        raise ZoneFormatError(f"{path}: {where}: expected a list of polygons [[[x, y], ...], ...]")
    out = []
    for i, poly in enumerate(value):
        arr = np.asarray(poly, dtype=np.float64) if isinstance(poly, list) else np.zeros(0)
        if arr.ndim != 2 or arr.shape[1] != 2 or len(arr) < 3 or not np.isfinite(arr).all():
            raise ZoneFormatError(f"{path}: {where}[{i}]: expected a polygon of >= 3 finite [x, y] vertices")
        out.append(arr)
    return out


def parse_zone_document(doc: object, path: str | os.PathLike[str]) -> ZoneSet:
    """Validate and convert a parsed zone document (see the module docstring)."""
    path = Path(path)
    if not isinstance(doc, dict) or not isinstance(doc.get("zones"), dict):
        raise ZoneFormatError(f"{path}: zones: expected {{'<CITY>': {{'val': [...], 'test': [...]}}}}")
    zones: dict[str, dict[str, list[np.ndarray]]] = {}
    for city, parts in doc["zones"].items():
        if not isinstance(parts, dict) or not set(parts) <= {"val", "test"}:
            raise ZoneFormatError(f"{path}: zones.{city}: expected keys among ['val', 'test']")
        zones[city] = {part: _polygons(polys, f"zones.{city}.{part}", path) for part, polys in parts.items()}
    folds = doc.get("far_folds", AV2_FAR_FOLDS)
    if not isinstance(folds, dict):
        raise ZoneFormatError(f"{path}: far_folds: expected {{fold: {{'train': [cities], 'val': [cities]}}}}")
    for name, fold in folds.items():
        ok = isinstance(fold, dict) and set(fold) <= {"train", "val", "test"} and "train" in fold and all(
            isinstance(v, list) and all(isinstance(c, str) for c in v) for v in fold.values())
        if not ok:
            raise ZoneFormatError(f"{path}: far_folds.{name}: expected {{'train': [cities], 'val': [cities]}}")
    return ZoneSet(zones, {k: {p: list(v) for p, v in f.items()} for k, f in folds.items()}, str(path))


def read_zone_file(path: str | os.PathLike[str]) -> ZoneSet:
    """Read a zone file, or ``<folder>/world.json`` when ``path`` is a synthetic-world folder."""
    path = Path(path)
    if path.is_dir():
        path = path / "world.json"
    try:
        doc = json.loads(path.read_bytes())
    except (OSError, json.JSONDecodeError) as exc:
        raise ZoneFormatError(f"{path}: cannot read zone file ({exc})") from exc
    return parse_zone_document(doc, path)
