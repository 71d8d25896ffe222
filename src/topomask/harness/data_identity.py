"""Identity of a real dataset on disk: which release a job reads, beyond its config.

``data.root`` is excluded from the config hashes (``hashing.data_exclude``: it locates the data), so for real data
the config alone does not tell two releases apart: two OpenLane-V2 releases under two roots would hash alike and
the second job would report the first one's record. :func:`release_identity` closes that gap cheaply, from file
metadata only (no file is read): the resolved root plus the sorted ``(path, size, mtime_ns)`` of the files that
define the release:

* ``data=openlane_v2``: the collected pickles ``data_dict_subset_A_*.pkl`` in the root (the devkit's
  ``preprocess.py`` output); without them, the info-JSON tree ``<split>/<segment>/info/<timestamp>.json`` of the
  official layout.
* ``data=av2_logs``: for every log folder (a folder with ``city_SE3_egovehicle.feather``), its top-level files and
  its ``map/`` files; the sensor folders are left out (hundreds of thousands of files, and a log's poses and map
  already identify it).

So two releases never share a prepare, train or eval record, and neither do a release and its edited copy. The
same release moved or copied to another path gets a new identity too (the root is part of it, and a copy has new
mtimes): its jobs run again instead of silently reusing records made from other files. A root that does not exist
or holds no release files has the identity of its path alone; the data builders then fail with the expected
layout.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

#: file patterns of an OpenLane-V2 release, relative to ``data.root``: the collected pickles, else the info tree
OPENLANE_V2_PICKLES = "data_dict_subset_A_*.pkl"
OPENLANE_V2_INFO_TREE = "*/*/info/*.json"
#: the file that marks an Argoverse 2 log folder
AV2_LOG_MARKER = "city_SE3_egovehicle.feather"


def _stat_rows(root: Path, files: Iterable[Path]) -> list[tuple[str, int, int]]:
    rows = []
    for path in files:
        stat = path.stat()
        rows.append((path.relative_to(root).as_posix(), int(stat.st_size), int(stat.st_mtime_ns)))
    return sorted(rows)


def openlane_v2_files(root: Path) -> list[Path]:
    """The files that define an OpenLane-V2 release under ``root``: its pickles, else its info JSONs."""
    pickles = sorted(p for p in root.glob(OPENLANE_V2_PICKLES) if p.is_file())
    return pickles or sorted(p for p in root.glob(OPENLANE_V2_INFO_TREE) if p.is_file())


def av2_files(root: Path) -> list[Path]:
    """Top-level and ``map/`` files of every AV2 log folder under ``root`` (``root`` itself may be one log)."""
    logs = [root] if (root / AV2_LOG_MARKER).is_file() else sorted(
        p for p in root.iterdir() if (p / AV2_LOG_MARKER).is_file())
    files: list[Path] = []
    for log in logs:
        files += [p for p in log.iterdir() if p.is_file()]
        if (log / "map").is_dir():
            files += [p for p in (log / "map").iterdir() if p.is_file()]
    return files


def file_identity(path: str | Path) -> dict[str, Any]:
    """``{"path", "bytes", "mtime_ns"}`` of a file a job reads beside its data (a split file), from its metadata;
    ``None`` sizes for a path that is no file."""
    resolved = Path(path).expanduser().resolve()
    stat = resolved.stat() if resolved.is_file() else None
    return {"path": str(resolved), "bytes": stat.st_size if stat else None,
            "mtime_ns": stat.st_mtime_ns if stat else None}


def release_identity(source: str, root: str | Path) -> dict[str, Any]:
    """``{"root": resolved root, "files": [(relative path, bytes, mtime_ns), ...]}`` of the release ``source``
    (``"openlane_v2"`` or ``"av2"``) under ``root``; ``files`` is empty when ``root`` is not a folder."""
    path = Path(root).expanduser().resolve()
    if source not in ("openlane_v2", "av2"):
        raise ValueError(f"data.source must be 'openlane_v2' or 'av2' for a release identity, got {source!r}")
    if not path.is_dir():
        return {"root": str(path), "files": []}
    files = openlane_v2_files(path) if source == "openlane_v2" else av2_files(path)
    return {"root": str(path), "files": _stat_rows(path, files)}
