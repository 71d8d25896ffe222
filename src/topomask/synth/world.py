"""Generate a whole synthetic world as Argoverse 2 sensor logs, cached by config hash.

Layout (read by the ground-truth and split code)::

    <root>/world.json                 zones, far folds, cities, per-log metadata, config
    <root>/logs/<log_id>/...          AV2 sensor-log layout (see `av2_writer.py`)
    <root>/COMPLETE                   written last

The world is generated into ``<root>.partial-<pid>`` and renamed to ``<root>`` only after
``COMPLETE`` is written, so a half-written world is never taken as complete. Logs are rendered
in parallel worker processes (``cfg.workers``); each log depends only on (seed, config, city,
log index), so the output does not depend on scheduling.

Drives: each log is ``keyframes_per_log`` keyframes at ``keyframe_interval_s`` (32 x 0.5 s =
16 s, an OpenLane-V2 segment). Poses are written at 20 Hz; camera images and LiDAR sweeps only at
the 2 Hz keyframes, all seven cameras and the LiDAR sharing each keyframe's timestamp (AV2 runs
cameras at 20 Hz and LiDAR at 10 Hz; OpenLane-V2 only uses 2 Hz frames, so the rest would be
disk and time spent on frames nobody reads). A share ``zone_log_fraction`` of each city's drives
is planned entirely inside its val or test zone; with probability ``revisit_probability`` a
drive starts where an earlier drive of that city started, under another visit (time of day,
exposure, traffic), which gives AV2-like geographic overlap.
"""

from __future__ import annotations

import hashlib
import multiprocessing as mp
import os
import shutil
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from ..io import write_bytes_atomic, write_json_atomic
from . import av2_writer
from .city import City, build_city, city_group
from .config import GENERATOR_VERSION, WorldConfig, config_hash
from .geometry import arc_length, point_in_polygon
from .render import render_depth, render_images, render_lidar
from .routes import Trajectory, drive, plan_route, route_path, traffic
from .sensors import make_lidar, make_rig
from .traffic import STREAM_TRAFFIC, TrafficElement, place_traffic_elements, traffic_objects
from .traffic_boxes import FRONT_CAMERA, frame_elements, write_side_file
from .visits import Visit, sample_visit

BASE_TIMESTAMP_NS = 315_960_000_000_000_000
POSE_RATE_HZ = 20
STREAM_PLAN, STREAM_LOG = 20, 21
FAR_FOLDS = {"farA": ((0, 1), (2,)), "farB": ((1, 2), (0,)), "farC": ((0, 2), (1,))}


@dataclass(frozen=True)
class LogPlan:
    city: int
    index: int
    log_id: str
    lanes: tuple[int, ...]
    zone_intent: str  # "val", "test" or "any"
    visit: Visit
    t0_ns: int
    map_number: int


def default_cache_root() -> Path:
    """``$TOPOMASK_CACHE/synth`` or ``~/.cache/topomask/synth``."""
    env = os.environ.get("TOPOMASK_CACHE")
    return (Path(env) if env else Path.home() / ".cache" / "topomask") / "synth"


def log_uuid(cfg_hash: str, city: int, index: int) -> str:
    """Deterministic AV2-style log id (a UUID string)."""
    digest = hashlib.sha256(f"topomask-synth:{cfg_hash}:{city}:{index}".encode()).digest()[:16]
    return str(uuid.UUID(bytes=digest, version=4))


def _pose_times(cfg: WorldConfig) -> tuple[np.ndarray, int]:
    """Pose times (s, from the log start) at ``POSE_RATE_HZ`` and the pose-row step between keyframes."""
    step = max(1, round(cfg.keyframe_interval_s * POSE_RATE_HZ))
    n_pose = (cfg.keyframes_per_log - 1) * step + 1
    return np.arange(n_pose) * (cfg.keyframe_interval_s / step), step


def _trajectory(cfg: WorldConfig, city: City, lanes: list[int], visit: Visit) -> Trajectory:
    """The ego drive along ``lanes`` under ``visit`` (the same in planning and in generation)."""
    times, _ = _pose_times(cfg)
    v_target = city.style.speed_mps * visit.speed_factor
    return drive(route_path(city.graph, lanes), city.terrain, v_target,
                 0.0 if visit.starts_stopped else v_target, times)


def plan_logs(cfg: WorldConfig, city: City) -> list[LogPlan]:
    """Routes and visits of every drive in ``city`` (sequential: revisits look at earlier drives).

    A share ``zone_log_fraction`` of drives stays inside the val or test zone; every other drive
    is re-planned until it does not lie entirely inside a zone, so the held-out share is the
    configured one rather than whatever random drives happen to produce. A drive never repeats an
    earlier drive's lane sequence: a revisit starts at an earlier drive's start lane and leaves it
    another way (re-planned otherwise).
    """
    rng = np.random.default_rng([cfg.seed, STREAM_PLAN, city.index])
    h = config_hash(cfg)
    n = cfg.logs_per_city
    n_zone = round(cfg.zone_log_fraction * n)
    intents = ["val"] * ((n_zone + 1) // 2) + ["test"] * (n_zone // 2)
    intents = intents + ["any"] * (n - len(intents))
    intents = [intents[i] for i in rng.permutation(n)]
    duration = (cfg.keyframes_per_log - 1) * cfg.keyframe_interval_s
    starts: dict[str, list[int]] = {"val": [], "test": [], "any": []}
    planned: set[tuple[int, ...]] = set()
    plans = []
    for i, intent in enumerate(intents):
        visit = sample_visit(rng)
        need = city.style.speed_mps * visit.speed_factor * duration + 40.0
        polygon = city.zones.get(intent)
        lanes = None
        for attempt in range(60):
            if starts[intent] and attempt < 10 and rng.uniform() < cfg.revisit_probability:
                places = sorted(set(starts[intent]))  # each earlier place equally likely (no rich-get-richer)
                start = places[int(rng.integers(len(places)))]
            else:
                start = int(city.graph.street_ids[int(rng.integers(len(city.graph.street_ids)))])
            lanes = plan_route(city.graph, rng, start, need, polygon if attempt < 50 else None)
            if lanes is not None and tuple(lanes) in planned and attempt < 50:
                lanes = None  # a revisit takes another way from the shared start
            if lanes is not None and intent == "any" and attempt < 50:
                xy = _trajectory(cfg, city, lanes, visit).translation[:, :2]
                if any(point_in_polygon(xy, zone).all() for zone in city.zones.values()):
                    lanes = None
            if lanes is not None:
                if attempt >= 50:
                    intent = "any"
                break
        if lanes is None:
            raise RuntimeError(f"city {city.code}: could not plan drive {i}")
        starts[intent].append(lanes[0])
        planned.add(tuple(lanes))
        t0 = BASE_TIMESTAMP_NS + city.index * 10**13 + i * 10**11 + int(rng.integers(0, 10**9))
        plans.append(LogPlan(city.index, i, log_uuid(h, city.index, i), tuple(lanes), intent, visit, t0,
                             int(rng.integers(10000, 99999))))
    return plans


_CITIES: dict[tuple[str, int], City] = {}
_CFG: WorldConfig | None = None


def _city(cfg: WorldConfig, index: int) -> City:
    """City ``index`` (built once per process); other cities drop their textures to bound memory."""
    key = (config_hash(cfg), index)
    if key not in _CITIES:
        _CITIES[key] = build_city(cfg, index)
    for other, c in _CITIES.items():
        if other != key:
            c._texture = None
    return _CITIES[key]


def _init_worker(cfg: WorldConfig) -> None:
    global _CFG
    _CFG = cfg


def city_traffic_elements(cfg: WorldConfig, city: City) -> list[TrafficElement]:
    """The city's traffic lights and signs (`traffic.py`), from their own stream; only with ``traffic_elements``."""
    rng = np.random.default_rng([cfg.seed, STREAM_TRAFFIC, city.index])
    return place_traffic_elements(city.cmap, city.terrain, city.index, rng, cfg.camera.scale)


def generate_log(cfg: WorldConfig, city: City, plan: LogPlan, logs_dir: Path) -> dict[str, Any]:
    """Render and write one drive; returns its world.json metadata.

    With ``cfg.traffic_elements`` the city's lights and signs are rendered too (lamps lit by each keyframe's
    colour state) and the visible ones are written per keyframe to the log's side file (`traffic_boxes.py`).
    """
    rng = np.random.default_rng([cfg.seed, STREAM_LOG, plan.city, plan.index])
    log_dir = logs_dir / plan.log_id
    times, step = _pose_times(cfg)
    traj = _trajectory(cfg, city, list(plan.lanes), plan.visit)
    v_target = city.style.speed_mps * plan.visit.speed_factor
    pose_ts = plan.t0_ns + np.round(times * 1e9).astype(np.int64)
    kf = np.arange(0, len(times), step)
    kf_ts = pose_ts[kf]
    av2_writer.write_poses(log_dir, pose_ts, traj.rotation, traj.translation)
    cams = make_rig(cfg.camera.scale, rng)
    lc = cfg.lidar
    lidar = make_lidar(lc.beams, lc.azimuth_steps, lc.max_range_m, lc.min_elevation_deg, lc.max_elevation_deg)
    av2_writer.write_calibration(log_dir, cams, lidar)
    route_xy = traj.translation[:, :2]
    ids = av2_writer.crop_ids(city.cmap, city.graph.centres, route_xy[::5], cfg.map_crop_radius_m)
    av2_writer.write_map(log_dir, plan.log_id, city.code, plan.map_number, city.cmap, ids)
    av2_writer.write_ground_height(log_dir, plan.log_id, city.code, city.terrain, route_xy, cfg.ground_height_margin_m)
    vehicles = traffic(city.graph, city.terrain, rng, route_xy[kf], times[kf], plan.visit.traffic, v_target)
    elements = city_traffic_elements(cfg, city) if cfg.traffic_elements else []
    front = next(c for c in cams if c.name == FRONT_CAMERA)
    te_frames: dict[int, list[dict[str, Any]]] = {}
    for k, (pi, ts) in enumerate(zip(kf, kf_ts)):
        objects = np.concatenate([city.scenery, vehicles[k]])
        if cfg.traffic_elements:
            objects = np.concatenate([objects, traffic_objects(elements, int(ts))])
            depth = render_depth(city, front, traj.rotation[pi], traj.translation[pi], objects, plan.visit)
            te_frames[int(ts)] = frame_elements(elements, int(ts), front, traj.rotation[pi], traj.translation[pi],
                                                depth)
        images = render_images(city, cams, traj.rotation[pi], traj.translation[pi], objects, plan.visit, rng)
        for name, img in images.items():
            av2_writer.write_image(log_dir, name, int(ts), img, cfg.camera.jpeg_quality)
        sweep = render_lidar(city, lidar, traj.rotation[pi], traj.translation[pi], objects, rng)
        av2_writer.write_lidar(log_dir, int(ts), sweep)
    if cfg.traffic_elements:
        write_side_file(log_dir, elements, front, te_frames)
    return {
        "city": city.code,
        "city_index": city.index,
        "log_index": plan.index,
        "zone_intent": plan.zone_intent,
        "visit": plan.visit.to_dict(),
        "start_lane": plan.lanes[0],
        "route_length_m": float(arc_length(route_xy)[-1]),
        "mean_speed_mps": float(np.mean(traj.speed)),
        "keyframe_timestamps_ns": [int(t) for t in kf_ts],
        "traffic_vehicles": int(len(vehicles[0]) // 2),
    }


def _work(args: tuple[LogPlan, str]) -> tuple[str, dict[str, Any]]:
    plan, logs_dir = args
    assert _CFG is not None
    return plan.log_id, generate_log(_CFG, _city(_CFG, plan.city), plan, Path(logs_dir))


def world_root(cfg: WorldConfig, out: str | os.PathLike[str] | None = None) -> Path:
    """Where ``cfg``'s world lives: ``out`` if given, else ``<cache>/<config hash>``."""
    return Path(out) if out is not None else default_cache_root() / config_hash(cfg)


def is_complete(root: Path, cfg: WorldConfig) -> bool:
    """Whether ``root`` holds a finished world of exactly ``cfg``."""
    marker = root / "COMPLETE"
    return marker.is_file() and marker.read_text().strip() == config_hash(cfg)


def _check_writable(root: Path) -> None:
    parent = root.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        probe = parent / f".topomask-write-probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ValueError(
            f"synthetic world: output/cache directory {parent} is not writable ({exc.strerror}); "
            "valid: a writable directory (set --out DIR or TOPOMASK_CACHE)"
        ) from exc


def generate_world(cfg: WorldConfig, out: str | os.PathLike[str] | None = None, progress: bool = True) -> Path:
    """Generate (or reuse) the world of ``cfg``; returns its root directory."""
    root = world_root(cfg, out)
    if is_complete(root, cfg):
        return root
    if root.exists() and any(root.iterdir()):
        raise ValueError(
            f"synthetic world: output directory {root} exists and holds something other than this config's "
            f"finished world (config hash {config_hash(cfg)}); valid: a new or empty directory"
        )
    _check_writable(root)
    tmp = root.parent / f"{root.name}.partial-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    logs_dir = tmp / "logs"
    logs_dir.mkdir(parents=True)
    _init_worker(cfg)
    cities = [_city(cfg, i) for i in cfg.city_indices]
    plans = [p for c in cities for p in plan_logs(cfg, c)]
    tasks = [(p, str(logs_dir)) for p in plans]
    meta: dict[str, Any] = {}
    bar = tqdm(total=len(tasks), desc="synthetic logs", unit="log", disable=not progress)
    try:
        if cfg.workers > 1:
            methods = mp.get_all_start_methods()
            ctx = mp.get_context("fork" if "fork" in methods else "spawn")
            with ctx.Pool(cfg.workers, initializer=_init_worker, initargs=(cfg,)) as pool:
                for log_id, m in pool.imap_unordered(_work, tasks):
                    meta[log_id] = m
                    bar.update()
        else:
            for t in tasks:
                log_id, m = _work(t)
                meta[log_id] = m
                bar.update()
    finally:
        bar.close()
    doc = world_description(cfg, cities, {p.log_id: meta[p.log_id] for p in plans})
    write_json_atomic(tmp / "world.json", doc)
    write_bytes_atomic(tmp / "COMPLETE", (config_hash(cfg) + "\n").encode())
    if is_complete(root, cfg):  # another process finished the same world meanwhile
        shutil.rmtree(tmp)
        return root
    if root.exists():
        root.rmdir()
    os.replace(tmp, root)
    return root


def world_description(cfg: WorldConfig, cities: list[City], logs: dict[str, Any]) -> dict[str, Any]:
    """The ``world.json`` document."""
    groups: list[list[str]] = [[], [], []]
    for c in cities:
        groups[city_group(c.index, len(cities), cfg.first_city)].append(c.code)
    folds = {
        name: {"train": [x for g in tr for x in groups[g]], "val": [x for g in va for x in groups[g]]}
        for name, (tr, va) in FAR_FOLDS.items()
    }
    return {
        "format": "topomask-synth-world",
        "generator_version": GENERATOR_VERSION,
        "preset": cfg.preset,
        "seed": cfg.seed,
        "config_hash": config_hash(cfg),
        "config": cfg.to_dict(),
        "city_groups": {"PIT_like": groups[0], "MIA_like": groups[1], "REST_like": groups[2]},
        "far_folds": folds,
        "zones": {c.code: {k: [v.round(2).tolist()] for k, v in c.zones.items()} for c in cities},
        "cities": {c.code: c.describe(len(cities), cfg.first_city) for c in cities},
        "logs": logs,
    }
