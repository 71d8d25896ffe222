"""The training data path at the paper preset: samples a loader worker makes per second and the bytes it ships,
float32 images distorted in the worker (before) against uint8 images with their draws (ours), next to the rate one
H100 consumes.

Both run the real ``recipe=paper data=openlane_v2 te=on`` training dataset (seven AV2 ring cameras at their real
sizes, JPEG decode, the paper's pre-processing, the loader-built pooling tables, the TE front image, targets) of a
miniature release written by ``tests/olv2_release.py`` under ``--work``, through a ``DataLoader`` with one worker, so
the rate is a worker's. *Before* is the same dataset with the photometric distortion and the float conversion done in
the worker, as the loader did until the draws were split from the pixels (``float32`` tensors through shared memory);
*ours* ships ``uint8`` images and ``(N, 8)`` draws and distorts where the batch lands (timed separately below: on a
GPU it runs there as tensor operations).

The rate one H100 needs: the floating-point operations of one training step of the paper model at batch 1 (counted by
``torch.utils.flop_counter.FlopCounterMode`` on this CPU, at the real image sizes, TE on) over the H100 SXM's dense
bf16 peak (989 TFLOP/s) at ``--mfu`` of it, i.e. the modelled step time, and 1 sample per step per GPU (the paper's
8 GPUs x 1; one GPU at batch 8 needs the same samples per second). With ``data.num_workers`` workers a rank, each must
make ``rate / num_workers`` samples a second. The worker rate is this machine's core, not a GPU node's: say where it
was measured.

Example::

    python benchmarks/data_path.py --work .cache/data_path --samples 15
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # tests.olv2_release: the miniature release writer

RESULT_TAG = "DATA_PATH_RESULT "
H100_BF16_DENSE_FLOPS = 989e12  # H100 SXM5, dense bf16 tensor-core peak (NVIDIA's datasheet: 1979 TFLOP/s sparse)
MIB = 2**20


def _release(work: Path, frames_per_segment: int) -> Path:
    from tests.olv2_release import build_release

    root = work / "release"
    if not (root / "data_dict_subset_A.json").is_file():
        build_release(root, frames_per_segment=frames_per_segment, traffic_elements=3)
    return root


def training_dataset(work: Path, frames_per_segment: int) -> tuple[Any, Any]:
    """``(job config, training dataset)`` of ``recipe=paper data=openlane_v2 te=on bev.weights=null`` (batch 1) on
    the miniature release under ``work/release`` (written if absent), prepared and set up as a training job does."""
    from topomask.harness.pipeline import builder
    from topomask.harness.sweeps import compose_cell, composer
    from topomask.harness.tasks import prepare

    work.mkdir(parents=True, exist_ok=True)
    root = _release(work, frames_per_segment)
    overrides = ["recipe=paper", "data=openlane_v2", f"data.root={root}", "bev.weights=null", "te=on",
                 "trainer=tiny_recipe", "data.global_batch_size=1", f"paths.runs_dir={work / 'runs'}",
                 f"paths.cache_dir={work / 'cache'}"]
    with composer():
        cfg = compose_cell(overrides).cfg
    prepare(cfg, overrides)
    datamodule = builder(cfg, "datamodule")(cfg)
    datamodule.setup("fit")
    return cfg, datamodule.datasets["train"]


class FloatInWorker:
    """The dataset as it was: the sample's distortion and ``/ 255`` applied in the worker, float32 images shipped."""

    def __init__(self, dataset: Any) -> None:
        self.dataset = dataset

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, item: Any) -> dict[str, Any]:
        from topomask.lit.datamodule import collate
        from topomask.lit.photometric import augment_batch

        sample = self.dataset[item]
        batch = augment_batch(collate([sample]))
        sample["images"], sample["te_image"] = batch["images"][0], batch["te_images"][0]
        for key in ("augment_draws", "image_windows", "te_augment_draw", "te_window"):
            sample.pop(key)
        return sample


def _tensor_bytes(value: Any) -> int:
    """Bytes of every tensor in a (nested) sample."""
    import torch

    if isinstance(value, torch.Tensor):
        return value.numel() * value.element_size()
    if isinstance(value, dict):
        return sum(_tensor_bytes(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return sum(_tensor_bytes(v) for v in value)
    return sum(_tensor_bytes(v) for v in getattr(value, "__dict__", {}).values())


def worker_rate(dataset: Any, samples: int, seed: int) -> tuple[float, int, list[dict[str, Any]]]:
    """``(samples per second, tensor bytes of one sample, the samples)`` through a one-worker DataLoader over
    ``samples + 1`` samples of one epoch (the first, which includes the worker's start, is not timed)."""
    import torch

    from topomask.lit.datamodule import EpochShuffleSampler, OneThreadWorkersLoader

    if len(dataset) < samples + 1:
        raise ValueError(f"--samples {samples} needs {samples + 1} training frames, the release has {len(dataset)}: "
                         f"raise --frames-per-segment (a new --work folder)")
    sampler = EpochShuffleSampler(dataset, num_replicas=1, rank=0, shuffle=True, seed=seed)
    loader = OneThreadWorkersLoader(dataset, batch_size=None, sampler=sampler, num_workers=1, prefetch_factor=2)
    got, start = [], 0.0
    for sample in loader:
        if not got:
            start = time.perf_counter()
        got.append(sample)
        if len(got) == samples + 1:
            break
    elapsed = time.perf_counter() - start
    return samples / elapsed, _tensor_bytes({k: v for k, v in got[0].items() if isinstance(v, torch.Tensor)}), got


def _step_flops(cfg: Any, sample: dict[str, Any]) -> float:
    """Floating-point operations of one training step (forward, losses, backward) of ``cfg``'s module at batch 1."""
    from torch.utils.flop_counter import FlopCounterMode

    from topomask.harness.pipeline import builder
    from topomask.lit.datamodule import collate
    from topomask.lit.photometric import augment_batch

    module = builder(cfg, "module")(cfg)
    module.train()
    batch = augment_batch(collate([sample]))
    counter = FlopCounterMode(display=False)
    with counter:
        _, losses = module.compute_losses(batch)
        losses["loss"].backward()
    return float(counter.get_total_flops())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--work", type=Path, default=Path(".cache/data_path"))
    parser.add_argument("--samples", type=int, default=12, help="timed samples per path")
    parser.add_argument("--frames-per-segment", type=int, default=8, help="2 training segments: 16 frames")
    parser.add_argument("--mfu", type=float, default=0.4, help="fraction of the bf16 peak a step reaches")
    parser.add_argument("--skip-flops", action="store_true", help="no FLOP count (the rate one H100 needs)")
    args = parser.parse_args()
    import torch

    from topomask.harness.machine import cpu_kind
    from topomask.lit.datamodule import collate
    from topomask.lit.photometric import augment_batch

    torch.set_num_threads(1)
    cfg, train = training_dataset(args.work, args.frames_per_segment)
    before_rate, before_bytes, _ = worker_rate(FloatInWorker(train), args.samples, seed=0)
    ours_rate, ours_bytes, ours_samples = worker_rate(train, args.samples, seed=0)
    start = time.perf_counter()
    for sample in ours_samples[: args.samples]:
        augment_batch(collate([sample]))
    distort_cpu_s = (time.perf_counter() - start) / args.samples
    workers = int(cfg.data.num_workers)
    result: dict[str, Any] = {
        "cpu_kind": cpu_kind(), "cpus": os.cpu_count(), "samples": args.samples, "workers_per_rank": workers,
        "before": {"samples_per_s_per_worker": before_rate, "bytes_per_sample": before_bytes},
        "ours": {"samples_per_s_per_worker": ours_rate, "bytes_per_sample": ours_bytes,
                 "distort_on_cpu_s_per_sample": distort_cpu_s},
    }
    print(f"paper preset training samples (7 ring cameras at AV2 sizes, TE on, loader pooling tables), one worker, "
          f"{args.samples} samples each, on a {os.cpu_count()}-core {result['cpu_kind']} CPU:")
    print(f"  before (float32, distorted in the worker): {before_rate:.2f} samples/s, "
          f"{before_bytes / MIB:.1f} MiB a sample")
    print(f"  ours   (uint8 + draws):                    {ours_rate:.2f} samples/s, {ours_bytes / MIB:.1f} MiB a "
          f"sample (x{ours_rate / before_rate:.2f} the rate, x{before_bytes / ours_bytes:.2f} fewer bytes)")
    print(f"  ours, the distortion where the batch lands (here the CPU): {distort_cpu_s * 1e3:.0f} ms a sample")
    if not args.skip_flops:
        flops = _step_flops(cfg, ours_samples[0])
        step_s = flops / (H100_BF16_DENSE_FLOPS * args.mfu)
        need = 1.0 / step_s
        result["h100"] = {"step_flops": flops, "mfu": args.mfu, "step_s": step_s, "samples_per_s": need,
                          "samples_per_s_per_worker": need / workers,
                          "samples_per_s_at_peak": H100_BF16_DENSE_FLOPS / flops}
        print(f"  one training step at batch 1: {flops / 1e12:.2f} TFLOP; one H100 at {args.mfu:.0%} of its bf16 "
              f"peak: {step_s * 1e3:.0f} ms a step, {need:.1f} samples/s, {need / workers:.2f} a worker with "
              f"{workers} workers a rank (at 100 % of peak: {H100_BF16_DENSE_FLOPS / flops:.1f} samples/s)")
        print(f"  one worker here makes x{ours_rate / (need / workers):.2f} the per-worker rate the H100 needs "
              f"(before: x{before_rate / (need / workers):.2f})")
    print(RESULT_TAG + json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
