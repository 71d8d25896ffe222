"""Seconds per training step of tiny TopoMaskV3 with the traffic-element branch on and off, in one run.

Both modules (``model=tiny_recipe bev=resnet18``, BDA + ML1M, ``te=on`` at its tiny size with DN on, and ``te=off``)
train on the same batch of 2 keyframes of the tiny synthetic world with traffic elements (seed 4, the overfit
check's frames): forward, loss, backward and the AdamW step, ``--warmup`` untimed steps, then the median of ``--steps``
timed ones. Prints both and the ratio on ``torch`` with ``--threads`` threads (1 = the CPU tests' setting).

Example::

    python benchmarks/te_step.py --steps 10
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

from topomask.gt.build import build_dataset
from topomask.gt.formats import read_collection
from topomask.harness.resolvers import CONF_DIR
from topomask.lit.datamodule import OpenLaneV2DataModule, collate
from topomask.lit.factory import module_from_config
from topomask.lit.optim import build_optimizer, te_parameter_groups
from topomask.model.bev import IMAGE_PREPROCESS
from topomask.synth.config import make_config
from topomask.synth.world import generate_world


def load(group: str, name: str) -> dict:
    return OmegaConf.to_container(OmegaConf.load(CONF_DIR / group / f"{name}.yaml"))


def step_seconds(te: str, frames: dict, world: Path, steps: int, warmup: int) -> float:
    """Median wall seconds of one optimisation step with ``te`` (``on`` | ``off``)."""
    torch.manual_seed(0)
    cfg = {"model": load("model", "tiny_recipe"), "attention": load("attention", "bda"),
           "matcher": load("matcher", "ml1m"), "heads": load("heads", "default"), "bev": {"preset": "tiny"},
           "sensor": {"use_lidar": False}, "te": load("te", te)}
    module = module_from_config(cfg).train()
    dm = OpenLaneV2DataModule(frames, frames, world, module.bev_encoder.grid, IMAGE_PREPROCESS["tiny"], batch_size=2,
                              traffic_elements=te == "on")
    dm.setup("fit")
    batch = collate([dm.datasets["train"][i] for i in range(len(frames))])
    extra = None if module.te_branch is None else te_parameter_groups(module.te_branch, module.optim.lr)
    optimizer = build_optimizer(module.bev_encoder, torch.nn.ModuleList([module.decoder, module.criterion]),
                                module.optim, extra_groups=extra)
    times = []
    for i in range(warmup + steps):
        start = time.perf_counter()
        optimizer.zero_grad()
        module.compute_losses(batch)[1]["loss"].backward()
        optimizer.step()
        if i >= warmup:
            times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--work", type=Path, default=Path(".cache/te_step"), help="GT folder")
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    world = generate_world(make_config("tiny", seed=4, workers=1, traffic_elements=True), None, progress=False)
    train = read_collection(build_dataset(world, args.work / "gt", "r50", "original", workers=1,
                                          progress=False).collections["train"])
    keys = [k for k in sorted(train) if len(train[k]["annotation"]["traffic_element"])][:2]
    frames = {k: train[k] for k in keys}
    off = step_seconds("off", frames, world, args.steps, args.warmup)
    on = step_seconds("on", frames, world, args.steps, args.warmup)
    print(f"tiny training step, batch 2, {args.threads} thread(s), median of {args.steps}: te=off {off:.3f} s, "
          f"te=on {on:.3f} s, ratio on/off {on / off:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
