"""Runs the unmodified official devkit (openlanev2==2.1.0) inside its side venv (NumPy 1.23); executed by
benchmarks/evaluate_speed.py and tests/devkit.py, never imported by topomask. Each mode prints one JSON line::

    python _devkit_runner.py score GT.pkl PRED.pkl [--frames N] [--per-threshold]
                                  # DET_l, DET_t, TOP_ll, TOP_lt, OLS, DET_l_ch, timings (+ DET_l per threshold)
    python _devkit_runner.py check PRED.pkl                       # check_results: {"valid": bool}
    python _devkit_runner.py describe GT.pkl                      # how a GT pickle loads here
    python _devkit_runner.py collect ROOT DATA_DICT.json OUT_DIR  # the official pickles, as preprocess.py writes

Two adaptations, neither touching a metric:
* ortools 9.2 has no wheel for this Python, and only the devkit's 3D-lane F-score needs it, so a stub
  module is registered and the F-score is replaced by a constant (no TopoMask metric uses it; this
  makes the baseline *faster* than the real devkit, whose F-score is about half its run time).
* The TopoBDA / TopoMaskV3 authors' DET_l_ch is computed with the devkit's own functions, as their
  evaluate_v11 does: relaxed Chamfer matrix with the 3 m mask, AP at 0.5/1.0/1.5 m, no injection.

``score --per-threshold`` also returns ``DET_l_per_threshold`` (the AP at 1, 2 and 3 m, with the devkit's
``_mAP_over_threshold`` on the relaxed Fréchet matrix ``evaluate()`` builds, recomputed here because it is
not returned; that doubles the Fréchet time, and it counts in ``det_l_ch_s``).

``score --frames N`` scores the first N frames of the GT (in its dict order) and the same frames of the
submission: the devkit's pure-Python Frechet distance takes seconds per frame.

``collect`` calls ``openlanev2.centerline.preprocessing.collect`` per part of the data_dict JSON, as the
devkit's ``data/OpenLane-V2/preprocess.py`` does (``point_interval`` 1 for train, 20 otherwise; collection
name ``<json stem>_<part>``). ``collect`` writes ``<root>/<collection>.pkl``; to leave the release untouched
the collection name is OUT_DIR relative to ROOT, so the pickle lands in OUT_DIR.
"""

import argparse
import importlib
import json
import os
import sys
import time
import types
from pathlib import Path

stub = types.ModuleType("ortools.graph.pywrapgraph")
graph = types.ModuleType("ortools.graph")
graph.pywrapgraph = stub
ortools = types.ModuleType("ortools")
ortools.graph = graph
sys.modules.update({"ortools": ortools, "ortools.graph": graph, "ortools.graph.pywrapgraph": stub})

import numpy as np  # noqa: E402
from openlanev2.centerline.evaluation.distance import chamfer_distance, frechet_distance, pairwise  # noqa: E402
from openlanev2.centerline.io import io  # noqa: E402
from openlanev2.centerline.preprocessing import check_results, collect  # noqa: E402

ev = importlib.import_module("openlanev2.centerline.evaluation.evaluate")

ev.f1.bench_one_submit = lambda gts, preds: 0.0


def score(gt_path: str, pred_path: str, frames: int | None = None, per_threshold: bool = False) -> dict:
    """The devkit's V1.1 scores (its OLS is its ``score``) and the authors' DET_l_ch, with load / evaluate
    timings; ``per_threshold`` adds ``DET_l_per_threshold``."""
    start = time.perf_counter()
    gt = io.pickle_load(gt_path)
    pred = io.pickle_load(pred_path)
    load_s = time.perf_counter() - start
    if frames is not None:
        gt = {t: gt[t] for t in list(gt)[:frames]}
        pred = {**pred, "results": {t: pred["results"][t] for t in gt}}
    start, cpu = time.perf_counter(), time.process_time()
    metrics = ev.evaluate(gt, pred, verbose=False)["OpenLane-V2 Score"]
    evaluate_s, evaluate_cpu_s = time.perf_counter() - start, time.process_time() - cpu
    start, cpu = time.perf_counter(), time.process_time()
    gts = {t: gt[t]["annotation"] for t in gt}
    preds = {t: pred["results"][t]["predictions"] for t in gt}
    chamfer, frechet = {}, {}
    for t in gts:
        g = [x["points"] for x in gts[t]["lane_centerline"]]
        p = [x["points"] for x in preds[t]["lane_centerline"]]
        mask = pairwise(g, p, chamfer_distance, relax=True) < 3.0
        chamfer[t] = pairwise(g, p, chamfer_distance, mask=mask, relax=True)
        if per_threshold:
            frechet[t] = pairwise(g, p, frechet_distance, mask=mask, relax=True)
    det_l_ch = ev._mAP_over_threshold(gts, preds, chamfer, [0.5, 1.0, 1.5], "lane_centerline",
                                      lambda _: True, False).mean()
    chamfer_s, chamfer_cpu_s = time.perf_counter() - start, time.process_time() - cpu
    out = {k: float(metrics[k]) for k in ("DET_l", "DET_t", "TOP_ll", "TOP_lt")}
    out["OLS"] = float(metrics["score"])
    if per_threshold:
        thresholds = ev.THRESHOLDS_FRECHET
        aps = ev._mAP_over_threshold(gts, preds, frechet, thresholds, "lane_centerline", lambda _: True, False)
        out["DET_l_per_threshold"] = {str(t): float(ap) for t, ap in zip(thresholds, aps)}
    out.update(DET_l_ch=float(det_l_ch), frames=len(gt), load_s=load_s, evaluate_s=evaluate_s,
               det_l_ch_s=chamfer_s, evaluate_cpu_s=evaluate_cpu_s, det_l_ch_cpu_s=chamfer_cpu_s,
               numpy=np.__version__)
    return out


def check(pred_path: str) -> dict:
    """``check_results`` on a submission file (it raises on a format error; ``valid`` is False where meta keys
    are missing)."""
    return {"valid": bool(check_results(io.pickle_load(pred_path))), "numpy": np.__version__}


def describe(gt_path: str) -> dict:
    """How a GT pickle loads under this NumPy: frame count, the first lane's points and the topology dtype."""
    gt = io.pickle_load(gt_path)
    annotation = next(iter(gt.values()))["annotation"]
    points = annotation["lane_centerline"][0]["points"]
    return {"numpy": np.__version__, "frames": len(gt), "points": list(points.shape), "dtype": str(points.dtype),
            "topology": str(annotation["topology_lclc"].dtype)}


def collect_parts(root: str, data_dict_path: str, out_dir: str) -> dict:
    """The official collected pickles of every part of the data_dict JSON; returns part -> written path."""
    root_path, out_path = Path(root).resolve(), Path(out_dir).resolve()
    out_path.mkdir(parents=True, exist_ok=True)
    subset = Path(data_dict_path).name.split(".")[0]
    written = {}
    for part, segments in io.json_load(data_dict_path).items():
        collection = os.path.relpath(out_path / f"{subset}_{part}", root_path)
        collect(str(root_path), {part: segments}, collection, point_interval=1 if part == "train" else 20)
        written[part] = str(out_path / f"{subset}_{part}.pkl")
    return written


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    modes = parser.add_subparsers(dest="mode", required=True)
    p_score = modes.add_parser("score")
    p_score.add_argument("gt")
    p_score.add_argument("pred")
    p_score.add_argument("--frames", type=int)
    p_score.add_argument("--per-threshold", action="store_true")
    modes.add_parser("check").add_argument("pred")
    modes.add_parser("describe").add_argument("gt")
    p_collect = modes.add_parser("collect")
    for name in ("root", "data_dict", "out_dir"):
        p_collect.add_argument(name)
    args = parser.parse_args()
    if args.mode == "score":
        out = score(args.gt, args.pred, args.frames, args.per_threshold)
    elif args.mode == "check":
        out = check(args.pred)
    elif args.mode == "describe":
        out = describe(args.gt)
    else:
        out = collect_parts(args.root, args.data_dict, args.out_dir)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
