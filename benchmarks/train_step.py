"""Time per optimisation step and peak memory of TopoMaskV3 training, MA versus BDA side by side.

Each (preset, attention) cell runs in a fresh child process (so peak memory is that cell's own),
builds the full model (BEV encoder + decoder + criterion) from the ``conf/`` files, and times
``steps`` AdamW steps (forward, loss, backward, clip 35, step) after ``warmup`` untimed ones on a
fixed random batch: seven ring cameras with random images of ``--image-hw`` and real raster targets
of ``--lanes`` synthetic lanes. It prints s/step, it/s, peak memory (CPU: process max RSS; CUDA:
``torch.cuda.max_memory_allocated``) and the BDA / MA ratios.

``--profile`` instead splits the tiny step (BDA, ml1m, all heads, batch 2, 2 threads) into parts,
forward and backward separately (see :func:`staged_step`), and times the data path on the tiny synthetic
world; it prints Markdown tables. Its columns: ``--baseline REV`` (the code of git revision ``REV``,
exported with ``git archive`` and imported in the child), the working tree, and the working tree with the
``--set`` overrides, each at every ``--precision``. A child that crashes is reported with its traceback
and the script exits non-zero.

Examples::

    python benchmarks/train_step.py                                   # tiny + paper, CPU, batch 2 / 1
    python benchmarks/train_step.py --presets paper --device cuda --precision bf16 --batch 8 \\
        --image-hw 736 1024                                           # the paper's setting on a GPU
    python benchmarks/train_step.py --profile --baseline 30a74a0 --precision fp32 bf16 \\
        --set model.decoder.num_queries=40                            # per-part table, before / after
"""


from __future__ import annotations

import argparse
import multiprocessing as mp
import queue as queue_lib
import resource
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from topomask.harness.resolvers import CONF_DIR
from topomask.lit.factory import module_from_config
from topomask.lit.optim import build_optimizer, te_parameter_groups
from topomask.model.bev.image_transform import to_unit_float
from topomask.model.bev.presets import PRESETS, RING_CAMERAS
from topomask.model.decoder import stack_predictions
from topomask.model.targets import LaneTargets
from topomask.raster import build_targets

YAWS_DEG = (0, 45, -45, 135, -135, 90, -90)
PRECISIONS = {"fp32": None, "bf16": torch.bfloat16, "fp16": torch.float16}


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


def lidar_sweeps(batch: int, grid, points: int = 40000) -> list[torch.Tensor]:
    """``batch`` random sweeps ``(P, 4)`` over the grid's extent: ground returns near z = 0 and a fifth of the
    points up to 3 m above it, intensities 0..255 (about the synthetic world's point count per sweep)."""
    gen = torch.Generator().manual_seed(0)
    sweeps = []
    for _ in range(batch):
        xy = torch.rand(points, 2, generator=gen) * torch.tensor([grid.x_max - grid.x_min, grid.y_max - grid.y_min])
        xy += torch.tensor([grid.x_min, grid.y_min])
        z = torch.where(torch.rand(points, generator=gen) < 0.8, 0.05 * torch.randn(points, generator=gen),
                        3.0 * torch.rand(points, generator=gen))
        sweeps.append(torch.cat([xy, z[:, None], 255.0 * torch.rand(points, 1, generator=gen)], 1))
    return sweeps


def config(preset: str, attention: str) -> dict:
    load = lambda group, name: OmegaConf.to_container(OmegaConf.load(CONF_DIR / group / f"{name}.yaml"))  # noqa: E731
    return {"model": load("model", preset), "attention": load("attention", attention),
            "matcher": load("matcher", "ml1m"), "heads": load("heads", "default"),
            "bev": {"preset": preset, "overrides": {"weights": None}},  # timing needs no ImageNet download
            "sensor": {"use_lidar": False}}


def make_batch(module, batch_size: int, image_hw: tuple[int, int], lane_count: int, device: torch.device) -> dict:
    """A fixed training batch for ``module``: ``batch_size`` samples of seven ring cameras with random images
    ``(B, 7, 3, H, W)`` of ``image_hw`` (network-input pixels), :func:`rig` calibration and raster targets of
    ``lane_count`` synthetic lanes on the module's BEV grid (metres, ego frame); camera only (``lidar=None``)."""
    intrinsics, cam_to_ego = rig(batch_size, image_hw)
    grid = module.bev_encoder.grid
    return {"images": torch.rand(batch_size, len(RING_CAMERAS), 3, *image_hw, device=device),
            "intrinsics": intrinsics.to(device), "cam_to_ego": cam_to_ego.to(device), "lidar": None,
            "targets": [lanes(lane_count, grid).to(device) for _ in range(batch_size)]}


def adamw(module) -> torch.optim.Optimizer:
    """The module's AdamW parameter groups (encoder, decoder, and the TE branch's when it has one)."""
    te = getattr(module, "te_branch", None)
    return build_optimizer(module.bev_encoder, module.decoder, module.optim,
                           extra_groups=None if te is None else te_parameter_groups(te, module.optim.lr))


def time_train_steps(module, batch: dict, dtype: torch.dtype | None, steps: int, warmup: int,
                     device: torch.device) -> tuple[float, float]:
    """Seconds per AdamW step (forward, loss, backward, clip 35, step, the TE branch's parameter groups included when
    the module has one; autocast to ``dtype`` unless None) over
    ``steps`` steps after ``warmup`` untimed ones, and the peak memory in GiB of the timed steps (CUDA:
    ``torch.cuda.max_memory_allocated`` after a reset; CPU: the process's max RSS so far)."""
    optimizer = adamw(module)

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

    for _ in range(warmup):
        step()
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats()
    sync()
    start = time.perf_counter()
    for _ in range(steps):
        step()
    sync()
    seconds = (time.perf_counter() - start) / steps
    if device.type == "cuda":
        peak = torch.cuda.max_memory_allocated() / 2**30
    else:
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # kB -> GiB (Linux)
    return seconds, peak


def run_cell(spec: dict, args: argparse.Namespace) -> dict:
    preset, attention = spec["preset"], spec["attention"]
    torch.manual_seed(0)
    if args.threads:
        torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    module = module_from_config(config(preset, attention)).to(device)
    grid = module.bev_encoder.grid
    batch_size = args.batch or (2 if preset == "tiny" else 1)
    batch = make_batch(module, batch_size, tuple(args.image_hw), args.lanes, device)
    seconds, peak = time_train_steps(module, batch, PRECISIONS[spec["precision"]], args.steps, args.warmup, device)
    return {"preset": preset, "attention": attention, "batch": batch_size, "s_per_step": seconds,
            "peak_gib": peak, "grid": f"{grid.height}x{grid.width}"}


# ---------------------------------------------------------------------------------------------------------------
# --profile: where one step goes, per part


PARTS = ("input checks", "backbone (ResNet-18 + FPN)", "lift + voxel pooling", "LiDAR voxel encoder",
         "BEV collapse + neck", "pixel decoder", "transformer decoder + heads + topology", "matcher",
         "losses (criterion - matcher)")
FORWARD_PARTS = PARTS[1:7]


def apply_overrides(cfg: dict, overrides: list[str]) -> dict:
    """``key=value`` overrides (OmegaConf dotlist, values YAML-parsed) on the composed-config subset.

    ``bev.<field>`` (other than ``bev.preset``) becomes a :func:`topomask.model.bev.build_encoder` override.
    """
    if not overrides:
        return cfg
    dotlist = []
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--set expects key=value, got {item!r}")
        if key.startswith("bev.") and key != "bev.preset" and not key.startswith("bev.overrides."):
            key = "bev.overrides." + key[len("bev."):]
        dotlist.append(f"{key}={value}")
    merged = OmegaConf.merge(OmegaConf.create(cfg), OmegaConf.from_dotlist(dotlist))
    return OmegaConf.to_container(merged, resolve=True)


def _leaves(tree):
    """Tensors that carry a gradient in a nest of dicts / lists / tuples."""
    if isinstance(tree, torch.Tensor):
        return [tree] if tree.requires_grad else []
    if isinstance(tree, dict):
        tree = list(tree.values())
    if isinstance(tree, (list, tuple)):
        return [leaf for item in tree for leaf in _leaves(item)]
    return []


def _cut(tree):
    """The same nest with every grad-carrying tensor detached into a fresh leaf (a graph boundary)."""
    if isinstance(tree, torch.Tensor):
        return tree.detach().requires_grad_() if tree.requires_grad else tree
    if isinstance(tree, dict):
        return {k: _cut(v) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return type(tree)(_cut(v) for v in tree)
    return tree


def _lift_input(enc, pyramid: dict):
    """The depth head's input: the fused PV pyramid (``BevEncoder.lift_input``), or, for ``--baseline``
    revisions from before the multi-scale lift, the ``lift_stride`` level alone."""
    return enc.lift_input(pyramid) if hasattr(enc, "lift_input") else pyramid[enc.lift_stride]


def staged_step(module, batch, optimizer, autocast, times: dict[str, float]) -> float:
    """One optimisation step run part by part, each part's graph cut off from the next one's.

    Forward times come from perf_counter around each part; backward times from running
    ``torch.autograd.backward`` of one part's outputs with the gradients the next part left on its cut
    leaves, last part first (so each backward is timed alone; the parameter gradients equal the unstaged
    step's up to summation order).
    """
    enc, dec, crit = module.bev_encoder, module.decoder, module.criterion
    stages = []  # (name, outputs, cut inputs)

    def timed(name, fn):
        start = time.perf_counter()
        value = fn()
        times[name] = times.get(name, 0.0) + time.perf_counter() - start
        return value

    images, intrinsics, cam_to_ego = batch["images"], batch["intrinsics"], batch["cam_to_ego"]
    b, n, _, height, width = images.shape
    with autocast():
        timed("input checks", lambda: enc._validate(images, intrinsics, cam_to_ego, batch.get("lidar")))
        pv = timed("backbone (ResNet-18 + FPN)",
                   lambda: _lift_input(enc, enc.backbone((to_unit_float(images.flatten(0, 1)) - enc.pixel_mean)
                                                          / enc.pixel_std)))
        pv_in = _cut(pv)
        stages.append(("backbone (ResNet-18 + FPN)", pv, pv_in))

        def lift_pool():
            depth, context = enc.lift(pv_in)
            h, w = depth.shape[-2:]
            return enc.splat(depth.view(b, n, -1, h, w), context.view(b, n, -1, h, w), intrinsics, cam_to_ego,
                             (height, width))

        voxels = timed("lift + voxel pooling", lift_pool)
        voxels_in = _cut(voxels)
        stages.append(("lift + voxel pooling", voxels, voxels_in))
        fused = voxels_in
        if enc.lidar is not None:
            lidar = timed("LiDAR voxel encoder", lambda: enc.lidar(batch["lidar"]))
            lidar_in = _cut(lidar)
            stages.append(("LiDAR voxel encoder", lidar, lidar_in))
            fused = torch.cat([voxels_in, lidar_in.to(voxels_in)], 1)
        bev = timed("BEV collapse + neck", lambda: enc.neck(enc.collapse(fused.flatten(1, 2))))
        bev_in = _cut(bev)
        stages.append(("BEV collapse + neck", bev, bev_in))
        pix = timed("pixel decoder", lambda: dec.pixel_decoder(list(bev_in)))
        pix_in = _cut(pix)
        stages.append(("pixel decoder", pix, pix_in))

        def transformer():
            predictions, queries = dec.decoder(*pix_in)
            if isinstance(queries, list):  # one query set per prediction: topology on every layer (TopoNet)
                for prediction, layer_queries in zip(predictions, queries):
                    prediction["pred_topology"] = dec.topology(layer_queries)
                return stack_predictions(predictions)
            out = stack_predictions(predictions)  # --baseline revisions before per-layer topology
            out["pred_topology"] = dec.topology(queries)
            return out

        outputs = timed("transformer decoder + heads + topology", transformer)
        outputs_in = _cut(outputs)
        stages.append(("transformer decoder + heads + topology", outputs, outputs_in))
        matcher = crit.matcher
        matcher_time = times.get("matcher", 0.0)
        original_forward = matcher.forward

        def timed_matcher(*args, **kwargs):
            return timed("matcher", lambda: original_forward(*args, **kwargs))

        matcher.forward = timed_matcher
        try:
            losses = timed("losses (criterion - matcher)", lambda: crit(outputs_in, batch["targets"]))
        finally:
            del matcher.forward
        times["losses (criterion - matcher)"] -= times["matcher"] - matcher_time
    optimizer.zero_grad(set_to_none=True)
    timed("losses (criterion - matcher) bwd", lambda: losses["loss"].backward())
    for name, out, cut in reversed(stages):
        pairs = [(o, c.grad) for o, c in zip(_leaves(out), _leaves(cut)) if c.grad is not None]
        timed(name + " bwd", lambda pairs=pairs: torch.autograd.backward([o for o, _ in pairs],
                                                                       [g for _, g in pairs]))
    timed("clip + optimizer step", lambda: (torch.nn.utils.clip_grad_norm_(module.parameters(), 35.0),
                                            optimizer.step()))
    return float(losses["loss"])


def profile_cell(spec: dict, args: argparse.Namespace) -> dict:
    """Median time per part over ``args.steps`` staged steps, plus the unstaged full step."""
    torch.manual_seed(0)
    torch.set_num_threads(args.threads or 2)
    cfg = apply_overrides(config("tiny", "bda"), spec["overrides"])
    module = module_from_config(cfg)
    grid = module.bev_encoder.grid
    intrinsics, cam_to_ego = rig(args.batch or 2, tuple(args.image_hw))
    lidar = lidar_sweeps(args.batch or 2, grid) if cfg["sensor"].get("use_lidar") else None
    batch = {"images": torch.rand(args.batch or 2, len(RING_CAMERAS), 3, *args.image_hw),
             "intrinsics": intrinsics, "cam_to_ego": cam_to_ego, "lidar": lidar,
             "targets": [lanes(args.lanes, grid) for _ in range(args.batch or 2)]}
    optimizer = adamw(module)
    dtype = PRECISIONS[spec["precision"]]

    def autocast():
        return torch.autocast("cpu", dtype=dtype or torch.bfloat16, enabled=dtype is not None)

    def full_step() -> None:
        with autocast():
            _, losses = module.compute_losses(batch)
        optimizer.zero_grad(set_to_none=True)
        losses["loss"].backward()
        torch.nn.utils.clip_grad_norm_(module.parameters(), 35.0)
        optimizer.step()

    for _ in range(args.warmup):
        staged_step(module, batch, optimizer, autocast, {})
    samples: dict[str, list[float]] = {}
    full = []
    for _ in range(args.steps):  # staged and full steps interleaved, so load drifts hit both
        times: dict[str, float] = {}
        staged_step(module, batch, optimizer, autocast, times)
        for key, value in times.items():
            samples.setdefault(key, []).append(value)
        start = time.perf_counter()
        full_step()
        full.append(time.perf_counter() - start)
    row = {key: float(np.median(values)) for key, values in samples.items()}
    row["full step (unstaged)"] = float(np.median(full))
    return row


def data_path_profile(args: argparse.Namespace) -> list[tuple[str, float]]:
    """Per-sample times of the training data path on the tiny synthetic world (generated in a temp folder)."""
    import tempfile

    import cv2

    from topomask.av2 import read_lidar_sweep
    from topomask.gt import build_dataset
    from topomask.lit.datamodule import OpenLaneV2Dataset, collate
    from topomask.model.bev import IMAGE_PREPROCESS
    from topomask.model.bev.presets import TINY_GRID
    from topomask.synth import generate_world, make_config

    torch.set_num_threads(args.threads or 2)
    with tempfile.TemporaryDirectory() as tmp:
        root = generate_world(make_config("tiny", seed=3, workers=1), f"{tmp}/world", progress=False)
        result = build_dataset(root, f"{tmp}/gt", workers=1, progress=False)
        from topomask.gt.formats import read_collection

        frames = read_collection(result.collections["train"])
        preprocess = IMAGE_PREPROCESS["tiny"]
        dataset = OpenLaneV2Dataset(frames, result.data_root, TINY_GRID, preprocess, use_lidar=True)
        keys = dataset.keys
        totals = {"JPEG decode (7 cameras)": 0.0, "BGR->RGB + preprocess (7 cameras)": 0.0,
                  "LiDAR read": 0.0, "targets (build_targets + LaneTargets)": 0.0}
        for key in keys:
            images, lidar = dataset._paths(key)
            for cam, path in images.items():
                start = time.perf_counter()
                bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
                mid = time.perf_counter()
                K = np.asarray(frames[key]["sensor"][cam]["intrinsic"]["K"])
                preprocess(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), K, cam)
                totals["JPEG decode (7 cameras)"] += mid - start
                totals["BGR->RGB + preprocess (7 cameras)"] += time.perf_counter() - mid
            start = time.perf_counter()
            read_lidar_sweep(lidar)
            totals["LiDAR read"] += time.perf_counter() - start
            start = time.perf_counter()
            dataset.targets(key)
            totals["targets (build_targets + LaneTargets)"] += time.perf_counter() - start
        rows = [(name, value / len(keys)) for name, value in totals.items()]
        for use_lidar in (False, True):
            dataset.use_lidar = use_lidar
            start = time.perf_counter()
            samples = [dataset[i] for i in range(len(dataset))]
            rows.append((f"__getitem__ ({'with' if use_lidar else 'no'} LiDAR)",
                         (time.perf_counter() - start) / len(dataset)))
        start = time.perf_counter()
        for i in range(0, len(samples) - 1, 2):
            collate(samples[i:i + 2])
        rows.append(("collate (batch 2), per sample", (time.perf_counter() - start) / len(samples)))
        rows.append((f"({len(keys)} frames, sensor=camera uses no LiDAR)", float("nan")))
    return rows


# ---------------------------------------------------------------------------------------------------------------
# child processes


def _use_source(src: str) -> None:
    """Import ``topomask`` from ``src`` in this (child) process and rebind this script's imported names.

    A spawned child gets the parent's ``sys.path`` and imports this script (so the working tree's
    ``topomask``) before the target runs, hence the purge and re-import instead of ``PYTHONPATH``.
    """
    import importlib

    sys.path.insert(0, src)
    for name in [m for m in sys.modules if m == "topomask" or m.startswith("topomask.")]:
        del sys.modules[name]
    for module, names in (("topomask.harness.resolvers", ["CONF_DIR"]),
                          ("topomask.lit.factory", ["module_from_config"]), ("topomask.lit.optim", ["build_optimizer"]),
                          ("topomask.model.bev.presets", ["PRESETS", "RING_CAMERAS"]),
                          ("topomask.model.decoder", ["stack_predictions"]),
                          ("topomask.model.targets", ["LaneTargets"]), ("topomask.raster", ["build_targets"])):
        imported = importlib.import_module(module)
        globals().update({name: getattr(imported, name) for name in names})


def _child(fn_name: str, spec: dict, args: argparse.Namespace, queue: mp.Queue) -> None:
    """Run ``fn_name(spec, args)`` and put ``{"ok": result}`` or ``{"error": traceback}`` on ``queue``."""
    try:
        if spec.get("src"):
            _use_source(spec["src"])
        import topomask

        result = globals()[fn_name](spec, args)
        queue.put({"ok": result, "topomask": str(Path(topomask.__file__).parent)})
    except BaseException:  # everything goes back to the parent
        queue.put({"error": traceback.format_exc()})


def run_child(fn_name: str, spec: dict, args: argparse.Namespace, src: str | None = None,
              poll_s: float = 1.0) -> dict:
    """``fn_name(spec, args)`` in a fresh spawned process (importing ``topomask`` from ``src`` if given).

    Returns the child's ``{"ok": ...}`` or ``{"error": message}``; a child that dies without reporting
    (segfault, OOM kill) gives its exit code instead of blocking forever.
    """
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_child, args=(fn_name, spec | {"src": src}, args, queue))
    proc.start()
    result = None
    while result is None:
        try:
            result = queue.get(timeout=poll_s)
        except queue_lib.Empty:
            if not proc.is_alive():
                try:
                    result = queue.get(timeout=poll_s)
                except queue_lib.Empty:
                    result = {"error": f"child process died without a result (exit code {proc.exitcode})"}
    proc.join()
    return result


def export_revision(rev: str, out: str) -> str:
    """``src/`` and ``conf/`` of git revision ``rev`` under ``out`` (``git archive``); returns ``out/src``."""
    repo = Path(__file__).resolve().parents[1]
    archive = subprocess.run(["git", "-C", str(repo), "archive", rev, "src", "conf"], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", out], input=archive, check=True)
    return str(Path(out) / "src")


def print_profile(columns: list[tuple[str, dict]], data_rows: list[tuple[str, float]] | None) -> None:
    """The per-part Markdown table (ms per step, median), ratios against the first column."""
    def cell(row: dict | None, key: str) -> float:
        return float("nan") if row is None else row.get(key, float("nan"))

    keys = []
    for part in PARTS:
        keys.append((f"{part} fwd" if part in FORWARD_PARTS else part, part))
        if part in FORWARD_PARTS or part.startswith("losses"):
            keys.append((f"{part} bwd", f"{part} bwd"))
    keys.append(("clip + optimizer step", "clip + optimizer step"))
    conv = {"backbone (ResNet-18 + FPN)", "BEV collapse + neck"}
    conv_key = "convolution parts (backbone, collapse + neck; fwd + bwd)"
    names = [k for _, k in keys]
    for _, row in columns:
        if row is not None:
            row["sum of parts"] = sum(row.get(k, 0.0) for k in names)
            row[conv_key] = sum(row.get(k, 0.0) for k in names if k.removesuffix(" bwd") in conv)
            row["everything else"] = row["sum of parts"] - row[conv_key]
    keys += [("**sum of parts**", "sum of parts"),
             (conv_key, conv_key),
             ("**everything else**", "everything else"), ("full step (unstaged)", "full step (unstaged)")]
    base = columns[0][1]
    header = "| part (ms / step) | " + " | ".join(label for label, _ in columns)
    header += "".join(f" | {label} / {columns[0][0]}" for label, _ in columns[1:]) + " |"
    print(header)
    print("|" + "---|" * (1 + len(columns) + len(columns) - 1))
    for label, key in keys:
        values = [cell(row, key) for _, row in columns]
        line = f"| {label} | " + " | ".join(f"{1000 * v:.1f}" for v in values)
        line += "".join(f" | {v / cell(base, key):.2f}" if cell(base, key) > 0 else " | -" for v in values[1:])
        print(line + " |")
    if data_rows:
        print()
        print("| data path, per sample | ms |")
        print("|---|---|")
        for label, value in data_rows:
            print(f"| {label} | {'' if value != value else f'{1000 * value:.2f}'} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--presets", nargs="+", default=["tiny", "paper"], choices=sorted(PRESETS))
    parser.add_argument("--attention", nargs="+", default=["ma", "bda"], choices=["ma", "bda"])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--precision", nargs="+", default=["fp32"], choices=sorted(PRECISIONS),
                        help="one cell / column per precision (autocast dtype; fp32 = no autocast)")
    parser.add_argument("--batch", type=int, default=None, help="default: 2 for tiny, 1 for paper")
    parser.add_argument("--image-hw", type=int, nargs=2, default=[96, 128], help="network-input image size")
    parser.add_argument("--lanes", type=int, default=20)
    parser.add_argument("--steps", type=int, default=None, help="timed steps (default 3; --profile: 8)")
    parser.add_argument("--warmup", type=int, default=None, help="untimed steps (default 1; --profile: 2)")
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's; --profile: 2)")
    parser.add_argument("--profile", action="store_true", help="per-part table of the tiny BDA step + data path")
    parser.add_argument("--baseline", default=None, metavar="REV",
                        help="--profile: also time git revision REV's code (first column, ratios against it)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="config override (model.*, bev.*, matcher.*, heads.*), repeatable; with --profile "
                             "an extra column, otherwise applied to every cell")
    parser.add_argument("--no-data", action="store_true", help="--profile: skip the data-path table")
    args = parser.parse_args()
    if args.profile:
        args.steps, args.warmup = args.steps or 8, 2 if args.warmup is None else args.warmup
        sys.exit(profile_main(args))
    args.steps, args.warmup = args.steps or 3, 1 if args.warmup is None else args.warmup
    rows, failed = [], False
    for precision in args.precision:
        for preset in args.presets:
            for attention in args.attention:
                spec = {"preset": preset, "attention": attention, "precision": precision,
                        "overrides": args.overrides}
                result = run_child("run_cell", spec, args)
                if "error" in result:
                    failed = True
                    print(f"{preset:6s} {attention:4s} {precision}: FAILED\n{result['error']}", file=sys.stderr,
                          flush=True)
                    continue
                row = result["ok"] | {"precision": precision}
                rows.append(row)
                print(f"{preset:6s} {attention:4s} {precision} batch {row['batch']} grid {row['grid']}: "
                      f"{row['s_per_step']:.3f} s/step ({1 / row['s_per_step']:.2f} it/s), "
                      f"peak {row['peak_gib']:.2f} GiB", flush=True)
    print(f"device {args.device}, images {args.image_hw[0]}x{args.image_hw[1]}, "
          f"{torch.get_num_threads()} torch threads in the parent")
    for precision in args.precision:
        for preset in args.presets:
            cells = {r["attention"]: r for r in rows if r["preset"] == preset and r["precision"] == precision}
            if {"ma", "bda"} <= set(cells):
                ma, bda = cells["ma"], cells["bda"]
                print(f"{preset} {precision}: BDA / MA time {bda['s_per_step'] / ma['s_per_step']:.2f}, "
                      f"memory {bda['peak_gib'] / ma['peak_gib']:.2f}")
    if len(args.precision) > 1:
        first = args.precision[0]
        for r in rows:
            ref = [q for q in rows if q["preset"] == r["preset"] and q["attention"] == r["attention"]
                   and q["precision"] == first]
            if r["precision"] != first and ref:
                print(f"{r['preset']} {r['attention']}: {r['precision']} / {first} time "
                      f"{r['s_per_step'] / ref[0]['s_per_step']:.2f}")
    sys.exit(1 if failed else 0)


def profile_main(args: argparse.Namespace) -> int:
    failed = False
    with tempfile.TemporaryDirectory() as tmp:
        sources: list[tuple[str, str | None, list[str]]] = []
        if args.baseline:
            sources.append((f"before ({args.baseline})", export_revision(args.baseline, tmp), []))
        sources.append(("after", None, []))
        if args.overrides:
            sources.append(("after + --set", None, args.overrides))
        columns = []
        for precision in args.precision:
            for label, src, overrides in sources:
                result = run_child("profile_cell", {"precision": precision, "overrides": overrides}, args, src)
                name = f"{label} {precision}"
                if "error" in result:
                    failed = True
                    print(f"{name}: FAILED\n{result['error']}", file=sys.stderr, flush=True)
                    columns.append((name, None))
                else:
                    print(f"{name}: topomask from {result['topomask']}", file=sys.stderr, flush=True)
                    columns.append((name, result["ok"]))
    data_rows = None
    if not args.no_data:
        result = run_child("data_path_child", {}, args)
        if "error" in result:
            failed = True
            print(f"data path: FAILED\n{result['error']}", file=sys.stderr, flush=True)
        else:
            data_rows = result["ok"]
    print(f"\ntiny preset, BDA, ml1m, all heads, batch {args.batch or 2}, images {args.image_hw[0]}x"
          f"{args.image_hw[1]}, {args.lanes} lanes, {args.threads or 2} threads, median of {args.steps} steps "
          f"after {args.warmup}; --set: {' '.join(args.overrides) or '-'}\n")
    if columns and columns[0][1] is None:
        columns = [c for c in columns if c[1] is not None] or columns
    print_profile(columns, data_rows)
    return 1 if failed else 0


def data_path_child(spec: dict, args: argparse.Namespace) -> list[tuple[str, float]]:
    return data_path_profile(args)


if __name__ == "__main__":
    main()
