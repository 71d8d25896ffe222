"""Synthetic-world speed: keyframes per second at the default resolution, the ground ray caster
against a fixed-step ray-marching baseline (same rays, ratio printed), (``--world``) the time
and disk size of generating the whole default world, and (``--reuse``) how long ``generate_world``
takes to return a finished tiny world from the cache and to reject an unwritable cache folder (the
timings ``tests/synth/test_synth_world.py`` used to assert; the tests now check that no city is built
instead).

    .venv/bin/python benchmarks/synth_speed.py [--keyframes 32] [--world] [--workers 2] [--reuse]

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

import numba
import numpy as np

from topomask.synth.raycast import trace_ground
from topomask.synth.terrain import terrain_height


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


@numba.njit(cache=True)
def _march_fixed(waves, base, ox, oy, oz, dx, dy, dz, tmax, step):  # type: ignore[no-untyped-def]
    """Baseline: march in fixed ``step`` m steps until below ground, then bisect 20 times."""
    t = 0.0
    while t < tmax:
        t1 = t + step
        if oz + t1 * dz < terrain_height(waves, base, ox + t1 * dx, oy + t1 * dy):
            lo, hi = t, t1
            for _ in range(20):
                mid = 0.5 * (lo + hi)
                if oz + mid * dz < terrain_height(waves, base, ox + mid * dx, oy + mid * dy):
                    hi = mid
                else:
                    lo = mid
            return 0.5 * (lo + hi)
        t = t1
    return -1.0


@numba.njit(cache=True)
def _trace_rays(rays, waves, base, lip, hgrid, hmeta, tmax, baseline, step):  # type: ignore[no-untyped-def]
    out = np.empty(rays.shape[0])
    for i in range(rays.shape[0]):
        o0, o1, o2, d0, d1, d2 = rays[i, 0], rays[i, 1], rays[i, 2], rays[i, 3], rays[i, 4], rays[i, 5]
        if baseline:
            out[i] = _march_fixed(waves, base, o0, o1, o2, d0, d1, d2, tmax, step)
        else:
            out[i] = trace_ground(waves, base, lip, hgrid, hmeta, o0, o1, o2, d0, d1, d2, tmax)
    return out


def bench_tracing() -> None:
    """Ground hits of every camera pixel of one keyframe in the hilliest city: ours vs fixed 0.25 m steps."""
    from topomask.synth import make_config
    from topomask.synth.routes import drive, route_path
    from topomask.synth.sensors import make_rig
    from topomask.synth.world import _city, plan_logs

    cfg = make_config("default")
    city = max((_city(cfg, i) for i in range(cfg.n_cities)), key=lambda c: c.style.max_grade)
    plan = plan_logs(cfg, city)[0]
    traj = drive(route_path(city.graph, list(plan.lanes)), city.terrain, 8.0, 8.0, np.arange(4) * 0.5)
    rays = []
    for cam in make_rig(cfg.camera.scale, np.random.default_rng(0)):
        R, o = traj.rotation[1] @ cam.R, traj.rotation[1] @ cam.t + traj.translation[1]
        v, u = np.mgrid[0 : cam.height, 0 : cam.width]
        d = np.stack([(u + 0.5 - cam.cx) / cam.fx, (v + 0.5 - cam.cy) / cam.fy, np.ones(u.shape)], -1).reshape(-1, 3)
        d = d / np.linalg.norm(d, axis=1, keepdims=True) @ R.T
        rays.append(np.concatenate([np.broadcast_to(o, d.shape), d], axis=1))
    rays = np.ascontiguousarray(np.concatenate(rays))
    t = city.terrain
    hgrid, hmeta = city.height_grid
    args = (t.waves, t.base_m, t.lipschitz, hgrid, hmeta, 250.0)
    timings = {}
    for name, baseline in (("fixed 0.25 m steps + bisection (baseline)", True), ("sphere tracing (ours)", False)):
        _trace_rays(rays[:10], *args, baseline, 0.25)
        t0 = time.perf_counter()
        hits = _trace_rays(rays, *args, baseline, 0.25)
        timings[name] = (time.perf_counter() - t0, hits)
    (nb, (tb, hb)), (no, (to, ho)) = timings.items()
    both = (hb > 0) & (ho > 0)
    p = rays[both, :3] + ho[both, None] * rays[both, 3:]
    resid = np.abs(p[:, 2] - t.height(p[:, 0], p[:, 1]))
    print(f"ground ray casting, {len(rays)} camera rays of one keyframe ({city.code}, max grade "
          f"{100 * city.style.max_grade:.0f} %): {nb} {1e3 * tb:.1f} ms, {no} {1e3 * to:.1f} ms, "
          f"speed-up x{tb / to:.1f}")
    print(f"  {both.sum()} rays hit in both: |t_ours - t_baseline| median {np.median(np.abs(hb - ho)[both]):.4f} m, "
          f"p99 {np.percentile(np.abs(hb - ho)[both], 99):.4f} m (grazing rays); our hit points lie "
          f"{1e3 * resid.max():.1f} mm at most from the analytic terrain; hit/miss differ on "
          f"{int(np.sum((hb > 0) != (ho > 0)))} grazing rays")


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


def bench_reuse(repeats: int = 20) -> None:
    """Median wall time of ``generate_world`` on a finished tiny world (cache hit) and on a cache folder below
    a plain file (rejected before any city is built), ``repeats`` calls each."""
    from topomask.synth import generate_world, make_config

    cfg = make_config("tiny", workers=1)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        root = generate_world(cfg, Path(tmp) / "world", progress=False)
        built = time.perf_counter() - t0
        hits = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            generate_world(cfg, root, progress=False)
            hits.append(time.perf_counter() - t0)
        blocker = Path(tmp) / "a-file"
        blocker.write_text("x")
        rejects = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            try:
                generate_world(cfg, blocker / "world", progress=False)
            except ValueError:
                rejects.append(time.perf_counter() - t0)
            else:
                raise SystemExit(f"generate_world accepted the unwritable cache {blocker / 'world'}")
    print(f"tiny world: built in {built:.1f} s; cache hit median {1e3 * np.median(hits):.2f} ms, unwritable cache "
          f"rejected in median {1e3 * np.median(rejects):.2f} ms ({repeats} calls each)")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--keyframes", type=int, default=32)
    ap.add_argument("--world", action="store_true")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--reuse", action="store_true", help="only time the cache hit and the unwritable-cache error")
    args = ap.parse_args()
    np.seterr(all="ignore")
    if args.reuse:
        bench_reuse()
    else:
        bench_keyframes(args.keyframes)
        bench_tracing()
        if args.world:
            bench_world(args.workers)
