"""Round trip through the unmodified official devkit (openlanev2 2.1.0 under NumPy 1.23) in a side venv.

The devkit cannot be installed in the project venv (it pins ``numpy<1.24``, ``shapely==2.0.0``). Where a
side venv with it exists (``$TOPOMASK_DEVKIT_VENV``, default ``.cache/devkit-venv``, which
``benchmarks/evaluate_speed.py`` creates), our collected pickles must load there, pass its format
checker and score 1.0 as predictions of themselves (on the first ``SCORED_FRAMES`` frames of each part:
the devkit's pure-Python Frechet distance takes minutes for all 128). Elsewhere ``test_gt_real.py`` checks the spec.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from topomask.gt import read_collection
from topomask.gt.formats import dumps_portable

REPO = Path(__file__).resolve().parents[2]
SCORED_FRAMES = 3
DEVKIT_VENV = Path(os.environ.get("TOPOMASK_DEVKIT_VENV", REPO / ".cache" / "devkit-venv"))

SCRIPT = """
import importlib, json, sys, types
stub = types.ModuleType("ortools.graph.pywrapgraph")  # only the devkit's 3D-lane F-score needs ortools
graph = types.ModuleType("ortools.graph"); graph.pywrapgraph = stub
ortools = types.ModuleType("ortools"); ortools.graph = graph
sys.modules.update({"ortools": ortools, "ortools.graph": graph, "ortools.graph.pywrapgraph": stub})
import numpy as np
from openlanev2.centerline.io import io
from openlanev2.centerline.preprocessing.check import check_results
ev = importlib.import_module("openlanev2.centerline.evaluation.evaluate")
ev.f1.bench_one_submit = lambda gts, preds: 0.0
gt = io.pickle_load(sys.argv[1])
pred = io.pickle_load(sys.argv[2])
check_results(pred)
frame = next(iter(gt.values()))
lane = frame["annotation"]["lane_centerline"][0]
keep = list(gt)[: int(sys.argv[3])]  # the devkit's pure-Python Frechet is slow: score a few frames
pred["results"] = {k: pred["results"][k] for k in keep}
score = ev.evaluate({k: gt[k] for k in keep}, pred, verbose=False)["OpenLane-V2 Score"]
print(json.dumps({"numpy": np.__version__, "frames": len(gt), "points": list(lane["points"].shape),
                  "dtype": str(lane["points"].dtype), "topology": str(frame["annotation"]["topology_lclc"].dtype),
                  **{k: float(score[k]) for k in ("DET_l", "TOP_ll")}}))
"""


@pytest.mark.parametrize("real_gt", ["r50"], indirect=True)
def test_collections_load_check_and_score_one_in_the_official_devkit(real_gt, tmp_path: Path) -> None:
    python = DEVKIT_VENV / "bin" / "python"
    if not python.is_file():
        pytest.skip(f"no devkit side venv at {DEVKIT_VENV} (create it with benchmarks/evaluate_speed.py)")
    result, _ = real_gt
    for part, path in result.collections.items():
        gt = read_collection(path)
        results = {key: {"predictions": {
            "lane_centerline": [{"id": it["id"], "points": it["points"], "confidence": 1.0}
                                for it in frame["annotation"]["lane_centerline"]],
            "traffic_element": [],
            "topology_lclc": frame["annotation"]["topology_lclc"].astype(np.float32),
            "topology_lcte": frame["annotation"]["topology_lcte"].astype(np.float32)}} for key, frame in gt.items()}
        submission = {"method": "topomask GT", "authors": ["topomask"], "e-mail": "-", "institution / company": "-",
                      "country / region": "DE", "results": results}
        pred_path = tmp_path / f"pred_{part}.pkl"
        pred_path.write_bytes(dumps_portable(submission))
        (tmp_path / "run.py").write_text(SCRIPT)
        run = subprocess.run([str(python), str(tmp_path / "run.py"), str(path), str(pred_path), str(SCORED_FRAMES)],
                             capture_output=True, text=True, timeout=600)
        assert run.returncode == 0, run.stderr[-3000:]
        out = json.loads(run.stdout.strip().splitlines()[-1])
        assert out["numpy"].startswith("1.") and out["frames"] == len(gt)
        assert out["points"] == [201 if part == "train" else 11, 3] and out["dtype"] == "float32"
        assert out["topology"] == "int8"
        assert out["DET_l"] == pytest.approx(1.0) and out["TOP_ll"] == pytest.approx(1.0), out
