"""Runs the unmodified official devkit (openlanev2==2.1.0) on a case; executed by evaluate_speed.py
inside a side venv (NumPy 1.23), never imported by topomask.

Two adaptations, neither touching a metric:
* ortools 9.2 has no wheel for this Python, and only the devkit's 3D-lane F-score needs it, so a stub
  module is registered and the F-score is replaced by a constant (no TopoMask metric uses it; this
  makes the baseline *faster* than the real devkit, whose F-score is about half its run time).
* The TopoBDA / TopoMaskV3 authors' DET_l_ch is computed with the devkit's own functions, as their
  evaluate_v11 does: relaxed Chamfer matrix with the 3 m mask, AP at 0.5/1.0/1.5 m, no injection.
"""

import importlib
import json
import sys
import time
import types

stub = types.ModuleType("ortools.graph.pywrapgraph")
graph = types.ModuleType("ortools.graph")
graph.pywrapgraph = stub
ortools = types.ModuleType("ortools")
ortools.graph = graph
sys.modules.update({"ortools": ortools, "ortools.graph": graph, "ortools.graph.pywrapgraph": stub})

import numpy as np  # noqa: E402
from openlanev2.centerline.evaluation.distance import chamfer_distance, pairwise  # noqa: E402
from openlanev2.centerline.io import io  # noqa: E402

ev = importlib.import_module("openlanev2.centerline.evaluation.evaluate")

ev.f1.bench_one_submit = lambda gts, preds: 0.0


def main(gt_path: str, pred_path: str) -> None:
    start = time.perf_counter()
    gt = io.pickle_load(gt_path)
    pred = io.pickle_load(pred_path)
    load_s = time.perf_counter() - start
    start, cpu = time.perf_counter(), time.process_time()
    metrics = ev.evaluate(gt, pred, verbose=False)["OpenLane-V2 Score"]
    evaluate_s, evaluate_cpu_s = time.perf_counter() - start, time.process_time() - cpu
    start, cpu = time.perf_counter(), time.process_time()
    gts = {t: gt[t]["annotation"] for t in gt}
    preds = {t: pred["results"][t]["predictions"] for t in gt}
    chamfer = {}
    for t in gts:
        g = [x["points"] for x in gts[t]["lane_centerline"]]
        p = [x["points"] for x in preds[t]["lane_centerline"]]
        mask = pairwise(g, p, chamfer_distance, relax=True) < 3.0
        chamfer[t] = pairwise(g, p, chamfer_distance, mask=mask, relax=True)
    det_l_ch = ev._mAP_over_threshold(gts, preds, chamfer, [0.5, 1.0, 1.5], "lane_centerline",
                                      lambda _: True, False).mean()
    chamfer_s, chamfer_cpu_s = time.perf_counter() - start, time.process_time() - cpu
    out = {k: float(metrics[k]) for k in ("DET_l", "DET_t", "TOP_ll", "TOP_lt")}
    out.update(DET_l_ch=float(det_l_ch), load_s=load_s, evaluate_s=evaluate_s, det_l_ch_s=chamfer_s,
               evaluate_cpu_s=evaluate_cpu_s, det_l_ch_cpu_s=chamfer_cpu_s, numpy=np.__version__)
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
