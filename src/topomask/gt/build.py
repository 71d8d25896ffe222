"""Turning a folder of AV2 logs into an OpenLane-V2-format dataset for one range and split.

Output layout under ``out``::

    manifest.json                          range, data root, options, per-log status, failures
    logs/<log_id>/frames.pkl               the log's frames, 201 points per line (pickle conventions); traffic
                                           elements from the log's ``topomask_traffic_elements.json`` where it
                                           has one (``topomask.gt.traffic``)
    logs/<log_id>/log.json                 city, segments, keyframe and trajectory positions (for splits)
    logs/<log_id>/DONE.json                written last: the log is complete for these options
    release/<split>/                       only with ``info_json=True``: the split as an OpenLane-V2 release in
                                           the official layout (``topomask.gt.release.write_release_tree``:
                                           <part>/<segment>/info/<timestamp>.json, ~0.3 MB a frame at 201 points
                                           per line, images and LiDAR linked), readable by data=openlane_v2
    splits/<split>.json                    assignment, log counts, overlap statistic, rule
    data_dict_<split>.json                 the split in OpenLane-V2 data_dict format
    data_dict_<split>_<part>.pkl           collected pickles: train 201 points, val/test 11

Logs run in parallel processes. A run resumes: a log whose ``DONE.json`` matches the options is not
redone, and since every file is written atomically and ``DONE.json`` last, a half-written log is redone.
A log that fails (missing map, malformed map JSON, no poses, ...) is reported with its log id and file
while the other logs complete.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from collections.abc import Mapping
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from topomask.av2 import Av2FormatError, SensorLog, find_logs, read_calibration
from topomask.gt.annotate import EVAL_POINT_INTERVAL, LogAnnotator
from topomask.gt.formats import collect, read_data_dict, write_collection, write_data_dict
from topomask.gt.frames import FrameFactory
from topomask.gt.keyframes import DataDict, Segment, every_period, log_segments
from topomask.gt.ranges import get_range
from topomask.gt.release import write_release_tree
from topomask.gt.splits import (
    SPLIT_NAMES,
    LogSummary,
    Split,
    read_lilja_lists,
    split_far,
    split_from_data_dict,
    split_from_log_lists,
    split_near,
    split_original,
)
from topomask.gt.traffic import read_traffic_log
from topomask.gt.zones import ZoneSet, read_zone_file
from topomask.io import load_pickle, write_json_atomic, write_pickle_atomic

GT_VERSION = 1
TRAJECTORY_PERIOD_NS = 100_000_000
"""Trajectory sampling for the Near rule: 10 Hz, the LiDAR rate Lilja et al. use."""


class GroundTruthBuildError(RuntimeError):
    """Some logs failed; ``failures`` maps log id -> message (naming the log and the file)."""

    def __init__(self, failures: Mapping[str, str]) -> None:
        self.failures = dict(failures)
        lines = "\n".join(f"  {msg}" for msg in self.failures.values())
        super().__init__(f"{len(self.failures)} log(s) failed:\n{lines}")


@dataclass(frozen=True)
class LogJob:
    """Everything a worker needs to process one log (picklable)."""

    log_dir: Path
    out_dir: Path
    data_root: Path
    range_name: str
    source: str
    lane_types: tuple[str, ...] | None
    record_parts: bool
    fingerprint: dict[str, Any]


_KEYFRAME_DICT: DataDict | None = None


def _init_worker(keyframe_dict: DataDict | None) -> None:
    global _KEYFRAME_DICT
    _KEYFRAME_DICT = keyframe_dict


def process_log(job: LogJob, keyframe_dict: DataDict | None) -> LogSummary:
    """Generate, write and mark done one log's frames; returns its summary.

    Raises:
        Av2FormatError: the log's map, poses or calibration are missing or malformed.
    """
    log = SensorLog(job.log_dir)
    amap = log.map
    poses = log.poses
    calibration = read_calibration(job.log_dir) if (job.log_dir / "calibration").is_dir() else {}
    segments = log_segments(log, keyframe_dict)
    if not job.record_parts:
        segments = [Segment(s.segment_id, s.timestamps_ns, None) for s in segments]
    lane_types = frozenset(job.lane_types) if job.lane_types is not None else None
    annotator = LogAnnotator(amap, get_range(job.range_name), lane_types)
    factory = FrameFactory(log, job.data_root, job.source, calibration)
    traffic_log = read_traffic_log(job.log_dir)
    frames = []
    keyframe_xy = []
    for seg in segments:
        for ts in seg.timestamps_ns:
            pose = poses.at(ts)
            traffic = None if traffic_log is None else (traffic_log.at(ts), traffic_log.controls)
            frames.append(factory.frame(seg.segment_id, ts, pose, annotator.annotate(pose, traffic)))
            keyframe_xy.append(pose.translation[:2])
    traj_idx = poses.nearest_index(every_period(poses.timestamps_ns, TRAJECTORY_PERIOD_NS, TRAJECTORY_PERIOD_NS // 4))
    summary = LogSummary(log.log_id, log.city_name, segments, np.array(keyframe_xy).reshape(-1, 2),
                         poses.translation[traj_idx, :2])
    log_out = job.out_dir / "logs" / log.log_id
    write_pickle_atomic(log_out / "frames.pkl", frames)
    write_json_atomic(log_out / "log.json", summary.to_json())
    write_json_atomic(log_out / "DONE.json", job.fingerprint)
    return summary


def _run_job(job: LogJob) -> tuple[str, LogSummary | None, str | None]:
    """Worker entry: ``(log_id, summary, None)`` or ``(log_id, None, error message)``; never raises."""
    try:
        return job.log_dir.name, process_log(job, _KEYFRAME_DICT), None
    except Av2FormatError as exc:
        return job.log_dir.name, None, str(exc)
    except Exception as exc:  # any other failure must not stop the other logs
        return job.log_dir.name, None, f"log {job.log_dir.name}: {job.log_dir}: {type(exc).__name__}: {exc}"


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:16]


def _is_done(out_dir: Path, log_id: str, fingerprint: Mapping[str, Any]) -> bool:
    done = out_dir / "logs" / log_id / "DONE.json"
    try:
        return json.loads(done.read_text()) == fingerprint and (done.parent / "frames.pkl").is_file()
    except (OSError, json.JSONDecodeError):
        return False


@dataclass
class DatasetResult:
    """What :func:`build_dataset` produced.

    Attributes:
        out_dir: the output folder.
        split: the split (assignment, overlap statistic).
        data_dict_path: the split's data_dict JSON.
        collections: part -> collected pickle (parts with frames only).
        logs: log id -> summary, for every log that completed.
        failures: log id -> message, for logs that failed (only with ``skip_bad_logs``).
        redone: log ids processed in this run (the others were resumed).
        data_root: the folder that ``image_path`` / ``lidar_path`` in frames are relative to.
    """

    out_dir: Path
    split: Split
    data_dict_path: Path
    collections: dict[str, Path]
    logs: dict[str, LogSummary]
    failures: dict[str, str] = field(default_factory=dict)
    redone: list[str] = field(default_factory=list)
    data_root: Path | None = None


def resolve_logs_root(logs: str | os.PathLike[str]) -> tuple[Path, str, ZoneSet | None]:
    """``(folder holding the logs, meta_data.source, world zones)``: a synthetic world (``world.json``) or AV2 logs.

    Raises:
        FileNotFoundError: not a folder, or a synthetic world without its ``COMPLETE`` marker.
    """
    root = Path(logs)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: not a folder (expected a folder of AV2 logs or a synthetic world)")
    if root.name == "logs" and (root.parent / "world.json").is_file():  # a world's logs/ folder itself
        root = root.parent
    if (root / "world.json").is_file():
        if not (root / "COMPLETE").is_file():
            raise FileNotFoundError(f"{root}: synthetic world has no COMPLETE marker (still being written?)")
        return root / "logs", "topomask-synth", read_zone_file(root / "world.json")
    return root, "argoverse2", None


def check_split_inputs(name: str, *, zones: ZoneSet | None = None, lilja: str | os.PathLike[str] | None = None,
                       split_json: DataDict | None = None) -> None:
    """Fail fast, before any log is processed, if split ``name`` cannot be made from these inputs."""
    if split_json is not None:
        return
    if name not in SPLIT_NAMES:
        raise ValueError(f"unknown split {name!r}; valid splits: {', '.join(SPLIT_NAMES)} (or pass a split JSON)")
    if name == "original":
        return
    if lilja is not None:
        read_lilja_lists(lilja, name)
    elif name == "near" and zones is None:
        raise ValueError("split 'near' needs zones: a synthetic world, --zones FILE or --lilja DIR")
    elif name != "near" and zones is not None and name not in zones.far_folds:
        raise ValueError(f"{zones.source}: far_folds has no {name!r}; defined folds: {', '.join(zones.far_folds)}")


def make_split(name: str, logs: list[LogSummary], *, zones: ZoneSet | None = None,
               lilja: str | os.PathLike[str] | None = None, split_json: DataDict | None = None,
               seed: int = 0) -> Split:
    """The split ``name`` over ``logs`` (see :func:`build_dataset` for the arguments)."""
    check_split_inputs(name, zones=zones, lilja=lilja, split_json=split_json)
    if split_json is not None:
        return split_from_data_dict(logs, name, split_json)
    if name == "original":
        return split_original(logs, seed)
    if lilja is not None:
        return split_from_log_lists(logs, name, read_lilja_lists(lilja, name))
    if name == "near" and zones is not None:  # check_split_inputs refused near without zones
        return split_near(logs, zones)
    return split_far(logs, name, zones.far_folds if zones is not None else None)


def build_dataset(
    logs: str | os.PathLike[str],
    out: str | os.PathLike[str],
    range_name: str = "r50",
    split: str | None = None,
    *,
    openlane_dict: str | os.PathLike[str] | None = None,
    split_json: str | os.PathLike[str] | None = None,
    zones: str | os.PathLike[str] | None = None,
    lilja: str | os.PathLike[str] | None = None,
    lane_types: tuple[str, ...] | None = None,
    info_json: bool = False,
    workers: int | None = None,
    progress: bool = True,
    skip_bad_logs: bool = False,
    seed: int = 0,
) -> DatasetResult:
    """Generate OpenLane-V2 ground truth for every log under ``logs`` and write ``split``'s collections.

    Args:
        logs: a folder of AV2 logs (searched recursively) or a synthetic world folder (``world.json``,
            ``logs/``, ``COMPLETE``), whose zones and far folds are then used.
        out: output folder (see the module docstring); reruns resume.
        range_name: ``r50`` or ``r100``.
        split: ``original`` (default), ``near``, ``farA``, ``farB`` or ``farC``; with ``split_json`` any name
            (default: the file's stem).
        openlane_dict: OpenLane-V2 ``data_dict_subset_A.json``: real logs take their keyframes and
            original parts from it.
        split_json: a released split in data_dict format (e.g. the TopoMaskV3 authors' near JSON);
            logs are assigned by their keyframe timestamps.
        zones: a zone file (overrides a world's zones).
        lilja: a checkout of LiljaAdam/geographical-splits: Near/Far use its log lists.
        lane_types: AV2 lane types kept as centerlines (default all).
        info_json: also write the split as an OpenLane-V2 release in the official layout under
            ``<out>/release/<split>/`` (see the module docstring; the collections are built from ``frames.pkl``).
        workers: processes (default: CPU count); 1 runs in this process.
        progress: show a progress bar.
        skip_bad_logs: write the split from the logs that completed even if some failed.
        seed: seed of the random ``original`` split of logs in no data_dict.

    Raises:
        ValueError: unknown split or range, or a split its inputs cannot make (all before any work).
        FileNotFoundError: no logs, an unfinished synthetic world, or a missing Lilja list (before any work).
        GroundTruthBuildError: some logs failed (after the others completed), unless ``skip_bad_logs``.
    """
    out_dir = Path(out)
    get_range(range_name)
    if split is None:
        split = Path(split_json).stem if split_json is not None else "original"
    logs_dir, source, world_zones = resolve_logs_root(logs)
    zone_set = read_zone_file(zones) if zones is not None else world_zones
    released = read_data_dict(split_json) if split_json is not None else None
    check_split_inputs(split, zones=zone_set, lilja=lilja, split_json=released)
    keyframe_dict = read_data_dict(openlane_dict) if openlane_dict is not None else released
    log_dirs = find_logs(logs_dir)
    if not log_dirs:
        raise FileNotFoundError(f"{logs_dir}: no AV2 logs found (expected folders with city_SE3_egovehicle.feather "
                                "or map/)")
    names = [p.name for p in log_dirs]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"{logs_dir}: several log folders share the id(s) {dup}; pass a folder with each log once")

    data_root = (logs_dir.parent if source == "topomask-synth" else Path(logs)).resolve()
    fingerprint = {"gt_version": GT_VERSION, "range": range_name, "source": source,
                   "lane_types": list(lane_types) if lane_types else None, "record_parts": openlane_dict is not None,
                   "keyframes": _digest(keyframe_dict) if keyframe_dict else None, "data_root": str(data_root)}
    done = {d.name for d in log_dirs if _is_done(out_dir, d.name, fingerprint)}
    jobs = [LogJob(d, out_dir, data_root, range_name, source, lane_types, openlane_dict is not None, fingerprint)
            for d in log_dirs if d.name not in done]
    summaries = {name: LogSummary.from_json(json.loads((out_dir / "logs" / name / "log.json").read_text()))
                 for name in sorted(done)}
    failures: dict[str, str] = {}
    bar = tqdm(total=len(log_dirs), initial=len(summaries), desc=f"ground truth {range_name}", unit="log",
               disable=not progress, file=sys.stderr)
    n_workers = min(workers or os.cpu_count() or 1, max(len(jobs), 1))
    if n_workers <= 1:
        _init_worker(keyframe_dict)
        results = (_run_job(job) for job in jobs)
        for log_id, summary, error in results:
            _record(log_id, summary, error, summaries, failures, bar)
    else:
        with ProcessPoolExecutor(n_workers, mp_context=get_context("spawn"), initializer=_init_worker,
                                 initargs=(keyframe_dict,)) as pool:
            for future in as_completed([pool.submit(_run_job, job) for job in jobs]):
                _record(*future.result(), summaries, failures, bar)
    bar.close()
    write_json_atomic(out_dir / "manifest.json", {
        "gt_version": GT_VERSION, "range": range_name, "box": get_range(range_name).as_list(),
        "data_root": str(data_root), "source": source, "logs": sorted(summaries), "failures": failures,
        "options": fingerprint,
    })
    if failures and not skip_bad_logs:
        raise GroundTruthBuildError(failures)

    ordered = [summaries[k] for k in sorted(summaries)]
    chosen = make_split(split, ordered, zones=zone_set, lilja=lilja, split_json=released, seed=seed)
    result = _write_split(out_dir, chosen, ordered, data_root if info_json else None)
    result.failures = failures
    result.redone = sorted(j.log_dir.name for j in jobs if j.log_dir.name in summaries)
    result.data_root = data_root
    return result


def _record(log_id: str, summary: LogSummary | None, error: str | None, summaries: dict[str, LogSummary],
            failures: dict[str, str], bar: tqdm) -> None:
    if summary is not None:
        summaries[log_id] = summary
    else:
        failures[log_id] = error or f"log {log_id}: failed"
        tqdm.write(f"error: {failures[log_id]}", file=sys.stderr)
    bar.update(1)


def _write_split(out_dir: Path, split: Split, logs: list[LogSummary], release_from: Path | None = None
                 ) -> DatasetResult:
    """Write ``split``'s data_dict, statistics and collections; with ``release_from`` (the data root) also
    the split as an official-layout release under ``<out_dir>/release/<split>/``."""
    data_dict = split.data_dict(logs)
    dd_path = write_data_dict(out_dir / f"data_dict_{split.name}.json", data_dict)
    write_json_atomic(out_dir / "splits" / f"{split.name}.json", split.to_json())
    collections = {}
    for part in ("train", "val", "test"):
        members = [log for log in logs if split.assignment.get(log.log_id) == part]
        if not members:
            continue
        frames = []
        for log in members:
            with (out_dir / "logs" / log.log_id / "frames.pkl").open("rb") as fh:
                frames.extend((part, f) for f in load_pickle(fh))
        collection = collect(frames, eval_interval=EVAL_POINT_INTERVAL)
        collections[part] = write_collection(out_dir / f"data_dict_{split.name}_{part}.pkl", collection)
        if release_from is not None:
            write_release_tree(out_dir / "release" / split.name, frames, release_from)
    return DatasetResult(out_dir, split, dd_path, collections, {log.log_id: log for log in logs})
