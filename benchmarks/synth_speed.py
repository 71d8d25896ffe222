"""Synthetic-world speed: keyframes per second at the default resolution, and (``--world``) the
time and disk size of generating the whole default world.

    .venv/bin/python benchmarks/synth_speed.py [--keyframes 32] [--world] [--workers 2]

A keyframe is seven ring-camera images (rendered + JPEG-encoded) and one LiDAR sweep (cast +
feather), i.e. what the generator writes per 2 Hz frame. Timed in one process on one city after
the city's texture is built and numba has compiled (both are reported separately).
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np


def bench_keyframes(n: int) -> None:
    from topomask.synth import make_config
    from topomask.synth.world import _city, generate_log, plan_logs

    cfg = make_config("default", keyframes_per_log=n, logs_per_city=1)
    t0 = time.perf_counter()
    city = _city(cfg, 0)
    plan = plan_logs(cfg, city)[0]
    t1 = time.perf_counter()
    _ = city.texture, city.scenery
    t2 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        warm = make_config("default", keyframes_per_log=2, logs_per_city=1)
        generate_log(warm, _city(warm, 0), plan_logs(warm, _city(warm, 0))[0], Path(tmp))  # numba compile / cache load
        t3 = time.perf_counter()
        c0 = time.process_time()
        generate_log(cfg, city, plan, Path(tmp) / "timed")
        cpu = time.process_time() - c0
        wall = time.perf_counter() - t3
        size = sum(p.stat().st_size for p in (Path(tmp) / "timed").rglob("*") if p.is_file())
    cams = cfg.camera.scale
    print(f"default resolution: ring_front_center {round(1550 * cams)}x{round(2048 * cams)}, "
          f"others {round(2048 * cams)}x{round(1550 * cams)}; LiDAR {cfg.lidar.beams} beams x "
          f"{cfg.lidar.azimuth_steps} azimuths")
    print(f"city build {t1 - t0:.2f} s, texture + scenery {t2 - t1:.2f} s, warm-up {t3 - t2:.2f} s")
    print(f"{n} keyframes in {wall:.2f} s wall / {cpu:.2f} s CPU: {n / wall:.2f} keyframes/s per process "
          f"({n / cpu:.2f} per CPU-second); {size / n / 1e3:.0f} kB per keyframe on disk")


def _cpu_seconds() -> float:
    """User + system CPU seconds of this process and its finished children (the pool workers)."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def bench_world(workers: int) -> None:
    from topomask.synth import generate_world, make_config

    cfg = make_config("default", workers=workers)
    tmp = Path(tempfile.mkdtemp())
    try:
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        c0 = _cpu_seconds()
        root = generate_world(cfg, tmp / "world")
        wall = time.perf_counter() - t0
        cpu = _cpu_seconds() - c0
        files = [p for p in root.rglob("*") if p.is_file()]
        size = sum(p.stat().st_size for p in files)
        n_kf = cfg.n_cities * cfg.logs_per_city * cfg.keyframes_per_log
        print(f"default world: {cfg.n_cities} cities x {cfg.logs_per_city} logs x {cfg.keyframes_per_log} keyframes "
              f"= {n_kf} keyframes; {wall:.1f} s wall with {workers} workers ({n_kf / wall:.1f} keyframes/s); "
              f"{size / 1e6:.0f} MB in {len(files)} files")
        print(f"CPU time {cpu:.0f} s (user + system, parent + workers) = {cpu / workers:.0f} s per core; load average "
              f"{load:.1f} -> {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores during the run")
    finally:
        shutil.rmtree(tmp)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--keyframes", type=int, default=32)
    ap.add_argument("--world", action="store_true")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    np.seterr(all="ignore")
    bench_keyframes(args.keyframes)
    if args.world:
        bench_world(args.workers)
