"""One-shot GPU check: one table, non-zero exit on any failure, within 5 minutes on one H100 (a lent device's
15 minutes then hold the machine's start, one run and one rerun).

    python benchmarks/gpu_check.py --device cuda --out gpu_check.csv   # the GPU run (paper sizes, batch 8)
    python benchmarks/gpu_check.py --device cpu --tiny                 # the CPU fallback the test suite runs

Each section runs in a fresh child process (so peak memory is its own) under ``--timeout`` seconds, all of them
within ``--budget`` seconds (default 300; a section the budget no longer covers fails as skipped), the most
informative first:

* ``cuda``: torch / CUDA versions, the device, and a bf16 matrix product checked against fp32.
* ``train_te``: the model built as for ``train_ma`` (below) with the traffic-element branch on (``te=on``: the
  paper preset's second ResNet-50 and its DAB-DETR on the 1550 x 2048 front camera at half size), one bf16 AdamW
  step at batch 8 beside the GPU memory model's 62.7 GiB; an OOM is a failed row that names the batch, with no
  smaller batch after it. Then the host syncs of one step: :class:`topomask.lit.host_syncs.HostSyncCounter` and, on
  CUDA, ``torch.cuda.set_sync_debug_mode``.
* ``data_path``: one loader worker on the ``recipe=paper data=openlane_v2 te=on`` training set of a miniature
  release at the real AV2 image sizes (``benchmarks/data_path.py``): samples a second and bytes a sample, the
  photometric distortion where the batch lands; then, beside ``train_te``'s measured step, the samples a second the
  step consumes and the workers a rank needs to keep up.
* ``eval_cache``: the raw-output cache the eval reads: one batch of ``predict_step`` on the device through the cache
  writer (ms and bytes a frame; random weights give the dense bound), and paper-shape frames at a trained model's
  density against the 2 MiB a frame budget.
* ``pool_table``: the BEV encoder's pooling table of one sample, built on the host in one thread as a loader worker
  builds it, its size and pinned copy to the device, and built on the device as the encoder's cache does on a miss;
  the two must agree.
* ``train_ma`` / ``train_bda``: the model built through the harness's own builder
  (:func:`topomask.harness.stack.module` on a Hydra compose of ``recipe=paper attention=<ma|bda> sensor=camera
  bev.weights=null``, so it follows the presets; ``--tiny``: ``recipe=tiny``). The ResNet starts from random
  weights (``bev.weights=null``): the GPU machine reaches no network, so ImageNet weights cannot be fetched, and
  speed and memory do not depend on the weights. Timed: bf16-autocast AdamW training steps on a fixed random
  batch (:func:`train_step.time_train_steps`; seven cameras at the paper's 736 x 1024 network input, batch 8,
  20 synthetic lanes). Then the decoder alone, :class:`topomask.model.topomaskv3.TopoMaskV3` (pixel decoder +
  transformer decoder + heads + topology head) on a random BEV pyramid of the encoder's shapes (paper:
  256 channels at 200 x 104, 100 x 52, 50 x 26), batch 8, bf16 autocast: one forward under ``inference_mode``
  (median of ``repeats``), beside TopoBDA's published decoder figures (18.5 ms / 1.5 GB for BDA, 24.8 ms /
  5.1 GB for MA, on an A6000; their batch and precision are not stated, so the comparison is a sanity check,
  not a pass criterion), and one forward + backward of a surrogate loss (the sum of the means of every output
  tensor, final and auxiliary layers). Decoder memory is ``torch.cuda.max_memory_allocated`` above what was
  allocated before the call (the model's weights and the input pyramid excluded); on CPU it is "n/a".
* ``bev_pool``: Lift-Splat voxel pooling, the cached CSR table against the naive dense scatter
  (``benchmarks/bev_speed.py``, one sample, seven cameras): both outputs must agree; their forward + backward
  times and the speed-up are reported.
* ``evaluator``: :func:`topomask.metrics.evaluate` on ``benchmarks/evaluate_speed.py``'s Subset-A-like case
  (200 frames; ``--tiny``: 4): every metric in [0, 1] and a second run identical; ms per frame.
* ``ddp``: the real harness, ``python -m topomask.run`` with ``trainer=ddp trainer.devices=2
  trainer.accelerator=cpu`` (gloo: one GPU cannot host two NCCL ranks) on the tiny synthetic world for 2 steps.
  Lightning's launcher starts rank 1 by re-running the command; ``benchmarks/rank_audit/sitecustomize.py`` logs
  every file rank 1 opens for writing, renames onto, removes or makes under the run's folder (its runs and its
  data cache). Passes when the run succeeds, rank 1 ran, it wrote nothing there but Hydra's own job log
  (``*_ddp_process_1.log``, in the Hydra output folder it shares with rank 0), and the training folder holds one
  attempt and a record of 2 steps. The run's folder is temporary, or ``--ddp-work DIR`` (kept, for a look at
  the record afterwards).
  Overrides beyond ``trainer=ddp``: no SLURM plugin (no SLURM here), no SyncBatchNorm (CPU modules cannot sync),
  fp32, no baselines, the Bezier output in topology v1.1 only; the strategy stays plain ``ddp``, so a parameter
  left out of the loss (DDP's "unused parameters" error) fails the section too.

Peak memory is ``torch.cuda.max_memory_allocated`` after a reset in each section; on CPU the process's max RSS
(train) or "n/a". The table is printed with pandas (``to_markdown`` where ``tabulate`` is installed, else
``to_string``); ``--out FILE`` (.csv or .json) writes it atomically after every section, and each section's rows
are printed as it ends, so a run stopped half way (a device call's time limit) keeps what it measured.

It runs from a checkout without an install: the repository's ``src/`` goes on ``sys.path`` (and on the
``PYTHONPATH`` of the processes it starts) when no ``topomask`` is importable otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
SRC = REPO / "src"


def _import_path() -> list[str]:
    """``[src/]`` when ``topomask`` is not importable otherwise (a checkout without an install), else ``[]``."""
    import importlib.util

    if importlib.util.find_spec("topomask") is None and (SRC / "topomask").is_dir():
        return [str(SRC)]
    return []


EXTRA_PATH = _import_path()
sys.path[:0] = EXTRA_PATH
SECTIONS = ("cuda", "train_te", "data_path", "eval_cache", "pool_table", "train_ma", "train_bda", "bev_pool",
            "evaluator", "ddp")
#: TopoBDA's decoder latency (ms) and memory (GB) per attention kind, measured on an A6000
TOPOBDA_DECODER = {"bda": (18.5, 1.5), "ma": (24.8, 5.1)}
ROWS_TAG = "GPU_CHECK_ROWS "
COLUMNS = ("section", "metric", "value", "unit", "reference", "status", "note")


@dataclass(frozen=True)
class Sizes:
    """Problem sizes of one mode: the GPU run (paper) or the CPU fallback (``--tiny``)."""

    recipe: str
    batch: int
    image_hw: tuple[int, int]
    steps: int
    warmup: int
    decoder_repeats: int
    bev_size: str
    bev_repeats: int
    eval_frames: int
    cache_frames: int
    data_samples: int


FULL = Sizes("paper", 8, (736, 1024), steps=3, warmup=2, decoder_repeats=10, bev_size="paper", bev_repeats=5,
             eval_frames=200, cache_frames=64, data_samples=12)
TINY = Sizes("tiny", 1, (96, 128), steps=1, warmup=0, decoder_repeats=1, bev_size="tiny", bev_repeats=1,
             eval_frames=4, cache_frames=4, data_samples=2)


def row(section: str, metric: str, value: Any, unit: str = "", reference: str = "", status: str = "info",
        note: str = "") -> dict[str, Any]:
    """One table row; ``status`` is ``pass`` | ``fail`` | ``info`` (informational, never fails the run)."""
    if status not in ("pass", "fail", "info"):
        raise ValueError(f"status must be pass, fail or info, got {status!r}")
    return dict(zip(COLUMNS, (section, metric, value, unit, reference, status, note)))


def sync(device: Any) -> None:
    import torch

    if device.type == "cuda":
        torch.cuda.synchronize()


# ---------------------------------------------------------------------------------------------------- sections


def cuda_section(args: argparse.Namespace, sizes: Sizes) -> list[dict[str, Any]]:
    """Versions, device, and a (256 x 256) bf16 matrix product against fp32 on ``args.device``."""
    import torch

    available = torch.cuda.is_available()
    rows = [row("cuda", "torch", torch.__version__, note=f"CUDA build {torch.version.cuda or 'none'}"),
            row("cuda", "cuda available", str(available), status=("pass" if available else "fail")
                if args.device.startswith("cuda") else "info", note="" if available else "CPU run")]
    device = torch.device(args.device)
    if device.type == "cuda" and not available:
        return rows
    if device.type == "cuda":
        rows.append(row("cuda", "device", torch.cuda.get_device_name(device),
                        note=f"{torch.cuda.get_device_properties(device).total_memory / 2**30:.0f} GiB"))
    gen = torch.Generator().manual_seed(0)
    a, b = (torch.randn(256, 256, generator=gen).to(device) for _ in range(2))
    with torch.autocast(device.type, dtype=torch.bfloat16):
        low = a @ b
    error = float((low.float() - a @ b).abs().max() / (a @ b).abs().max())
    rows.append(row("cuda", "bf16 matmul max rel. error", error, status="pass" if low.dtype == torch.bfloat16
                    and error < 2e-2 else "fail", note=f"autocast dtype {low.dtype}; bound 2e-2"))
    return rows


def compose_config(recipe: str, attention: str) -> Any:
    """The job config of ``recipe=<recipe> attention=<attention> sensor=camera bev.weights=null``."""
    from topomask.harness.sweeps import compose_cell, composer

    with composer():
        return compose_cell([f"recipe={recipe}", f"attention={attention}", "sensor=camera", "bev.weights=null"]).cfg


def bev_pyramid(module: Any, batch: int, device: Any) -> list[Any]:
    """Random BEV maps ``[(B, C, H, W), (B, C, H/2, W/2), (B, C, H/4, W/4)]`` of the module's grid (cells)."""
    import torch

    from topomask.lit.factory import bev_channels

    grid = module.bev_encoder.grid
    gen = torch.Generator().manual_seed(1)
    return [torch.randn(batch, c, grid.height // 2**i, grid.width // 2**i, generator=gen).to(device)
            for i, c in enumerate(bev_channels(module.bev_encoder))]


def _tensors(tree: Any) -> list[Any]:
    import torch

    if isinstance(tree, torch.Tensor):
        return [tree]
    values = tree.values() if isinstance(tree, dict) else tree if isinstance(tree, (list, tuple)) else []
    return [t for v in values for t in _tensors(v)]


def time_decoder(decoder: Any, pyramid: list[Any], repeats: int, backward: bool) -> tuple[float, float | None]:
    """Median seconds of one bf16-autocast decoder call (forward under ``inference_mode``, or forward + backward
    of the sum of every output tensor's mean), and the peak CUDA memory above the pre-call allocation in GiB
    (None on CPU)."""
    import torch

    device = pyramid[0].device

    def call() -> None:
        with torch.autocast(device.type, dtype=torch.bfloat16):
            outputs = decoder(pyramid)
            if backward:
                sum(t.float().mean() for t in _tensors(outputs) if t.is_floating_point()).backward()

    decoder.train(backward)
    times = []
    for i in range(repeats + 1):  # the first call is a warm-up
        decoder.zero_grad(set_to_none=True)
        sync(device)
        if i == 1 and device.type == "cuda":
            torch.cuda.reset_peak_memory_stats()
            base = torch.cuda.memory_allocated()
        start = time.perf_counter()
        with torch.inference_mode(not backward):
            call()
        sync(device)
        times.append(time.perf_counter() - start)
    peak = (torch.cuda.max_memory_allocated() - base) / 2**30 if device.type == "cuda" else None
    return float(sorted(times[1:])[len(times[1:]) // 2]), peak


def train_rows(section: str, module: Any, sizes: Sizes, batch: dict[str, Any], device: Any,
               memory_reference: str = "") -> list[dict[str, Any]]:
    """bf16 training-step rows on ``batch``; raises ``torch.cuda.OutOfMemoryError`` as is."""
    import torch

    import train_step

    batch_size = len(batch["targets"])
    seconds, peak = train_step.time_train_steps(module, batch, torch.bfloat16, sizes.steps, sizes.warmup, device)
    finite = all(bool(torch.isfinite(p).all()) for p in module.parameters())
    memory_note = "max_memory_allocated" if device.type == "cuda" else "process max RSS"
    return [row(section, f"train step, batch {batch_size}", 1000 * seconds, "ms", status="pass" if finite else "fail",
                note=f"{sizes.steps} steps after {sizes.warmup}; parameters finite: {finite}"),
            row(section, f"train peak memory, batch {batch_size}", peak, "GiB", memory_reference, note=memory_note)]


def train_section(args: argparse.Namespace, sizes: Sizes) -> list[dict[str, Any]]:
    """Training step, then decoder-only latency / memory, of one attention kind (see the module docstring)."""
    import torch

    import train_step
    from topomask.harness import stack

    attention = args.worker.removeprefix("train_")
    section, device = args.worker, torch.device(args.device)
    torch.manual_seed(0)
    module = stack.module(compose_config(sizes.recipe, attention)).to(device)
    grid = module.bev_encoder.grid
    rows = [row(section, "model", f"recipe={sizes.recipe} attention={attention}",
                note=f"grid {grid.height}x{grid.width}, images {sizes.image_hw[0]}x{sizes.image_hw[1]} x 7, "
                     "bev.weights=null (random ResNet weights)")]
    batch_size = args.batch or sizes.batch
    while True:  # on OOM: a fail row, then half the batch (the failed step's tensors are freed with its traceback)
        try:
            rows += train_rows(section, module, sizes, train_step.make_batch(module, batch_size, sizes.image_hw, 20,
                                                                             device), device)
            break
        except torch.cuda.OutOfMemoryError as err:
            rows.append(row(section, f"train step, batch {batch_size}", "OOM", status="fail", note=str(err)[:120]))
        module.zero_grad(set_to_none=True)
        torch.cuda.empty_cache()
        if batch_size == 1:
            break
        batch_size //= 2
    module.zero_grad(set_to_none=True)
    if device.type == "cuda":
        torch.cuda.empty_cache()
    pyramid = bev_pyramid(module, args.batch or sizes.batch, device)
    shapes = ", ".join(f"{p.shape[2]}x{p.shape[3]}" for p in pyramid)
    ref_ms, ref_gb = TOPOBDA_DECODER[attention]
    fwd_s, fwd_peak = time_decoder(module.decoder, pyramid, sizes.decoder_repeats, backward=False)
    bwd_s, bwd_peak = time_decoder(module.decoder, pyramid, sizes.decoder_repeats, backward=True)
    what = f"TopoMaskV3 decoder, batch {pyramid[0].shape[0]}, {pyramid[0].shape[1]} ch at {shapes}, bf16"
    reference = "TopoBDA, A6000"
    rows += [row(section, "decoder forward", 1000 * fwd_s, "ms", f"{ref_ms} ms ({reference})",
                 note=f"{what}; median of {sizes.decoder_repeats}"),
             row(section, "decoder forward memory", "n/a" if fwd_peak is None else fwd_peak, "GiB",
                 f"{ref_gb} GB ({reference})", note="peak above weights + inputs"),
             row(section, "decoder forward + backward", 1000 * bwd_s, "ms", note="surrogate loss: sum of output means"),
             row(section, "decoder forward + backward memory", "n/a" if bwd_peak is None else bwd_peak, "GiB",
                 note="peak above weights + inputs")]
    return rows


def te_batch(batch: dict[str, Any], front_wh: tuple[int, int], scale: float, device: Any) -> dict[str, Any]:
    """``batch`` plus the traffic-element branch's inputs: the front image of an original ``front_wh`` (width, height)
    camera at ``scale`` (:class:`~topomask.model.te.TeImageTransform`, padded), random pixels, and three traffic
    elements per sample, each controlling one of the first lanes."""
    import torch

    from topomask.model.te import TeImageTransform, TeTargets

    size, lanes = len(batch["targets"]), len(batch["targets"][0])
    width, height = TeImageTransform(scale).canvas_size(*front_wh)
    boxes = torch.tensor([[0.3, 0.2, 0.04, 0.08], [0.5, 0.25, 0.05, 0.1], [0.7, 0.2, 0.04, 0.08]])
    lcte = torch.zeros(lanes, 3)
    lcte[torch.arange(3) % lanes, torch.arange(3)] = 1.0
    targets = TeTargets(boxes, torch.tensor([1, 5, 10]), lcte).to(device)
    return {**batch, "te_images": torch.rand(size, 3, height, width, device=device),
            "te_sizes": torch.tensor([front_wh] * size, device=device), "te_targets": [targets] * size}


def step_syncs(module: Any, batch: dict[str, Any], device: Any) -> tuple[int, int, int | None]:
    """The host syncs of one bf16 forward + losses + backward: :class:`~topomask.lit.host_syncs.HostSyncCounter`'s
    calls and operators, and on CUDA the synchronising operations ``torch.cuda.set_sync_debug_mode("warn")`` reports
    (``None`` on CPU)."""
    import warnings

    import torch

    from topomask.lit.host_syncs import HostSyncCounter

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if device.type == "cuda":
            torch.cuda.set_sync_debug_mode("warn")
        try:
            with HostSyncCounter() as syncs, torch.autocast(device.type, dtype=torch.bfloat16):
                _, losses = module.compute_losses(batch)
                losses["loss"].backward()
        finally:
            if device.type == "cuda":
                torch.cuda.set_sync_debug_mode("default")
    module.zero_grad(set_to_none=True)
    blocking = sum("synchroniz" in str(w.message) for w in caught) if device.type == "cuda" else None
    return syncs.total_calls, syncs.total_ops, blocking


def te_train_section(args: argparse.Namespace, sizes: Sizes) -> list[dict[str, Any]]:
    """The recipe with its traffic-element branch (``te=on``; the paper preset's second ResNet-50 DAB-DETR): one
    bf16 training step at the full batch, its time and peak memory. No smaller batch after an OOM: the row fails and
    names the batch, since the GPU memory model (docs/measurements/gpu-memory.md) says batch 8 fits."""
    import torch

    import train_step
    from topomask.harness import stack
    from topomask.harness.sweeps import compose_cell, composer

    device = torch.device(args.device)
    with composer():
        cfg = compose_cell([f"recipe={sizes.recipe}", "te=on", "sensor=camera", "bev.weights=null"]).cfg
    torch.manual_seed(0)
    module = stack.module(cfg).to(device)
    batch_size = args.batch or sizes.batch
    # AV2's portrait front camera at the paper's 0.5; the tiny world's, unscaled
    front_wh, scale = ((97, 128), 1.0) if args.tiny else ((1550, 2048), 0.5)
    rows = [row("train_te", "model", f"recipe={sizes.recipe} te=on", note=f"TE front image of {front_wh[0]}x"
                f"{front_wh[1]} px, bev.weights=null (random ResNet weights for both branches)")]
    try:
        batch = te_batch(train_step.make_batch(module, batch_size, sizes.image_hw, 20, device), front_wh, scale,
                         device)
        step_rows = train_rows("train_te", module, sizes, batch, device, "62.7 GiB modelled (paper, batch 8)")
    except torch.cuda.OutOfMemoryError as err:
        return [*rows, row("train_te", f"train step, batch {batch_size}", "OOM", status="fail",
                           note=f"batch {batch_size} does not fit: {str(err)[:100]}")]
    calls, ops, blocking = step_syncs(module, batch, device)
    rows.append(row("train_te", f"host syncs, one step at batch {batch_size}", f"{calls} calls / {ops} ops", "",
                    "paper preset, batch 1, CPU: 30 calls / 5 ops (tests/lit/test_paper_preset.py)",
                    note="HostSyncCounter; torch.cuda.set_sync_debug_mode warnings: "
                         + ("n/a on CPU" if blocking is None else str(blocking))))
    return [*rows, *step_rows]


def bev_pool_section(args: argparse.Namespace, sizes: Sizes) -> list[dict[str, Any]]:
    """CSR voxel pooling against the naive scatter: agreement, forward + backward times, speed-up."""
    import torch

    import bev_speed

    device = torch.device(args.device)
    p = bev_speed.problem(sizes.bev_size, device)
    with torch.no_grad():
        naive = bev_speed.runner("naive", p, False)(p["depth"], p["feat"]).float()
        csr = bev_speed.runner("csr", p, False)(p["depth"], p["feat"]).float()
    same_size = csr.numel() == naive.numel()  # naive keeps the batch axis: (1, cells, C) against (cells, C)
    naive = naive.reshape(csr.shape) if same_size else naive
    error = float((csr - naive).abs().max() / naive.abs().max().clamp_min(1e-12)) if same_size else math.inf
    times = {m: bev_speed.time_method(m, p, device, False, sizes.bev_repeats) for m in ("naive", "csr")}
    speedup = times["naive"]["forward_backward"] / times["csr"]["forward_backward"]
    what = f"{sizes.bev_size} size, 1 sample, 7 cameras, best of {sizes.bev_repeats}"
    rows = [row("bev_pool", "csr vs naive max rel. difference", error, status="pass" if error < 1e-4 else "fail",
                note=f"outputs {tuple(csr.shape)} vs {tuple(naive.shape)}; bound 1e-4"),
            row("bev_pool", "naive fwd+bwd", 1000 * times["naive"]["forward_backward"], "ms", note=what),
            row("bev_pool", "csr fwd+bwd", 1000 * times["csr"]["forward_backward"], "ms", note=what),
            row("bev_pool", "csr speed-up over naive", speedup, "x", note="forward + backward, wall clock")]
    for method in ("naive", "csr"):
        peak = bev_speed.peak_memory(method, p, device, False) / 1024 if device.type == "cuda" else "n/a"
        rows.append(row("bev_pool", f"{method} fwd+bwd peak memory", peak, "GiB", note="above the inputs"))
    return rows


def best_of(call: Callable[[], Any], repeats: int, device: Any) -> tuple[float, Any]:
    """``(fastest wall seconds of `repeats` calls of `call`, synchronised on `device`, its last result)``."""
    times, result = [], None
    for _ in range(repeats):
        sync(device)
        start = time.perf_counter()
        result = call()
        sync(device)
        times.append(time.perf_counter() - start)
    return min(times), result


def pool_table_section(args: argparse.Namespace, sizes: Sizes) -> list[dict[str, Any]]:
    """The BEV encoder's pooling table of one sample at the preset's sizes (:func:`bev_speed.problem`: seven
    cameras, the paper's depth bins and grid): built on the host in one thread, as a loader worker builds it
    (``data.pooling_tables: loader``), its bytes and its pinned, non-blocking copy to the device; then built on the
    device, as the encoder's table cache does on a miss (``data.pooling_tables: model``). The two must put the same
    number of lift samples in every voxel."""
    import torch

    import bev_speed
    from topomask.model.bev import build_pooling_table

    device, host = torch.device(args.device), torch.device("cpu")
    p = bev_speed.problem(sizes.bev_size, host)
    sizes_of = (p["image_hw"], p["feature_hw"])
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    host_s, table = best_of(lambda: build_pooling_table(p["K"], p["E"], *sizes_of, p["depths"], p["grid"]),
                            sizes.bev_repeats, host)
    torch.set_num_threads(threads)
    pinned = table.pin_memory() if device.type == "cuda" else table
    copy_s, _ = best_of(lambda: pinned.to(device, non_blocking=True), sizes.bev_repeats, device)
    K, E, depths = (p[k].to(device) for k in ("K", "E", "depths"))
    device_s, on_device = best_of(lambda: build_pooling_table(K, E, *sizes_of, depths, p["grid"]), sizes.bev_repeats,
                                  device)
    per_voxel = [torch.diff(t.voxel_ptr.to(host, torch.int64)) for t in (table, on_device)]
    moved = int((per_voxel[0] - per_voxel[1]).abs().sum()) / max(table.num_samples, 1)
    what = (f"{sizes.bev_size} size, 7 cameras ({p['source']}), {p['image_hw'][1]}x{p['image_hw'][0]} px input, "
            f"{table.num_depth} depth bins, {table.num_samples:,} lift samples; best of {sizes.bev_repeats}")
    return [row("pool_table", "host build, 1 thread", 1000 * host_s, "ms",
                "paper: 121 ms on a 2-core AMD EPYC; a worker has 111 ms a sample at 9 samples/s",
                note=what),
            row("pool_table", "table size", table.nbytes() / 2**20, "MiB", "9-12 MiB (paper; docs/cluster.md)",
                note="index tensors, int32"),
            row("pool_table", "pinned copy to the device", 1000 * copy_s, "ms",
                note="non_blocking, as Lightning moves a batch" if device.type == "cuda" else "n/a on CPU: no copy"),
            row("pool_table", "device build (a cache miss)", 1000 * device_s, "ms", note=f"on {device}"),
            row("pool_table", "device vs host: samples in another voxel", moved, "fraction",
                status="pass" if moved <= 1e-4 else "fail",
                note=f"{on_device.num_samples:,} vs {table.num_samples:,} samples; bound 1e-4")]


def eval_cache_section(args: argparse.Namespace, sizes: Sizes) -> list[dict[str, Any]]:
    """The raw-output cache the eval reads (:mod:`topomask.harness.raw_cache`): one batch of the recipe's
    ``predict_step`` on the device through the :class:`FrameWriter` (device-to-host copy and packing, ms and bytes a
    frame; random weights put every pixel above ``min_prob``, so this is the dense bound), then frames of the
    paper's shapes at a trained model's density (``benchmarks/raw_cache_budget.py``: 8.6 % of query pixels at
    p >= 0.01, the densest trained CPU-recipe val frame) against the 2 MiB a frame budget."""
    import numpy as np
    import torch

    import raw_cache_budget
    import train_step
    from topomask.harness import stack
    from topomask.harness.raw_cache import write_cache
    from topomask.raster.grid import BevGrid

    device = torch.device(args.device)
    torch.manual_seed(0)
    module = stack.module(compose_config(sizes.recipe, "bda")).to(device).eval()
    batch_size = args.batch or sizes.batch
    batch = train_step.make_batch(module, batch_size, sizes.image_hw, 20, device)
    batch["keys"] = [("gpu_check", str(i)) for i in range(batch_size)]
    with torch.inference_mode(), torch.autocast(device.type, dtype=torch.bfloat16):
        predict_s, prediction = best_of(lambda: module.predict_step(batch, 0), 1, device)
    with tempfile.TemporaryDirectory(prefix="gpu_check_cache_") as tmp:
        start = time.perf_counter()
        write_cache(Path(tmp) / "predicted.frames", lambda writer: writer.add_batch(prediction))
        write_s = time.perf_counter() - start
        dense = (Path(tmp) / "predicted.frames").stat().st_size / batch_size
        rng, grid, frames = np.random.default_rng(0), BevGrid.paper(), sizes.cache_frames
        pool = [raw_cache_budget.paper_frame(rng, 100, grid, 0.086) for _ in range(min(frames, 4))]
        path = Path(tmp) / "trained_density.frames"
        write_cache(path, lambda writer: writer.add_batch({i: pool[i % len(pool)] for i in range(frames)}))
        sparse = path.stat().st_size / frames
    queries = prediction[batch["keys"][0]]["masks"].shape
    return [row("eval_cache", "predict_step, one batch", 1000 * predict_s / batch_size, "ms/frame",
                note=f"batch {batch_size}, bf16, inference_mode; masks {tuple(queries)} a frame"),
            row("eval_cache", "cache write (copy to host + pack)", 1000 * write_s / batch_size, "ms/frame"),
            row("eval_cache", "bytes a predicted frame, random weights", dense / 2**20, "MiB",
                note="dense bound: an untrained model's masks are ~0.5 everywhere"),
            row("eval_cache", "bytes a frame at a trained model's density", sparse / 2**20, "MiB", "2 MiB budget",
                status="pass" if sparse <= 2 * 2**20 else "fail",
                note=f"{frames} frames of 100 queries x {grid.height} x {grid.width}, 8.6 % of pixels >= 0.01")]


def data_path_section(args: argparse.Namespace, sizes: Sizes) -> list[dict[str, Any]]:
    """One loader worker on the training set of ``recipe=paper data=openlane_v2 te=on`` at real AV2 image sizes
    (``benchmarks/data_path.py``: a miniature release, seven ring cameras decoded and pre-processed, the TE front
    image, the loader's pooling tables, targets): samples a second and bytes a sample; then the photometric
    distortion on the device where the batch lands (``OpenLaneV2DataModule.on_after_batch_transfer``). The driver
    sets the rate beside ``train_te``'s measured step (:func:`feed_rows`)."""
    import torch

    import data_path
    from topomask.lit.datamodule import collate
    from topomask.lit.photometric import augment_batch

    device = torch.device(args.device)
    samples = sizes.data_samples
    with tempfile.TemporaryDirectory(prefix="gpu_check_data_") as tmp:
        torch.set_num_threads(1)
        cfg, train = data_path.training_dataset(Path(tmp), frames_per_segment=samples // 2 + 1)
        rate, nbytes, got = data_path.worker_rate(train, samples, seed=0)
    batches = [{k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in collate([s]).items()}
               for s in got[:samples]]
    augment_batch(batches[0])  # warm-up
    distort_s, _ = best_of(lambda: [augment_batch(b) for b in batches], 1, device)
    workers = int(cfg.data.num_workers)
    return [row("data_path", "samples/s, one worker", rate, "1/s", note=f"{samples} samples after the first, "
                f"{os.cpu_count()} CPUs here; data.num_workers {workers} a rank"),
            row("data_path", "bytes a sample", nbytes / 2**20, "MiB", "17.4 MiB (uint8 images + draws)"),
            row("data_path", "photometric distortion where the batch lands", 1000 * distort_s / samples, "ms/sample",
                note=f"on {device}")]


def feed_rows(rows: list[dict[str, Any]], tiny: bool) -> list[dict[str, Any]]:
    """The data path beside the step: the samples a second ``train_te``'s measured step consumes and the loader
    workers a rank needs to make them at ``data_path``'s per-worker rate (``[]`` unless both sections passed).
    With ``tiny`` the step is the tiny recipe's and the data path the paper's: a check of the plumbing only."""
    step = [r for r in rows if r["section"] == "train_te" and r["metric"].startswith("train step, batch ")
            and r["status"] == "pass"]
    worker = [r for r in rows if r["section"] == "data_path" and r["metric"] == "samples/s, one worker"]
    if not step or not worker:
        return []
    batch = int(step[0]["metric"].rsplit(" ", 1)[1])
    consumed = batch / (float(step[0]["value"]) / 1000)
    needed = consumed / float(worker[0]["value"])
    return [row("data_path", "samples/s the train_te step consumes", consumed, "1/s",
                "54.2 modelled (one H100 at 40 % of bf16 peak, docs/measurements/data-path.md)",
                note=f"batch {batch} over its measured step" + ("; --tiny: the tiny recipe's step" if tiny else "")),
            row("data_path", "workers a rank to keep up", math.ceil(needed), "",
                "data.num_workers: 6 (paper preset)", note=f"{needed:.1f} at one worker's measured rate")]


def evaluator_section(args: argparse.Namespace, sizes: Sizes) -> list[dict[str, Any]]:
    """The OpenLane-V2 evaluator on a synthetic Subset-A-like case: metrics in [0, 1], repeatable, ms / frame."""
    import evaluate_speed

    gt, pred = evaluate_speed.make_case(sizes.eval_frames)
    _, _, first = evaluate_speed.time_ours(gt, pred, workers=1, repeats=1)  # includes numba's JIT / cache load
    wall, _, second = evaluate_speed.time_ours(gt, pred, workers=1, repeats=1)
    values = {k: v for k, v in first.items() if isinstance(v, float)}
    bounded = bool(values) and all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in values.values())
    same, frames = first == second, first.get("frames")
    return [row("evaluator", "metrics in [0, 1], second run identical", f"{len(values)} metrics",
                status="pass" if bounded and same and frames == sizes.eval_frames else "fail",
                note=f"bounded: {bounded}, identical: {same}, frames {frames}; "
                     f"DET_l {values.get('DET_l', math.nan):.3f}"),
            row("evaluator", "evaluate, 1 process", 1000 * wall / sizes.eval_frames, "ms/frame",
                note=f"{sizes.eval_frames} frames, ~45 GT lanes / 150 predictions each")]


DDP_OVERRIDES = ("data=synthetic_tiny", "recipe=tiny", "sensor=camera", "trainer=ddp", "trainer.devices=2",
                 "trainer.accelerator=cpu", "trainer.plugins=[]", "trainer.sync_batchnorm=false",
                 "trainer.precision=32-true",
                 "trainer.max_steps=2", "checkpoint_every_n_steps=1", "trainer.enable_progress_bar=false",
                 "baselines.types=[]", "topology=v1.1", "output=bezier")


def rank_writes(audit_dir: Path) -> tuple[int, list[str]]:
    """(rank > 0 processes that started, the paths they wrote other than Hydra's own job log)."""
    started, writes = 0, []
    for log in sorted(audit_dir.glob("rank*.txt")):
        lines = log.read_text().splitlines()
        started += bool(lines) and lines[0] == "started"
        for line in lines[1:]:
            event, _, path = line.partition(" ")
            hydra_own = Path(path).name.endswith("_ddp_process_1.log") or (event == "os.mkdir" and "/hydra/" in path)
            if not hydra_own:
                writes.append(f"{log.stem}: {event} {path}")
    return started, writes


def launch_ddp(root: Path, watched: Path) -> subprocess.CompletedProcess:
    """``python -m topomask.run`` with :data:`DDP_OVERRIDES` in ``root`` (runs in ``root/runs``, cache in
    ``root/cache``); the audit hook logs what rank 1 writes under ``watched`` into ``root/audit``."""
    audit = root / "audit"
    audit.mkdir(exist_ok=True)
    env = dict(os.environ, TOPOMASK_RUNS=str(root / "runs"), TOPOMASK_CACHE=str(root / "cache"),
               GPU_CHECK_AUDIT_ROOT=str(watched), GPU_CHECK_AUDIT_LOG=str(audit), OMP_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join(p for p in (str(HERE / "rank_audit"), *EXTRA_PATH,
                                                      os.environ.get("PYTHONPATH")) if p))
    return subprocess.run([sys.executable, "-m", "topomask.run", *DDP_OVERRIDES], cwd=root, env=env,
                          capture_output=True, text=True)


def ddp_section(args: argparse.Namespace, sizes: Sizes) -> list[dict[str, Any]]:
    """Two-rank gloo DDP run of the real harness; rank 1 must write nothing (see the module docstring)."""
    with tempfile.TemporaryDirectory(prefix="gpu_check_ddp_") as tmp:
        root = Path(tmp) if args.ddp_work is None else args.ddp_work
        root.mkdir(parents=True, exist_ok=True)
        start = time.perf_counter()
        proc = launch_ddp(root, root)
        seconds = time.perf_counter() - start
        started, writes = rank_writes(root / "audit")
        attempts = [json.loads(p.read_text()) for p in (root / "runs").glob("train/*/attempts.json")]
        records = [json.loads(p.read_text()) for p in (root / "runs").glob("train/*/final_metrics.json")]
    ran = proc.returncode == 0
    tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] if not ran else []
    return [row("ddp", "2-rank gloo run of python -m topomask.run", seconds, "s", status="pass" if ran else "fail",
                note=f"exit {proc.returncode}" + (f": {tail[0][:150]}" if tail else "")),
            row("ddp", "rank > 0 processes seen", started, status="pass" if started >= 1 else "fail"),
            row("ddp", "files rank > 0 wrote under runs/ or cache/", len(writes),
                status="pass" if not writes else "fail",
                note="; ".join(writes)[:300] or "only Hydra's own job log"),
            row("ddp", "attempts / records / steps", f"{[len(a) for a in attempts]} / {len(records)} / "
                f"{[r.get('steps') for r in records]}",
                status="pass" if [len(a) for a in attempts] == [1] and [r.get("steps") for r in records] == [2]
                else "fail", note="expected [1] / 1 / [2]")]


SECTION_FUNCTIONS: dict[str, Callable[[argparse.Namespace, Sizes], list[dict[str, Any]]]] = {
    "cuda": cuda_section, "train_te": te_train_section, "data_path": data_path_section,
    "eval_cache": eval_cache_section, "pool_table": pool_table_section, "train_ma": train_section,
    "train_bda": train_section, "bev_pool": bev_pool_section, "evaluator": evaluator_section, "ddp": ddp_section}


# ---------------------------------------------------------------------------------------------------- driver


def worker_argv(section: str, args: argparse.Namespace) -> list[str]:
    argv = [sys.executable, str(Path(__file__).resolve()), "--worker", section, "--device", args.device]
    if args.tiny:
        argv.append("--tiny")
    if args.batch:
        argv += ["--batch", str(args.batch)]
    if args.ddp_work is not None:
        argv += ["--ddp-work", str(args.ddp_work)]
    return argv


def run_section(section: str, args: argparse.Namespace, timeout: float) -> list[dict[str, Any]]:
    """The rows of ``section`` from a child process given ``timeout`` seconds, or one ``fail`` row (timeout,
    crash, no rows)."""
    if timeout <= 0:
        return [row(section, "section", "skipped", status="fail", note=f"--budget of {args.budget:.0f} s spent")]
    start = time.perf_counter()
    proc = subprocess.Popen(worker_argv(section, args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)  # the child and everything it started (DDP ranks)
        proc.communicate()
        return [row(section, "section", "timeout", "s", status="fail", note=f"killed after {timeout:.0f} s")]
    seconds = time.perf_counter() - start
    tagged = [line for line in out.splitlines() if line.startswith(ROWS_TAG)]
    if proc.returncode != 0 or not tagged:
        last = (err or out).strip().splitlines()[-3:]
        return [row(section, "section", "crashed", status="fail", note=f"exit {proc.returncode}: " + " | ".join(last))]
    rows = json.loads(tagged[-1][len(ROWS_TAG):])
    return [*rows, row(section, "section wall time", seconds, "s", note="child process, imports included")]


def table(rows: list[dict[str, Any]]) -> Any:
    import pandas as pd

    frame = pd.DataFrame(rows, columns=list(COLUMNS))
    frame["value"] = [f"{v:.4g}" if isinstance(v, float) else str(v) for v in frame["value"]]
    return frame


def render(frame: Any) -> str:
    """Markdown when ``tabulate`` is installed (pandas' ``to_markdown`` needs it), else plain text."""
    try:
        import tabulate  # noqa: F401
    except ImportError:
        return frame.to_string(index=False)
    return frame.to_markdown(index=False)


def write_out(frame: Any, path: Path) -> None:
    """The table as CSV or JSON (by ``path``'s suffix), written atomically (temporary file + rename)."""
    from topomask.io import write_bytes_atomic

    if path.suffix == ".csv":
        data = frame.to_csv(index=False).encode()
    elif path.suffix == ".json":
        data = (frame.to_json(orient="records", indent=1) + "\n").encode()
    else:
        raise SystemExit(f"--out: expected a .csv or .json file name, got {str(path)!r}")
    write_bytes_atomic(path, data)


def parse_sections(text: str) -> list[str]:
    names = [s.strip() for s in text.split(",") if s.strip()]
    unknown = [s for s in names if s not in SECTIONS]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"--sections: unknown {unknown or 'empty list'}; choose from {SECTIONS}")
    return names


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--device", default="cuda", help="cuda (the GPU check) or cpu")
    parser.add_argument("--tiny", action="store_true",
                        help="small sizes (recipe=tiny, batch 1, one timed step, few frames)")
    parser.add_argument("--sections", type=parse_sections, default=list(SECTIONS),
                        help=f"comma-separated subset of {','.join(SECTIONS)}")
    parser.add_argument("--timeout", type=float, default=None,
                        help="seconds per section (default 150; --tiny: 120)")
    parser.add_argument("--budget", type=float, default=None,
                        help="seconds for all sections together, each getting min(--timeout, what is left) "
                             "(default 300: a lent device's 15 minutes hold its start, a run and a rerun; --tiny: "
                             "900)")
    parser.add_argument("--batch", type=int, default=None, help="training / decoder batch (default 8; --tiny: 1)")
    parser.add_argument("--out", type=Path, default=None, help="also write the table to FILE (.csv or .json)")
    parser.add_argument("--ddp-work", type=Path, default=None,
                        help="the ddp section's folder (runs/, cache/, audit/), kept (default: a temporary one)")
    parser.add_argument("--worker", choices=SECTIONS, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.device not in ("cpu", "cuda") and not args.device.startswith("cuda:"):
        parser.error(f"--device: expected cpu, cuda or cuda:N, got {args.device!r}")
    if args.batch is not None and args.batch < 1:
        parser.error(f"--batch: expected a positive integer, got {args.batch}")
    if args.out is not None and args.out.suffix not in (".csv", ".json"):
        parser.error(f"--out: expected a .csv or .json file name, got {str(args.out)!r}")
    args.timeout = args.timeout or (120.0 if args.tiny else 150.0)
    args.budget = args.budget or (900.0 if args.tiny else 300.0)
    if args.timeout <= 0 or args.budget <= 0:
        parser.error(f"--timeout / --budget: expected positive seconds, got {args.timeout} / {args.budget}")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    sizes = TINY if args.tiny else FULL
    if args.worker:
        print(ROWS_TAG + json.dumps(SECTION_FUNCTIONS[args.worker](args, sizes)), flush=True)
        return 0
    start = time.perf_counter()
    print(f"# gpu_check: device {args.device}, {'tiny (CPU fallback) sizes' if args.tiny else 'paper sizes'}, "
          f"sections {','.join(args.sections)}; BEV encoders built with bev.weights=null (random ResNet weights: "
          f"no ImageNet download on an offline machine)\n", flush=True)
    rows = []
    for section in args.sections:
        left = args.budget - (time.perf_counter() - start)
        section_rows = run_section(section, args, min(args.timeout, left))
        if section == "data_path":
            section_rows += feed_rows([*rows, *section_rows], args.tiny)
        rows += section_rows
        print(render(table(section_rows)) + "\n", flush=True)
        if args.out is not None:  # what is measured so far survives a kill
            write_out(table(rows), args.out)
    frame = table(rows)
    failed = int((frame["status"] == "fail").sum())
    print(render(frame))
    print(f"\ngpu_check: {failed} failed of {len(frame)} rows in {time.perf_counter() - start:.0f} s", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
