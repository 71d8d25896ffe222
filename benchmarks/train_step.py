"""Time per optimisation step and peak memory of TopoMaskV3 training, MA versus BDA side by side.

Each (preset, attention) cell runs in a fresh child process (so peak memory is that cell's own),
builds the full model (BEV encoder + decoder + criterion) from the ``conf/`` files, and times
``steps`` AdamW steps (forward, loss, backward, clip 35, step) after ``warmup`` untimed ones on a
fixed random batch: seven ring cameras with random images of ``--image-hw`` and real raster targets
of ``--lanes`` synthetic lanes. It prints s/step, it/s, peak memory (CPU: process max RSS; CUDA:
``torch.cuda.max_memory_allocated``) and the BDA / MA ratios.

Examples::

    python benchmarks/train_step.py                                   # tiny + paper, CPU, batch 2 / 1
    python benchmarks/train_step.py --presets paper --device cuda --precision bf16 --batch 8 \\
        --image-hw 736 1024                                           # the paper's setting on a GPU
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import resource
import time

import numpy as np
import torch
from omegaconf import OmegaConf

from topomask.harness.resolvers import CONF_DIR
from topomask.lit.factory import module_from_config
from topomask.lit.optim import build_optimizer
from topomask.model.bev.presets import PRESETS, RING_CAMERAS
from topomask.model.targets import LaneTargets
from topomask.raster import build_targets

YAWS_DEG = (0, 45, -45, 135, -135, 90, -90)


def rig(batch: int, image_hw: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """Seven outward-looking cameras 1.6 m up; intrinsics for a 90-degree horizontal field of view."""
    h, w = image_hw
    K = torch.tensor([[w / 2, 0.0, w / 2], [0.0, w / 2, h / 2], [0.0, 0.0, 1.0]])
    poses = []
    for yaw in np.radians(YAWS_DEG):
        pose = np.eye(4)
        pose[:3, :3] = np.stack([[np.sin(yaw), -np.cos(yaw), 0.0], [0.0, 0.0, -1.0],
                                 [np.cos(yaw), np.sin(yaw), 0.0]], axis=1)
        pose[:3, 3] = [1.0, 0.0, 1.6]
        poses.append(pose)
    cam_to_ego = torch.as_tensor(np.stack(poses), dtype=torch.float32)
    return K.expand(batch, 7, 3, 3).clone(), cam_to_ego.expand(batch, -1, -1, -1).clone()


def lanes(count: int, grid) -> LaneTargets:
    """``count`` parallel lanes with successors, spread across the grid's y extent."""
    lines, n = [], count // 2
    for i in range(n):
        y = grid.y_min + (i + 0.5) * (grid.y_max - grid.y_min) / n
        xs = np.linspace(grid.x_min + 1, 0.0, 20)
        lines.append(np.stack([xs, np.full_like(xs, y), np.zeros_like(xs)], 1))
        xs = np.linspace(0.0, grid.x_max - 1, 20)
        lines.append(np.stack([xs, np.full_like(xs, y) + 0.05 * xs, np.zeros_like(xs)], 1))
    topology = np.zeros((len(lines), len(lines)), dtype=np.float32)
    for i in range(n):
        topology[2 * i, 2 * i + 1] = 1
    return LaneTargets.from_frame_targets(build_targets(lines, grid), topology)


def config(preset: str, attention: str) -> dict:
    load = lambda group, name: OmegaConf.to_container(OmegaConf.load(CONF_DIR / group / f"{name}.yaml"))  # noqa: E731
    return {"model": load("model", preset), "attention": load("attention", attention),
            "matcher": load("matcher", "ml1m"), "heads": load("heads", "default"), "bev": {"preset": preset},
            "sensor": {"use_lidar": False}}


def run_cell(preset: str, attention: str, args: argparse.Namespace, queue: mp.Queue) -> None:
    torch.manual_seed(0)
    if args.threads:
        torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    module = module_from_config(config(preset, attention)).to(device)
    grid = module.bev_encoder.grid
    batch_size = args.batch or (2 if preset == "tiny" else 1)
    intrinsics, cam_to_ego = rig(batch_size, tuple(args.image_hw))
    batch = {"images": torch.rand(batch_size, len(RING_CAMERAS), 3, *args.image_hw, device=device),
             "intrinsics": intrinsics.to(device), "cam_to_ego": cam_to_ego.to(device), "lidar": None,
             "targets": [lanes(args.lanes, grid).to(device) for _ in range(batch_size)]}
    optimizer = build_optimizer(module.bev_encoder, module.decoder, module.optim)
    dtype = {"fp32": None, "bf16": torch.bfloat16, "fp16": torch.float16}[args.precision]

    def step() -> None:
        with torch.autocast(device.type, dtype=dtype or torch.float32, enabled=dtype is not None):
            _, losses = module.compute_losses(batch)
        optimizer.zero_grad(set_to_none=True)
        losses["loss"].backward()
        torch.nn.utils.clip_grad_norm_(module.parameters(), 35.0)
        optimizer.step()

    def sync() -> None:
        if device.type == "cuda":
            torch.cuda.synchronize()

    for _ in range(args.warmup):
        step()
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats()
    sync()
    start = time.perf_counter()
    for _ in range(args.steps):
        step()
    sync()
    seconds = (time.perf_counter() - start) / args.steps
    if device.type == "cuda":
        peak = torch.cuda.max_memory_allocated() / 2**30
    else:
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # kB -> GiB (Linux)
    queue.put({"preset": preset, "attention": attention, "batch": batch_size, "s_per_step": seconds,
               "peak_gib": peak, "grid": f"{grid.height}x{grid.width}"})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--presets", nargs="+", default=["tiny", "paper"], choices=sorted(PRESETS))
    parser.add_argument("--attention", nargs="+", default=["ma", "bda"], choices=["ma", "bda"])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--precision", default="fp32", choices=["fp32", "bf16", "fp16"])
    parser.add_argument("--batch", type=int, default=None, help="default: 2 for tiny, 1 for paper")
    parser.add_argument("--image-hw", type=int, nargs=2, default=[96, 128], help="network-input image size")
    parser.add_argument("--lanes", type=int, default=20)
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--warmup", type=int, default=1)
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    args = parser.parse_args()
    ctx = mp.get_context("spawn")
    rows = []
    for preset in args.presets:
        for attention in args.attention:
            queue = ctx.Queue()
            proc = ctx.Process(target=run_cell, args=(preset, attention, args, queue))
            proc.start()
            row = queue.get()
            proc.join()
            rows.append(row)
            print(f"{preset:6s} {attention:4s} batch {row['batch']} grid {row['grid']}: "
                  f"{row['s_per_step']:.3f} s/step ({1 / row['s_per_step']:.2f} it/s), "
                  f"peak {row['peak_gib']:.2f} GiB", flush=True)
    print(f"device {args.device}, precision {args.precision}, images {args.image_hw[0]}x{args.image_hw[1]}, "
          f"{torch.get_num_threads()} torch threads in the parent")
    for preset in args.presets:
        cells = {r["attention"]: r for r in rows if r["preset"] == preset}
        if {"ma", "bda"} <= set(cells):
            ma, bda = cells["ma"], cells["bda"]
            print(f"{preset}: BDA / MA time {bda['s_per_step'] / ma['s_per_step']:.2f}, "
                  f"memory {bda['peak_gib'] / ma['peak_gib']:.2f}")


if __name__ == "__main__":
    main()
