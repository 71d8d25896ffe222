"""Overfit check of the traffic-element branch: tiny TopoMaskV3 with ``te=on`` trained on 2 synthetic keyframes.

End to end on CPU: the ``tiny`` synthetic world with traffic elements (``make_config(..., traffic_elements=True)``)
-> OpenLane-V2 ground truth (r50, original split; ``annotation.traffic_element`` / ``topology_lcte``) -> the two
training keyframes (consecutive ones of one log when possible) with the most lane-TE links among those with at
most ``--max-lanes`` centerlines -> ``model=tiny bev=tiny te=on`` trained by a Lightning Trainer on those two
frames (batch 2) -> every ``--eval-every`` steps the validation scorer writes the ``mask`` predictions
(:mod:`topomask.lit.predictions`, traffic elements included) and scores them with ``topomask.metrics`` (v1.1)
on the same two frames. Training stops once ``DET_t >= --det-t`` and ``TOP_lt >= --top-lt``, or after
``--max-steps``; exits 1 when the targets were not reached. The last line, ``OVERFIT_TE_RESULT <json>``, holds the
step count, the training time and the metrics for ``tests/lit/test_te_overfit.py``.

Example::

    python benchmarks/overfit_te_tiny.py --work .cache/overfit_te_tiny --max-steps 600
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import lightning.pytorch as pl
import torch
from omegaconf import OmegaConf

from _overfit_stop import StopWhenFitted, add_optim_arguments, apply_optim_arguments, overfit_trainer
from topomask.gt.build import build_dataset
from topomask.gt.formats import read_collection, subsample_lines
from topomask.harness.resolvers import CONF_DIR
from topomask.lit.datamodule import OpenLaneV2DataModule
from topomask.lit.factory import module_from_config
from topomask.lit.validation import ValidationScorer
from topomask.model.bev import IMAGE_PREPROCESS
from topomask.synth.config import make_config
from topomask.synth.world import generate_world

METRICS = ("DET_l", "TOP_ll", "DET_t", "TOP_lt", "OLS")
RESULT_TAG = "OVERFIT_TE_RESULT "


def linked_pair(frames: dict, max_lanes: int) -> list:
    """Two training keyframes with lane-TE links, each with at most ``max_lanes`` centerlines: the consecutive pair
    of one log with the most links if there is one, else the two frames with the most links (ties: key order)."""
    ann = {k: f["annotation"] for k, f in frames.items()}
    links = {k: int(a["topology_lcte"].sum()) for k, a in ann.items()
             if len(a["lane_centerline"]) <= max_lanes and len(a["traffic_element"]) > 0}
    linked = sorted(k for k, n in links.items() if n > 0)
    if len(linked) < 2:
        raise ValueError(f"fewer than two keyframes with lane-TE links and at most {max_lanes} centerlines")
    keys = sorted(frames)
    pairs = [(a, b) for a, b in itertools.pairwise(keys) if a[1] == b[1] and a in linked and b in linked]
    if pairs:
        return list(max(pairs, key=lambda p: links[p[0]] + links[p[1]]))
    return sorted(sorted(linked, key=lambda k: -links[k])[:2])


def load(group: str, name: str) -> dict:
    return OmegaConf.to_container(OmegaConf.load(CONF_DIR / group / f"{name}.yaml"))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--work", type=Path, default=Path(".cache/overfit_te_tiny"), help="GT folder")
    parser.add_argument("--world-seed", type=int, default=4,
                        help="tiny world seed (4: a log with consecutive keyframes of 12 lanes and 2 linked TEs)")
    parser.add_argument("--max-steps", type=int, default=600)
    parser.add_argument("--eval-every", type=int, default=50)
    parser.add_argument("--det-t", type=float, default=0.9)
    parser.add_argument("--top-lt", type=float, default=0.8)
    parser.add_argument("--dn", choices=["on", "off"], default="on", help="DN-DETR denoising queries")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-lanes", type=int, default=12, help="centerlines per keyframe at most (20 queries)")
    add_optim_arguments(parser)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    world = generate_world(make_config("tiny", seed=args.world_seed, workers=1, traffic_elements=True), None,
                           progress=False)
    dataset = build_dataset(world, args.work / "gt", "r50", "original", workers=1, progress=False)
    train = read_collection(dataset.collections["train"])
    keys = linked_pair(train, args.max_lanes)
    frames = {k: train[k] for k in keys}
    gt = {k: subsample_lines(train[k], 20) for k in keys}
    print(f"data ready in {time.perf_counter() - t0:.1f} s: frames {keys}, lanes "
          f"{[len(f['annotation']['lane_centerline']) for f in frames.values()]}, TEs "
          f"{[len(f['annotation']['traffic_element']) for f in frames.values()]}, lane-TE links "
          f"{[int(f['annotation']['topology_lcte'].sum()) for f in frames.values()]}", flush=True)

    pl.seed_everything(args.seed, workers=True, verbose=False)
    te = load("te", "on")
    te["dn"]["enabled"] = args.dn == "on"
    model = apply_optim_arguments(load("model", "tiny"), args)
    cfg = {"model": model, "attention": load("attention", "bda"), "matcher": load("matcher", "ml1m"),
           "heads": load("heads", "default"), "bev": {"preset": "tiny"}, "sensor": {"use_lidar": False}, "te": te}
    module = module_from_config(cfg)
    grid = module.bev_encoder.grid
    module.val_scorer = ValidationScorer(gt, grid, output_types=("mask",), decode=load("decode", "default"),
                                         topology_modes=("v1.1",))
    dm = OpenLaneV2DataModule(frames, frames, world, grid, IMAGE_PREPROCESS["tiny"], batch_size=2, seed=args.seed,
                              traffic_elements=True)
    stopper = StopWhenFitted({"mask/v1.1/DET_t": args.det_t, "mask/v1.1/TOP_lt": args.top_lt},
                             shown=[f"mask/v1.1/{name}" for name in METRICS])
    trainer = overfit_trainer(args.max_steps, args.eval_every, stopper)
    trainer.fit(module, datamodule=dm)
    steps, elapsed, metrics = stopper.history[-1]
    scores = {name: metrics.get(f"mask/v1.1/{name}", float("nan")) for name in METRICS}
    print(f"\nte=on dn={args.dn}: {'REACHED' if stopper.reached_at else 'NOT reached'} DET_t >= {args.det_t} and "
          f"TOP_lt >= {args.top_lt} after {steps} steps, {elapsed:.0f} s training")
    print("  mask " + "  ".join(f"{name} {scores[name]:.3f}" for name in METRICS))
    print(RESULT_TAG + json.dumps({"reached": stopper.reached_at is not None, "steps": steps,
                                   "train_s": round(elapsed, 1), "frames": [list(map(str, k)) for k in keys],
                                   "v1.1": {"mask": scores}}))
    return 0 if stopper.reached_at else 1


if __name__ == "__main__":
    sys.exit(main())
