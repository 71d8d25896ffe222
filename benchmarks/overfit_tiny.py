"""Overfit check: the tiny TopoMaskV3 trained on 2 synthetic keyframes must fit those keyframes.

End to end on CPU: the ``tiny`` synthetic world (``topomask.synth``) -> OpenLane-V2 ground truth (``topomask.gt``,
r50, original split) -> two training keyframes -> raster targets -> ``model=tiny_recipe bev=resnet18`` trained by a
Lightning Trainer on those two frames (batch 2) -> every ``--eval-every`` steps the validation scorer decodes the
``mask`` / ``bezier`` / ``fusion`` outputs and scores them on the same two frames (GT resampled to 11 points as
OpenLane-V2 validation GT). Training stops as soon as the ``--output`` path reaches ``DET_l >= --det`` and ``OLS_l
>= --ols`` (v1.1) and the Bezier output ``DET_l >= --bezier-det`` (BDA, the default attention, places its attention
on the Bezier head's control points, so that head must learn too), or after ``--max-steps``. Prints the step count,
wall time and the metrics; exits 1 when the targets were not reached.

Two worlds:

* ``--te off``: the seed-0 tiny world's two consecutive training keyframes with the most centerlines among those
  with at most ``--max-lanes`` (12) each, lanes only.
* ``--te on``: the traffic-element branch too (``te=on``, DAB-DETR with DN queries unless ``--dn off``): the seed-4
  tiny world with traffic elements, its two training keyframes (consecutive ones of one log when possible) with the
  most lane-TE links among those with at most ``--max-lanes`` centerlines (12 centerlines and 2 traffic elements
  each, 2 of them linked to lanes). The stop also waits for ``DET_t >= --det-t`` and ``TOP_lt >= --top-lt``.

Beside them it prints the constant-prediction baseline of the same two frames: the union of both frames' GT
centerlines (each with its frame's adjacency, confidence 1) predicted for each of them, scored the same way (DET_l
0.636 on the seed-0 pair). The last line, ``OVERFIT_RESULT <json>``, holds the outputs' and the baseline's v1.1
metrics for ``tests/lit/test_overfit.py``.

Example::

    python benchmarks/overfit_tiny.py --work .cache/overfit_tiny --max-steps 1500
    python benchmarks/overfit_tiny.py --te on --work .cache/overfit_te_tiny --max-steps 600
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
from scipy.linalg import block_diag

from _overfit_stop import StopWhenFitted, add_optim_arguments, apply_optim_arguments, overfit_trainer
from topomask.baselines import predictions, submission, to_eval_points
from topomask.gt.build import build_dataset
from topomask.gt.formats import read_collection, subsample_lines
from topomask.harness.resolvers import CONF_DIR
from topomask.lit.datamodule import OpenLaneV2DataModule
from topomask.lit.factory import module_from_config
from topomask.lit.validation import ValidationScorer
from topomask.metrics import evaluate
from topomask.model.bev import IMAGE_PREPROCESS
from topomask.synth.config import make_config
from topomask.synth.world import generate_world

METRICS = ("DET_l", "DET_l_ch", "TOP_ll", "OLS_l")
TE_METRICS = ("DET_t", "TOP_lt", "OLS")
RESULT_TAG = "OVERFIT_RESULT "


def busiest_pair(frames: dict, max_lanes: int) -> list:
    """The two consecutive keyframes of one segment with the most centerlines together, each with at most
    ``max_lanes`` (fewer than the model's queries, so every lane can be matched; ties: first in key order)."""
    count = lambda k: len(frames[k]["annotation"]["lane_centerline"])  # noqa: E731
    keys = sorted(frames)
    pairs = [(a, b) for a, b in itertools.pairwise(keys) if a[1] == b[1] and max(count(a), count(b)) <= max_lanes]
    if not pairs:
        raise ValueError(f"no two consecutive keyframes with at most {max_lanes} centerlines each")
    return list(max(pairs, key=lambda p: count(p[0]) + count(p[1])))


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


def union_baseline(frames: dict) -> dict[str, float]:
    """v1.1 metrics of the constant prediction "the union of all ``frames``' GT centerlines" for every frame
    (ego-frame lanes at the 11 evaluation points, each frame's own adjacency block, confidence 1), scored against
    the frames' GT at 11 points."""
    lanes, blocks = [], []
    for frame in frames.values():
        ann = frame["annotation"]
        lanes += [to_eval_points(item["points"]) for item in ann["lane_centerline"]]
        blocks.append(ann["topology_lclc"])
    prediction = predictions(lanes, block_diag(*blocks))
    gt = {key: subsample_lines(frame, 20) for key, frame in frames.items()}
    scores = evaluate(gt, submission({key: prediction for key in frames}, "constant (union of the frames' lanes)"))
    return {name: float(scores[name]) for name in METRICS}


def load(group: str, name: str) -> dict:
    return OmegaConf.to_container(OmegaConf.load(CONF_DIR / group / f"{name}.yaml"))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--work", type=Path, default=Path(".cache/overfit_tiny"), help="world + GT folder")
    parser.add_argument("--te", choices=["on", "off"], default="off",
                        help="the traffic-element branch too, on the seed-4 tiny world with traffic elements")
    parser.add_argument("--world-seed", type=int, default=None,
                        help="tiny world seed (default 0 lanes only, 4 with --te on: a log with consecutive "
                             "keyframes of 12 lanes and 2 linked TEs)")
    parser.add_argument("--attention", default="bda", choices=["ma", "bda"])
    parser.add_argument("--matcher", default="ml1m", choices=["mm", "ml1m"])
    parser.add_argument("--max-steps", type=int, default=1500)
    parser.add_argument("--eval-every", type=int, default=50)
    parser.add_argument("--output", default="mask", choices=["mask", "bezier", "fusion"])
    parser.add_argument("--det", type=float, default=0.9)
    parser.add_argument("--ols", type=float, default=0.8)
    parser.add_argument("--bezier-det", type=float, default=0.0,
                        help="the Bezier output's DET_l target as well (default 0: no Bezier target)")
    parser.add_argument("--det-t", type=float, default=0.9, help="the mask output's DET_t target (--te on)")
    parser.add_argument("--top-lt", type=float, default=0.8, help="the mask output's TOP_lt target (--te on)")
    parser.add_argument("--dn", choices=["on", "off"], default="on", help="DN-DETR denoising queries (--te on)")
    parser.add_argument("--te-lr-mult", type=float, default=None,
                        help="the TE branch's learning rate relative to --lr (--te on; default: conf/te/on.yaml's)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-lanes", type=int, default=12,
                        help="centerlines per keyframe at most (the tiny preset has 20 queries)")
    add_optim_arguments(parser)
    args = parser.parse_args()
    te_on = args.te == "on"
    world_seed = args.world_seed if args.world_seed is not None else (4 if te_on else 0)
    torch.set_num_threads(args.threads)
    t0 = time.perf_counter()
    world = generate_world(make_config("tiny", seed=world_seed, workers=1, traffic_elements=te_on),
                           args.work / "world", progress=False)
    dataset = build_dataset(world, args.work / "gt", "r50", "original", workers=1, progress=False)
    train = read_collection(dataset.collections["train"])
    keys = linked_pair(train, args.max_lanes) if te_on else busiest_pair(train, args.max_lanes)
    frames = {k: train[k] for k in keys}
    gt = {k: subsample_lines(train[k], 20) for k in keys}  # 201 -> 11 points, as validation GT
    counts = {"lanes": [len(f["annotation"]["lane_centerline"]) for f in frames.values()]}
    if te_on:
        counts["TEs"] = [len(f["annotation"]["traffic_element"]) for f in frames.values()]
        counts["lane-TE links"] = [int(f["annotation"]["topology_lcte"].sum()) for f in frames.values()]
    print(f"data ready in {time.perf_counter() - t0:.1f} s: frames {keys}, {counts}", flush=True)

    pl.seed_everything(args.seed, workers=True, verbose=False)
    model = apply_optim_arguments(load("model", "tiny_recipe"), args)
    cfg = {"model": model, "attention": load("attention", args.attention),
           "matcher": load("matcher", args.matcher), "heads": load("heads", "default"), "bev": {"preset": "tiny"},
           "sensor": {"use_lidar": False}}
    targets = {f"{args.output}/v1.1/DET_l": args.det, f"{args.output}/v1.1/OLS_l": args.ols,
               "bezier/v1.1/DET_l": args.bezier_det}
    if te_on:
        cfg["te"] = load("te", "on")
        cfg["te"]["dn"]["enabled"] = args.dn == "on"
        if args.te_lr_mult is not None:
            cfg["te"]["lr_mult"] = args.te_lr_mult
        targets.update({"mask/v1.1/DET_t": args.det_t, "mask/v1.1/TOP_lt": args.top_lt})
    module = module_from_config(cfg)
    grid = module.bev_encoder.grid
    module.val_scorer = ValidationScorer(gt, grid, decode=load("decode", "default"), topology_modes=("v1.1",))
    dm = OpenLaneV2DataModule(frames, frames, world, grid, IMAGE_PREPROCESS["tiny"], batch_size=2, seed=args.seed,
                              traffic_elements=te_on)
    shown = ("/DET_l", "/TOP_ll", "/OLS_l", *(("mask/v1.1/DET_t", "mask/v1.1/TOP_lt") if te_on else ()))
    stopper = StopWhenFitted(targets, shown=shown)
    trainer = overfit_trainer(args.max_steps, args.eval_every, stopper)
    trainer.fit(module, datamodule=dm)
    steps, elapsed, metrics = stopper.history[-1]
    names = METRICS + (TE_METRICS if te_on else ())
    scores = {output: {name: metrics.get(f"{output}/v1.1/{name}", float("nan")) for name in names}
              for output in ("mask", "bezier", "fusion")}
    scores["constant"] = union_baseline(frames)
    goal = " and ".join(f"{key} >= {value}" for key, value in targets.items())
    print(f"\n{args.attention}/{args.matcher} te={args.te}: {'REACHED' if stopper.reached_at else 'NOT reached'} "
          f"{goal} after {steps} steps, {elapsed:.0f} s training")
    for output, values in scores.items():
        print(f"  {output:8s} " + "  ".join(f"{name} {value:.3f}" for name, value in values.items()))
    print("  (constant: the union of both frames' lanes predicted for each)")
    print(RESULT_TAG + json.dumps({"reached": stopper.reached_at is not None, "steps": steps,
                                   "train_s": round(elapsed, 1), "frames": [list(map(str, k)) for k in keys],
                                   "v1.1": scores}))
    return 0 if stopper.reached_at else 1


if __name__ == "__main__":
    sys.exit(main())
