"""An OpenLane-V2 release on disk (``data=openlane_v2``): its layout, the info-tree collector, geographic re-splits.

A Subset-A release comes in one of two layouts (OpenDriveLab/OpenLane-V2 ``data/README.md``, "Hierarchy"):

* **pickles**: ``<root>/data_dict_subset_A_<part>.pkl``, what the devkit's ``data/OpenLane-V2/preprocess.py``
  writes (its ``collect()``: train keeps every point, val / test every 20th);
* **info tree**: ``<root>/<part>/<segment>/info/<timestamp>.json`` as downloaded, next to
  ``<root>/<part>/<segment>/image/<camera>/<timestamp>.jpg``.

Both give ``{(part, segment_id, timestamp): frame}`` collections with ``image_path`` relative to ``<root>``.
:func:`collect_info_tree` turns an info tree into the pickles' form as the devkit's ``collect()`` does: the same
keys, dtypes and point intervals, and a frame without ``annotation`` (the public test split has none;
``task=predict`` predicts it) kept as it is.

:func:`resplit` re-assigns a release's frames to the geographic splits of the TopoMaskV3 authors' split JSONs
(``data/Subset-A-<split>/data_dict_subset_A_<split>.json`` of artest08/OpenLane-V2, branch ``different_splits``:
the data_dict format, whole segments re-assigned regardless of their release part; see
``docs/reference/data-formats.md``, "The geographic splits (TopoMaskV3 fork)").

:func:`write_release_tree` writes our own frames (synthetic or built from AV2 logs) in the official layout.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from topomask.gt.annotate import EVAL_POINT_INTERVAL
from topomask.gt.formats import (
    PARTS,
    FrameKey,
    OpenLaneFormatError,
    read_collection,
    read_data_dict,
    read_info_json,
    subsample_lines,
    write_collection,
    write_data_dict,
    write_info_json,
)
from topomask.io import write_json_atomic

#: the devkit's collected pickle of one part
PICKLE_NAME = "data_dict_subset_A_{part}.pkl"
#: both layouts, as error messages state them
EXPECTED_LAYOUT = ("the devkit's collected pickles <root>/data_dict_subset_A_{train,val}.pkl (preprocess.py), or the "
                   "downloaded info tree <root>/{train,val}/<segment>/info/<timestamp>.json with "
                   "<root>/<part>/<segment>/image/<camera>/<timestamp>.jpg")
#: parts a release must have to train and validate
REQUIRED_PARTS = ("train", "val")
COLLECTED_MARKER = "COLLECTED.json"


#: the TopoMaskV3 fork's file name of a geographic split's JSON
SPLIT_FILE_NAME = "data_dict_subset_A_{split}.json"


def split_file_for(split: str, release_file: str | None, split_dir: str | None) -> str | None:
    """The split JSON a job re-splits the release with: ``release_file`` (``split.release_file``) where set; else,
    for a split other than ``original``, ``<split_dir>/data_dict_subset_A_<split>.json`` (the fork's name) where
    ``split_dir`` (``data.split_dir``) is set; else ``None`` (the official split, or an error for a geographic
    one, raised by the config validation)."""
    if release_file is not None:
        return str(release_file)
    if split != "original" and split_dir is not None:
        return str(Path(split_dir) / SPLIT_FILE_NAME.format(split=split))
    return None


class ReleaseLayoutError(FileNotFoundError):
    """``data.root`` is not an OpenLane-V2 release in either layout; the message names the root and the layout."""


class ReleaseSplitError(ValueError):
    """A split file does not fit the release (frames it lists that the release lacks, or lacks annotation)."""


@dataclass(frozen=True)
class ReleaseLayout:
    """Where a release's parts are.

    Attributes:
        root: the release root (resolved).
        kind: ``"pickles"`` or ``"info_tree"`` (pickles win where a root holds both).
        pickles: part -> collected pickle, for the parts the root has one of.
        info_parts: parts with an info tree ``<root>/<part>/<segment>/info/*.json``.
    """

    root: Path
    kind: str
    pickles: Mapping[str, Path]
    info_parts: tuple[str, ...]

    @property
    def parts(self) -> tuple[str, ...]:
        """Every part the release has, as a pickle or as an info tree, in train / val / test order."""
        return tuple(part for part in PARTS if part in self.pickles or part in self.info_parts)


def _has_info_tree(part_dir: Path) -> bool:
    """Whether ``part_dir`` holds at least one ``<segment>/info/<timestamp>.json`` (stops at the first)."""
    if not part_dir.is_dir():
        return False
    for segment in part_dir.iterdir():
        info = segment / "info"
        if info.is_dir() and next(info.glob("*.json"), None) is not None:
            return True
    return False


def detect_layout(root: str | Path) -> ReleaseLayout:
    """The layout of the release at ``root``: cheap (no frame is read), so it runs before any work.

    Raises:
        ReleaseLayoutError: ``root`` is missing, or has neither layout for both train and val; the message is
            one line naming ``root``, what it holds and :data:`EXPECTED_LAYOUT`.
    """
    path = Path(root).expanduser().resolve()
    if not path.is_dir():
        raise ReleaseLayoutError(f"data.root={path}: no such folder; expected an OpenLane-V2 release: "
                                 f"{EXPECTED_LAYOUT}")
    pickles = {part: path / PICKLE_NAME.format(part=part) for part in PARTS
               if (path / PICKLE_NAME.format(part=part)).is_file()}
    info_parts = tuple(part for part in PARTS if _has_info_tree(path / part))
    if all(part in pickles for part in REQUIRED_PARTS):
        return ReleaseLayout(path, "pickles", pickles, info_parts)
    if all(part in info_parts for part in REQUIRED_PARTS):
        return ReleaseLayout(path, "info_tree", pickles, info_parts)
    found = sorted(p.name for p in path.iterdir())[:8]
    raise ReleaseLayoutError(f"data.root={path} is not an OpenLane-V2 release (it holds {found or 'nothing'}, "
                             f"pickles for {sorted(pickles) or 'no part'}, info trees for "
                             f"{list(info_parts) or 'no part'}); expected {EXPECTED_LAYOUT}")


def info_tree_files(part_dir: Path) -> list[Path]:
    """Every ``<segment>/info/<timestamp>.json`` under ``part_dir``, sorted by segment then timestamp."""
    return sorted(part_dir.glob("*/info/*.json"), key=lambda p: (p.parent.parent.name, p.stem))


def collect_info_tree(layout: ReleaseLayout, parts: tuple[str, ...], out_dir: Path, identity: Any,
                      progress: bool = True) -> dict[str, Path]:
    """Collect the info trees of ``parts`` into ``<out_dir>/data_dict_subset_A_<part>.pkl`` (reused when
    ``out_dir``'s marker holds the same ``identity``: the release's data identity).

    Points as the devkit's ``preprocess.py``: train every point, val / test every 20th (201 -> 11). Train and
    val frames must carry ``annotation`` (the devkit's ``collect()`` would keep such a frame and fail later, in
    training); test frames may lack it (kept, see the module docstring).

    Raises:
        ReleaseLayoutError: a part without an info tree.
        OpenLaneFormatError: an unreadable info JSON (named), or a train / val frame
            without annotation.
    """
    marker = out_dir / COLLECTED_MARKER
    paths = {part: out_dir / PICKLE_NAME.format(part=part) for part in parts}
    done = json.loads(marker.read_text()) if marker.is_file() else {}
    todo = [part for part in parts if done.get(part) != identity or not paths[part].is_file()]
    for part in todo:
        if part not in layout.info_parts:
            raise ReleaseLayoutError(f"data.root={layout.root}: no info tree for part {part!r} "
                                     f"({layout.root / part}/<segment>/info/<timestamp>.json)")
        files = info_tree_files(layout.root / part)
        interval = 1 if part == "train" else EVAL_POINT_INTERVAL
        collection: dict[FrameKey, dict[str, Any]] = {}
        for file in tqdm(files, desc=f"collect {part}", unit="frame", disable=not progress):
            frame = read_info_json(file)
            if part != "test" and "annotation" not in frame:
                raise OpenLaneFormatError(f"{file}: field 'annotation' is missing (expected on every {part} frame)")
            collection[(part, str(frame.get("segment_id", file.parent.parent.name)), file.stem)] = \
                subsample_lines(frame, interval)
        write_collection(paths[part], collection)
        done[part] = identity
        write_json_atomic(marker, done)
    return paths


def release_collections(layout: ReleaseLayout, parts: tuple[str, ...], cache_dir: Path, identity: Any,
                        progress: bool = True) -> dict[str, Path]:
    """part -> collected pickle for ``parts``: the release's own pickles, else its info tree collected into
    ``cache_dir`` (:func:`collect_info_tree`)."""
    own = {part: layout.pickles[part] for part in parts if part in layout.pickles}
    missing = tuple(part for part in parts if part not in own)
    return own | (collect_info_tree(layout, missing, cache_dir, identity, progress) if missing else {})


def _eval_points(frame: Mapping[str, Any]) -> dict[str, Any]:
    """``frame`` with evaluation points: a line of more than 11 points (a train frame: every point) keeps every
    20th, as ``preprocess.py`` does for val; an already subsampled line (a val / test frame) is kept."""
    lines = (frame.get("annotation") or {}).get("lane_centerline") or []
    full = any(len(line["points"]) > 1 + 10 for line in lines)
    return subsample_lines(frame, EVAL_POINT_INTERVAL) if full else dict(frame)


def resplit(collections: Mapping[str, Path], split_file: str | Path, split_name: str
            ) -> tuple[dict[str, dict[FrameKey, dict[str, Any]]], dict[str, Any]]:
    """Re-assign the frames of a release's ``collections`` (part -> pickle) to the parts of ``split_file``.

    Every frame the file lists under ``train`` / ``val`` / ``test`` (non-empty parts only) is looked up by
    ``(segment, timestamp)`` in whichever release part holds it and re-keyed ``(new part, segment, timestamp)``.
    Train frames keep their points (11 where they come from the release's val / test: the raster targets are
    drawn from the polyline either way); val / test frames get the evaluation points (11).

    Returns:
        ``(collections, stats)``: new part -> collection; stats with per part the segment and frame counts and
        ``from_release[new part][release part]`` frame counts.

    Raises:
        ReleaseSplitError: the file lists frames the release lacks or that lack annotation (count, first
            examples, where such GT comes from).
        OpenLaneFormatError: the split file is not in data_dict format.
    """
    wanted = {part: segments for part, segments in read_data_dict(split_file).items() if segments}
    index: dict[tuple[str, str], tuple[str, dict[str, Any]]] = {}
    for part, path in collections.items():
        for (_, segment, ts), frame in read_collection(path).items():
            index[(segment, ts)] = (part, frame)
    out: dict[str, dict[FrameKey, dict[str, Any]]] = {}
    stats: dict[str, Any] = {"split": split_name, "split_file": str(Path(split_file).resolve()), "parts": {},
                             "from_release": {}}
    missing: list[str] = []
    unannotated: list[str] = []
    for part, segments in wanted.items():
        frames: dict[FrameKey, dict[str, Any]] = {}
        origin: dict[str, int] = {}
        for segment, stamps in segments.items():
            for ts in map(str, stamps):
                found = index.get((segment, ts))
                if found is None:
                    missing.append(f"{part}/{segment}/{ts}")
                    continue
                source, frame = found
                if "annotation" not in frame:
                    unannotated.append(f"{part}/{segment}/{ts} (release part {source})")
                    continue
                frames[(part, segment, ts)] = frame if part == "train" else _eval_points(frame)
                origin[source] = origin.get(source, 0) + 1
        out[part] = frames
        stats["parts"][part] = {"segments": len(segments), "frames": len(frames)}
        stats["from_release"][part] = dict(sorted(origin.items()))
    if missing or unannotated:
        problem = (f"{len(missing)} frames the release lacks (first: {missing[:3]})" if missing else
                   f"{len(unannotated)} frames without annotation (first: {unannotated[:3]})")
        raise ReleaseSplitError(
            f"split.release_file={split_file} (split {split_name}) lists {problem}; the authors' geographic splits "
            "also take segments of the official test split, whose GT they released separately "
            "(openlanev2_sA_test_anno.zip of artest08/OpenLane-V2: its info/ goes under <root>/test/<segment>/info)")
    return out, stats


def _link(target: Path, link: Path) -> None:
    """``link`` -> ``target`` (absolute symlink; replaced where it exists)."""
    link.parent.mkdir(parents=True, exist_ok=True)
    if link.is_symlink() or link.exists():
        link.unlink()
    link.symlink_to(target.resolve())


def write_release_tree(root: Path, frames: Iterable[tuple[str, Mapping[str, Any]]], data_root: Path) -> Path:
    """Write ``frames`` (``(part, frame)`` pairs, full points) as an OpenLane-V2 release in the official layout
    under ``root``, which ``data=openlane_v2 data.root=<root>`` then reads:

    * ``<part>/<segment>/info/<timestamp>.json`` (:func:`topomask.gt.formats.write_info_json` at the official
      ``<split>/<segment>/info`` level), its ``image_path`` set to ``<part>/<segment>/image/<camera>/<ts>.jpg``
      and ``lidar_path`` to ``<part>/<segment>/lidar/<ts>.feather`` (the TopoMaskV3 fork's LiDAR place);
    * those images and sweeps as symlinks to the files under ``data_root`` that the frames name;
    * ``data_dict_subset_A.json``, the data_dict of the frames.

    Returns ``root``.
    """
    data_dict: dict[str, dict[str, list[int]]] = {}
    for part, frame in frames:
        segment, ts = str(frame["segment_id"]), str(frame["timestamp"])
        base = Path(part) / segment
        out = {**frame, "sensor": {}}
        for camera, entry in (frame.get("sensor") or {}).items():
            rel = base / "image" / camera / f"{ts}.jpg"
            if entry.get("image_path") is not None:
                _link(data_root / entry["image_path"], root / rel)
            out["sensor"][camera] = {**entry, "image_path": rel.as_posix()}
        if frame.get("lidar_path") is not None:
            rel = base / "lidar" / f"{ts}.feather"
            _link(data_root / frame["lidar_path"], root / rel)
            out["lidar_path"] = rel.as_posix()
        write_info_json(root / part, out)
        data_dict.setdefault(part, {}).setdefault(segment, []).append(int(ts))
    write_data_dict(root / "data_dict_subset_A.json", data_dict)
    return root
