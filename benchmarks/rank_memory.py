"""Host memory of one training rank at the paper preset, measured on CPU, and the SLURM node request it implies.

What a GPU rank holds in host memory, apart from its CUDA context (not measurable here: `benchmarks/gpu_check.py`
prints it on a GPU machine):

* the rank process itself: Python, torch, Lightning, the Hydra config, the frame collections, and the paper model
  built on the host before it moves to the GPU (``recipe=paper``: ResNet-50 BEV encoder, 200-query decoder, with
  ``te=on`` the traffic-element branch's second ResNet-50);
* its ``data.num_workers`` DataLoader workers (forked: the pages they share with the rank are counted once, by
  proportional set size, PSS, from ``/proc/<pid>/smaps_rollup``);
* the batches in flight in ``/dev/shm`` (``num_workers x prefetch_factor`` batches, uint8 images).

The script builds a miniature OpenLane-V2 release at the real AV2 image sizes (``tests/olv2_release.py``, once, under
``--work``), composes ``recipe=paper data=openlane_v2`` exactly as ``python -m topomask.run`` does, builds the paper
module on the host, then iterates ``--batches`` training batches at the per-rank batch of an 8-GPU node
(``data.global_batch_size=1``, one sample per rank, as the paper) while a sampler thread reads the memory of the
process tree and of ``/dev/shm`` every 50 ms. It prints the peaks, the node request for ``--ranks`` ranks (today's
``conf/launcher/submitit_slurm.yaml`` beside the measured need) and ``RANK_MEMORY_RESULT <json>``.

Example::

    python benchmarks/rank_memory.py --work .cache/rank_memory --workers 8 --batches 32
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # tests.olv2_release: the miniature release writer

RESULT_TAG = "RANK_MEMORY_RESULT "
GIB = 2**30


def _rollup(pid: int) -> dict[str, int]:
    """``Rss`` and ``Pss`` of ``pid`` in bytes (``/proc/<pid>/smaps_rollup``); empty when it has exited."""
    try:
        text = Path(f"/proc/{pid}/smaps_rollup").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return {}
    fields = {}
    for line in text.splitlines():
        name, _, rest = line.partition(":")
        if name in ("Rss", "Pss"):
            fields[name.lower()] = int(rest.split()[0]) * 1024
    return fields


def _children(pid: int) -> list[int]:
    kids = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            kids += [int(p) for p in (task / "children").read_text().split()]
        except FileNotFoundError:
            continue
    return kids


def _shm_used() -> int:
    stat = os.statvfs("/dev/shm")
    return (stat.f_blocks - stat.f_bfree) * stat.f_frsize


class MemorySampler(threading.Thread):
    """Samples the rank's PSS, its workers' summed PSS and ``/dev/shm`` use; keeps the peaks (bytes)."""

    def __init__(self, interval_s: float = 0.05) -> None:
        super().__init__(daemon=True)
        self.interval_s, self.stop = interval_s, threading.Event()
        self.shm_base = _shm_used()
        self.peak = {"rank_pss": 0, "workers_pss": 0, "shm": 0, "total": 0, "workers": 0}

    def sample(self) -> None:
        me = os.getpid()
        rank = _rollup(me).get("pss", 0)
        kids = _children(me)
        workers = sum(_rollup(k).get("pss", 0) for k in kids)
        shm = max(0, _shm_used() - self.shm_base)
        now = {"rank_pss": rank, "workers_pss": workers, "shm": shm, "total": rank + workers + shm,
               "workers": len(kids)}
        self.peak = {k: max(v, now[k]) for k, v in self.peak.items()}

    def run(self) -> None:
        while not self.stop.is_set():
            self.sample()
            time.sleep(self.interval_s)


def _release(work: Path, frames_per_segment: int) -> Path:
    from tests.olv2_release import build_release

    root = work / "release"
    if not (root / "data_dict_subset_A.json").is_file():
        build_release(root, frames_per_segment=frames_per_segment, image_scale=1.0)
    return root


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--work", type=Path, default=Path(".cache/rank_memory"))
    parser.add_argument("--workers", type=int, default=8, help="data.num_workers (the paper recipe's 8)")
    parser.add_argument("--batches", type=int, default=32)
    parser.add_argument("--frames-per-segment", type=int, default=8)
    parser.add_argument("--te", default="auto", choices=["auto", "on", "off"])
    parser.add_argument("--ranks", type=int, default=8, help="ranks (GPUs) per node")
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    root = _release(args.work, args.frames_per_segment)

    import torch
    from hydra import compose

    from topomask.harness.pipeline import builder
    from topomask.harness.sweeps import compose_cell, composer
    from topomask.harness.tasks import prepare

    torch.set_num_threads(1)
    overrides = ["recipe=paper", "data=openlane_v2", f"data.root={root}", "bev.weights=null", f"te={args.te}",
                 "trainer=tiny_recipe", "data.global_batch_size=1", f"data.num_workers={args.workers}",
                 f"paths.runs_dir={args.work / 'runs'}", f"paths.cache_dir={args.work / 'cache'}"]
    with composer():
        cfg = compose_cell(overrides).cfg
    sampler = MemorySampler()
    sampler.start()
    prepare(cfg, overrides)
    after_prepare = _rollup(os.getpid())["pss"]
    from topomask.gt import read_collection
    from topomask.harness.stack import dataset

    train_file = Path(dataset(cfg)["train"])
    train_frames = len(read_collection(train_file))
    module = builder(cfg, "module")(cfg)
    params = sum(p.numel() * p.element_size() for p in module.parameters())
    after_module = _rollup(os.getpid())["pss"]
    datamodule = builder(cfg, "datamodule")(cfg)
    loader = datamodule.train_dataloader()
    start = time.perf_counter()
    sample_bytes = 0
    for index, batch in enumerate(loader):
        sample_bytes = max(sample_bytes, sum(t.numel() * t.element_size() for t in batch.values()
                                             if isinstance(t, torch.Tensor)))
        if index + 1 >= args.batches:
            break
    load_s = time.perf_counter() - start
    sampler.sample()
    sampler.stop.set()
    peak = sampler.peak
    need_gb = peak["total"] * args.ranks / GIB
    result = {"workers": args.workers, "batches": args.batches, "te": bool(cfg.te.get("enabled", False)),
              "params_bytes": params, "rank_pss_after_prepare": after_prepare, "rank_pss_after_module": after_module,
              "peak": peak, "batch_tensor_bytes": sample_bytes, "load_s_per_batch": load_s / args.batches,
              "node_need_gb_without_cuda": need_gb, "train_frames": train_frames,
              "train_collection_bytes_per_frame": train_file.stat().st_size / train_frames}
    print(f"paper preset, data.num_workers={args.workers}, per-rank batch 1, TE {'on' if result['te'] else 'off'}: "
          f"{args.batches} batches in {load_s:.1f} s")
    print(f"  rank process PSS: {after_prepare / GIB:.2f} GiB after prepare, {after_module / GIB:.2f} GiB with the "
          f"model on the host ({params / GIB:.2f} GiB of parameters), peak {peak['rank_pss'] / GIB:.2f} GiB")
    print(f"  {peak['workers']} workers, PSS summed: peak {peak['workers_pss'] / GIB:.2f} GiB; /dev/shm peak "
          f"{peak['shm'] / GIB:.2f} GiB (one batch's tensors: {sample_bytes / 2**20:.0f} MiB)")
    print(f"  training collection: {result['train_collection_bytes_per_frame'] / 1e3:.0f} kB a frame on disk "
          f"({train_frames} frames; held by the rank, shared with its workers)")
    print(f"  one rank, peak total: {peak['total'] / GIB:.2f} GiB; {args.ranks} ranks: {need_gb:.1f} GiB before "
          f"CUDA contexts")
    with composer():
        launcher_cfg = compose(config_name="run", return_hydra_config=True, overrides=[
            "trainer=ddp", "launcher=submitit_slurm", "data=openlane_v2", f"data.root={root}",
            f"trainer.devices={args.ranks}", f"data.num_workers={args.workers}"])
    model = launcher_cfg.slurm_memory
    measured_node = args.ranks * (peak["total"] / GIB + model.collection_gib + model.cuda_context_gib) + model.eval_gib
    result["launcher"] = {"mem_gb": int(launcher_cfg.hydra.launcher.mem_gb),
                          "cpus_per_task": int(launcher_cfg.hydra.launcher.cpus_per_task),
                          "measured_node_gib": measured_node}
    print(f"  node of {args.ranks} ranks: measured {measured_node:.1f} GiB with the launcher's collection, CUDA "
          f"context and eval budgets; conf/launcher/submitit_slurm.yaml asks mem_gb {result['launcher']['mem_gb']} "
          f"(x{result['launcher']['mem_gb'] / measured_node:.2f}), cpus_per_task "
          f"{result['launcher']['cpus_per_task']} (64 GB and 8 CPUs for 8 workers before)")
    print(RESULT_TAG + json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
