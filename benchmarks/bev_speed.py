"""Lift-Splat voxel pooling: BEVPoolv2-style cached tables vs the naive dense scatter, side by side.

Per sample (batch 1, 7 ring cameras), at the ``tiny`` and ``paper`` encoder sizes, it times

* ``naive``: LSS's recipe (:func:`topomask.model.bev.naive_voxel_pool`): geometry per call, the frustum
  feature tensor ``(N, D, h, w, C)`` materialised, ``index_put_(accumulate=True)`` into the dense grid;
* ``csr`` / ``index_add``: :func:`topomask.model.bev.voxel_pool` with the rig's cached table (the steady state:
  every frame of a log after the first);
* ``csr+build``: table built on every call (a cache miss: first frame of a rig, or per-frame augmentation),

forward only and forward + backward (wall clock, and process CPU time of forward + backward, which other
processes on a shared machine disturb less; each the minimum over ``--repeats`` runs after a warm-up), and
prints the speed-up over ``naive`` and the peak memory of one forward + backward (CPU: growth of the
process's max RSS, each method in a fresh subprocess; CUDA: ``torch.cuda.max_memory_allocated``).
The rig is the real AV2 calibration of log 7fab2350 when av2-api's real test logs are present
(``docs/reference/data-formats.md``, "Real test data"), else a generic 7-camera ring.

Usage::

    .venv/bin/python benchmarks/bev_speed.py                      # CPU, both sizes
    .venv/bin/python benchmarks/bev_speed.py --device cuda --amp  # GPU, bf16 lift outputs (pooled in float32)
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

from topomask.model.bev import IMAGE_PREPROCESS, PRESETS, RING_CAMERAS, ImagePreprocess, rig_from_calibration
from topomask.model.bev.geometry import covering_depth_max, depth_bin_centres
from topomask.model.bev.voxel_pool import build_pooling_table, naive_voxel_pool, voxel_pool

REPO = Path(__file__).resolve().parents[1]
AV2_LOG = (REPO / ".." / "shared" / "data" / "av2-api-testdata" / "tests" / "unit" / "test_data" / "sensor" / "val"
           / "7fab2350-7eaf-3b7e-a39d-6937a4c1bede")
METHODS = ("naive", "csr", "index_add", "csr+build")
DEFAULT_REPEATS = {"tiny": 30, "paper": 5}
#: network-input preprocessing from full-resolution AV2 calibration for each size
PREPROCESS_FROM_AV2 = {"paper": IMAGE_PREPROCESS["paper"], "tiny": ImagePreprocess.paper_scaled(1.0, 1 / 16)}


def generic_rig(pre: ImagePreprocess) -> tuple[np.ndarray, np.ndarray]:
    """7 cameras at AV2-like headings, f = 0.85 x image width."""
    yaws = np.radians([0, 45, -45, 150, -150, 100, -100])
    axes = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    K, E = [], []
    for yaw in yaws:
        c, s = math.cos(yaw), math.sin(yaw)
        m = np.eye(4)
        m[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ axes
        m[:3, 3] = (1.3, 0.0, 1.4)
        E.append(m)
        f = 0.85 * pre.out_width
        K.append(np.array([[f, 0, pre.out_width / 2], [0, f, pre.out_height / 2], [0, 0, 1]]))
    return np.stack(K), np.stack(E)


def load_rig(size: str) -> tuple[torch.Tensor, torch.Tensor, str]:
    pre = PREPROCESS_FROM_AV2[size]
    if AV2_LOG.is_dir():
        from topomask.av2 import read_calibration

        rig = rig_from_calibration(read_calibration(AV2_LOG), RING_CAMERAS, pre, AV2_LOG.name)
        K, E, source = rig.intrinsics, rig.cam_to_ego, f"AV2 log {AV2_LOG.name}"
    else:
        (K, E), source = generic_rig(pre), "generic 7-camera ring"
    return torch.tensor(K, dtype=torch.float32), torch.tensor(E, dtype=torch.float32), source


def problem(size: str, device: torch.device):
    """Random lift outputs of one sample at ``size`` and its rig."""
    preset, pre = PRESETS[size], PREPROCESS_FROM_AV2[size]
    grid = preset["grid"]
    depths = depth_bin_centres(preset["depth_min"], covering_depth_max(grid, preset["depth_min"],
                                                                       preset["depth_step"]), preset["depth_step"])
    image_hw = (pre.out_height, pre.out_width)
    stride = preset["lift_stride"]
    feature_hw = (image_hw[0] // stride, image_hw[1] // stride)
    K, E, source = load_rig(size)
    n, d, c = len(RING_CAMERAS), len(depths), preset["camera_channels"]
    gen = torch.Generator().manual_seed(0)
    depth = torch.randn(1, n, d, *feature_hw, generator=gen).softmax(2).to(device)
    feat = torch.randn(1, n, c, *feature_hw, generator=gen).to(device)
    return dict(grid=grid, depths=depths.to(device), image_hw=image_hw, feature_hw=feature_hw,
                K=K.to(device), E=E.to(device), depth=depth, feat=feat, source=source)


def runner(method: str, p: dict, amp: bool):
    """A closure running ``method`` once on ``(depth, feat)``, returning the pooled tensor. Cached methods get
    their table here, before any measurement."""
    grid, depths, image_hw, feature_hw, K, E = (p[k] for k in ("grid", "depths", "image_hw", "feature_hw", "K", "E"))
    cached = build_pooling_table(K, E, image_hw, feature_hw, depths, grid) if method in ("csr", "index_add") else None
    dtype = torch.bfloat16 if amp else torch.float32

    def flat(depth, feat):
        return depth[0].permute(0, 2, 3, 1).reshape(-1), feat[0].permute(0, 2, 3, 1).reshape(-1, feat.shape[2])

    def run(depth, feat):
        depth, feat = depth.to(dtype), feat.to(dtype)
        if method == "naive":
            return naive_voxel_pool(depth, feat, K[None], E[None], image_hw, depths, grid)
        table = build_pooling_table(K, E, image_hw, feature_hw, depths, grid) if method == "csr+build" else cached
        return voxel_pool(*flat(depth, feat), table, "index_add" if method == "index_add" else "csr")

    return run


def sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def time_method(method: str, p: dict, device: torch.device, amp: bool, repeats: int) -> dict:
    run = runner(method, p, amp)
    table = build_pooling_table(p["K"], p["E"], p["image_hw"], p["feature_hw"], p["depths"], p["grid"])
    times: dict[str, list[float]] = {"forward": [], "forward_backward": [], "cpu_forward_backward": []}
    for _ in range(repeats + 1):  # first round is warm-up
        depth = p["depth"].clone().requires_grad_(True)
        feat = p["feat"].clone().requires_grad_(True)
        sync(device)
        start = time.perf_counter()
        with torch.no_grad():
            run(depth, feat)
        sync(device)
        mid, cpu_mid = time.perf_counter(), time.process_time()
        run(depth, feat).float().sum().backward()
        sync(device)
        end, cpu_end = time.perf_counter(), time.process_time()
        times["forward"].append(mid - start)
        times["forward_backward"].append(end - mid)
        times["cpu_forward_backward"].append(cpu_end - cpu_mid)
    result = {k: min(v[1:]) for k, v in times.items()}
    result.update(samples=table.num_samples, table_mb=table.nbytes() / 2**20)
    return result


def peak_memory(method: str, p: dict, device: torch.device, amp: bool) -> float:
    """MiB of extra peak memory for one forward + backward (call in a fresh process on CPU)."""
    run = runner(method, p, amp)
    depth = p["depth"].clone().requires_grad_(True)
    feat = p["feat"].clone().requires_grad_(True)
    if device.type == "cuda":
        torch.cuda.synchronize()
        torch.cuda.reset_peak_memory_stats()
        base = torch.cuda.memory_allocated()
        run(depth, feat).float().sum().backward()
        torch.cuda.synchronize()
        return (torch.cuda.max_memory_allocated() - base) / 2**20
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    run(depth, feat).float().sum().backward()
    return (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base) / 1024


def worker(args: argparse.Namespace) -> None:
    device = torch.device(args.device)
    p = problem(args.size, device)
    if args.measure == "memory":
        print(json.dumps({"peak_mb": peak_memory(args.method, p, device, args.amp)}))
    else:
        print(json.dumps(time_method(args.method, p, device, args.amp, args.repeats)))


def spawn(size: str, method: str, measure: str, args: argparse.Namespace) -> dict:
    repeats = args.repeats or DEFAULT_REPEATS[size]
    cmd = [sys.executable, __file__, "--worker", "--size", size, "--method", method, "--measure", measure,
           "--device", args.device, "--repeats", str(repeats), "--threads", str(args.threads)]
    if args.amp:
        cmd.append("--amp")
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", nargs="+", default=["tiny", "paper"], choices=sorted(PRESETS))
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--amp", action="store_true", help="bf16 lift outputs (pooling runs in float32)")
    parser.add_argument("--repeats", type=int, default=None,
                        help=f"timed runs per method (default {DEFAULT_REPEATS}: many for the millisecond-scale tiny "
                             "size so that one falls in a quiet moment of a shared machine)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--size", help=argparse.SUPPRESS)
    parser.add_argument("--method", help=argparse.SUPPRESS)
    parser.add_argument("--measure", help=argparse.SUPPRESS)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if args.worker:
        worker(args)
        return
    device_name = torch.cuda.get_device_name() if args.device.startswith("cuda") else f"CPU, {args.threads} threads"
    print(f"# bev_speed: lift+splat voxel pooling per sample (batch 1, 7 cameras) on {device_name}"
          f"{', bf16 autocast inputs' if args.amp else ''}")
    for size in args.sizes:
        p = problem(size, torch.device("cpu"))
        d, h, w = len(p["depths"]), *p["feature_hw"]
        grid = p["grid"]
        print(f"\n## {size} (best of {args.repeats or DEFAULT_REPEATS[size]}): grid {grid.height}x{grid.width}x"
              f"{grid.z_bins}, images {p['image_hw'][1]}x"
              f"{p['image_hw'][0]}, lift {h}x{w} x D={d}, C={p['feat'].shape[2]}; rig: {p['source']}")
        print(f"{'method':<11} {'fwd ms':>9} {'fwd+bwd ms':>11} {'x fwd':>7} {'x fwd+bwd':>10} "
              f"{'cpu fwd+bwd ms':>15} {'x cpu':>6} {'peak MiB':>9}")
        rows = {m: {**spawn(size, m, "time", args), **spawn(size, m, "memory", args)} for m in METHODS}
        base = rows["naive"]
        for method, r in rows.items():
            print(f"{method:<11} {1e3 * r['forward']:>9.1f} {1e3 * r['forward_backward']:>11.1f} "
                  f"{base['forward'] / r['forward']:>7.1f} {base['forward_backward'] / r['forward_backward']:>10.1f} "
                  f"{1e3 * r['cpu_forward_backward']:>15.1f} "
                  f"{base['cpu_forward_backward'] / r['cpu_forward_backward']:>6.1f} {r['peak_mb']:>9.0f}")
        print(f"(table: {base['samples']} in-grid lift samples, {base['table_mb']:.1f} MiB cached per rig)")


if __name__ == "__main__":
    main()
