"""Evaluator speed: topomask.metrics against the official OpenLane-V2 devkit, same case, one run.

    python benchmarks/evaluate_speed.py --setup-devkit        # once: side venv with the devkit's pins
    python benchmarks/evaluate_speed.py [--frames 200]

The case is generated in the format of the devkit's reference cases (docs/reference/openlane-v2-metrics.md,
"Reference cases"): about 45 GT lanes (30-60), 150 predictions (100-200), ~44 successor edges and ~3.4
traffic elements per frame. The devkit runs unmodified in a side venv (NumPy 1.23.5, installed with --no-deps;
it is not a project dependency) via benchmarks/_devkit_runner.py, without its F-score (see that file).
Printed: wall times, the speed-up ratio, metric agreement, worker scaling, and the evaluator's own
peak heap (tracemalloc, inputs excluded) at two dataset sizes, which shows it streams per frame.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DEFAULT_VENV = REPO / ".cache" / "devkit-venv"
DEVKIT_PINS = ["numpy==1.23.5", "scipy<1.11", "similaritymeasures", "shapely<2.1", "iso3166", "tqdm",
               "opencv-python-headless<4.11"]


def make_case(n_frames: int, seed: int = 0) -> tuple[dict, dict]:
    """A Subset-A-like GT pickle dict and submission dict (fixture format)."""
    rs = np.random.RandomState(seed)
    gt, results = {}, {}
    for f in range(n_frames):
        token = ("val", f"{10000 + f // 32:05d}", str(315966000000000000 + 500_000_000 * f))
        n_gt = rs.randint(30, 61)
        lanes = []
        for _ in range(n_gt):
            start = rs.uniform([-50, -25, -1], [40, 25, 1])
            heading = rs.uniform(-np.pi, np.pi)
            length = rs.uniform(5, 40)
            s = np.linspace(0, length, 11)
            theta = heading + rs.uniform(-0.03, 0.03) * s
            xy = start[:2] + np.stack([np.cos(theta), np.sin(theta)], 1) * s[:, None]
            lanes.append(np.concatenate([xy, start[2] + 0.02 * s[:, None]], 1).astype(np.float32))
        lclc = np.zeros((n_gt, n_gt), np.int8)
        for i in rs.choice(n_gt, min(n_gt, 44), replace=False):
            lclc[i, rs.randint(n_gt)] = 1
        n_te = rs.poisson(3.4)
        te = []
        for k in range(n_te):
            x, y = rs.uniform(0, 1500), rs.uniform(0, 1500)
            te.append({"id": 1000 + k, "category": 1, "attribute": int(rs.randint(13)),
                       "points": np.array([[x, y], [x + rs.uniform(20, 80), y + rs.uniform(20, 80)]], np.float32)})
        gt[token] = {"annotation": {
            "lane_centerline": [{"id": k, "points": p, "is_intersection_or_connector": False}
                                for k, p in enumerate(lanes)],
            "traffic_element": te, "topology_lclc": lclc,
            "topology_lcte": (rs.rand(n_gt, n_te) < 0.1).astype(np.int8)}}
        n_pred = rs.randint(100, 201)
        pred_lanes = []
        for k in range(n_pred):
            if k < n_gt and rs.rand() < 0.8:
                pred_lanes.append(lanes[k] + rs.normal(0, rs.uniform(0.1, 1.5), (11, 3)).astype(np.float32))
            else:
                pred_lanes.append(lanes[rs.randint(n_gt)] + rs.normal(0, 4.0, (1, 3)).astype(np.float32))
        pred_te = [{"id": 1000 + k, "attribute": e["attribute"] if rs.rand() < 0.8 else int(rs.randint(13)),
                    "points": e["points"] + rs.normal(0, 5, (2, 2)).astype(np.float32),
                    "confidence": float(rs.rand())} for k, e in enumerate(te)]
        results[token] = {"predictions": {
            "lane_centerline": [{"id": k, "points": p, "confidence": float(rs.rand())}
                                for k, p in enumerate(pred_lanes)],
            "traffic_element": pred_te,
            "topology_lclc": rs.beta(0.3, 3.0, (n_pred, n_pred)),
            "topology_lcte": rs.beta(0.3, 3.0, (n_pred, n_te))}}
    return gt, {"method": "benchmark", "authors": ["topomask"], "e-mail": "-", "institution / company": "-",
                "country / region": "DE", "results": results}


def write_case(folder: Path, n_frames: int) -> None:
    gt, pred = make_case(n_frames)
    (folder / "gt.pkl").write_bytes(pickle.dumps(gt, protocol=4))
    (folder / "pred.pkl").write_bytes(pickle.dumps(pred, protocol=4))


def run_checked(command: list[str], what: str) -> str:
    """Run ``command`` and return its stdout; on failure raise RuntimeError with ``what``, the command and the
    tail of its output."""
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode:
        tail = (done.stdout + done.stderr)[-3000:]
        raise RuntimeError(f"{what} failed (exit {done.returncode}): {' '.join(command)}\n{tail}")
    return done.stdout


def setup_devkit(venv: Path) -> float:
    """Create (or complete) the devkit side venv: :data:`DEVKIT_PINS`, then ``openlanev2==2.1.0 --no-deps``.

    Returns:
        The seconds it took.

    Raises:
        RuntimeError: venv creation or a pip install failed (the message holds pip's output tail).
    """
    start = time.perf_counter()
    run_checked([sys.executable, "-m", "venv", str(venv)], "creating the devkit venv")
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "-q"]
    run_checked([*pip, *DEVKIT_PINS], "installing the devkit's pins")
    run_checked([*pip, "--no-deps", "openlanev2==2.1.0"], "installing openlanev2==2.1.0")
    seconds = time.perf_counter() - start
    print(f"devkit venv ready: {venv} ({seconds:.0f} s)")
    return seconds


def run_devkit(python: Path, gt_path: Path, pred_path: Path) -> dict:
    out = subprocess.run([str(python), str(REPO / "benchmarks" / "_devkit_runner.py"), "score", str(gt_path),
                          str(pred_path)], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def time_ours(gt: dict, pred: dict, workers: int, repeats: int = 3) -> tuple[float, float, dict]:
    """Best-of-``repeats`` wall and CPU seconds of ``evaluate`` on in-memory inputs (as the devkit is timed)."""
    from topomask.metrics import evaluate

    best_wall = best_cpu = float("inf")
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        metrics = evaluate(gt, pred, "v1.1", workers=workers)
        best_wall = min(best_wall, time.perf_counter() - wall)
        best_cpu = min(best_cpu, time.process_time() - cpu)
    return best_wall, best_cpu, metrics


_CASE: tuple[dict, dict] = ({}, {})
"""The (GT, submission) the forked processes of :func:`parallel_ceiling` inherit (nothing is pickled)."""


def _frames_subset(tokens: list) -> float:
    """Seconds to evaluate the frames ``tokens`` of :data:`_CASE` alone, nothing returned (no pooling, no IPC)."""
    from topomask.metrics.evaluator import evaluate_frame, load_inputs

    gt, pred = _CASE
    start = time.perf_counter()
    inputs = load_inputs({t: gt[t] for t in tokens}, {t: pred["results"][t] for t in tokens})
    for t in tokens:
        evaluate_frame(inputs.gt_frame(t), inputs.pred_frame(t), ("v1.1",))
    return time.perf_counter() - start


def parallel_ceiling(gt: dict, pred: dict, repeats: int = 2) -> float:
    """Best speed-up of the per-frame work itself on two cores: the two halves of the frames one after
    the other against both at once in two forked processes, with no result transfer and no pooling.
    This bounds what ``--workers 2`` can reach on this machine."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    global _CASE
    _CASE = (gt, pred)
    tokens = list(gt)
    halves = [tokens[0::2], tokens[1::2]]
    best = 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        for half in halves:
            _frames_subset(half)
        serial = time.perf_counter() - start
        with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("fork")) as pool:
            start = time.perf_counter()
            list(pool.map(_frames_subset, halves))
            both = time.perf_counter() - start
        best = max(best, serial / both)
    return best


def peak_heap_mb(n_frames: int) -> float:
    from topomask.metrics import evaluate

    gt, pred = make_case(n_frames, seed=1)
    tracemalloc.start()
    evaluate(gt, pred)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--devkit-venv", type=Path, default=Path(os.environ.get("TOPOMASK_DEVKIT_VENV", DEFAULT_VENV)))
    parser.add_argument("--setup-devkit", action="store_true", help="create the devkit side venv and exit")
    parser.add_argument("--skip-devkit", action="store_true", help="time topomask only")
    parser.add_argument("--write-case", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.write_case:
        write_case(args.write_case, args.frames)
        return
    if args.setup_devkit:
        try:
            setup_devkit(args.devkit_venv)
        except RuntimeError as exc:
            sys.exit(str(exc))
        return
    python = args.devkit_venv / "bin" / "python"
    if not args.skip_devkit and not python.exists():
        sys.exit(f"no devkit venv at {args.devkit_venv}: run with --setup-devkit first (or --skip-devkit)")

    with tempfile.TemporaryDirectory() as tmp:
        gt_path, pred_path = Path(tmp) / "gt.pkl", Path(tmp) / "pred.pkl"
        if args.skip_devkit:
            write_case(Path(tmp), args.frames)
        else:  # pickles written under NumPy 1.23 load in both NumPys (NumPy 2 pickles do not load in 1.23)
            subprocess.run([str(python), __file__, "--write-case", tmp, "--frames", str(args.frames)], check=True)
        gt, pred = pickle.loads(gt_path.read_bytes()), pickle.loads(pred_path.read_bytes())
        n_gt = np.mean([len(f["annotation"]["lane_centerline"]) for f in gt.values()])
        n_pred = np.mean([len(f["predictions"]["lane_centerline"]) for f in pred["results"].values()])
        print(f"case: {args.frames} frames, {n_gt:.1f} GT lanes and {n_pred:.1f} predictions per frame")
        time_ours(gt, pred, 1, repeats=1)  # JIT warm-up (numba's on-disk cache makes later processes fast too)
        ours_s, ours_cpu, ours = time_ours(gt, pred, 1)
        ours2_s, _, ours2 = time_ours(gt, pred, 2)
        assert ours2 == ours, "workers changed the result"
        ceiling = parallel_ceiling(gt, pred)
        start = time.perf_counter()
        from topomask.metrics import evaluate

        evaluate(gt_path, pred_path)
        with_load_s = time.perf_counter() - start
        del gt, pred
        print(f"topomask, 1 process : {ours_s:7.2f} s wall, {ours_cpu:.2f} s CPU  "
              f"({1000 * ours_s / args.frames:.2f} ms/frame, all metrics; {with_load_s:.2f} s with pickle loading)")
        print(f"topomask, 2 workers : {ours2_s:7.2f} s  (scaling x{ours_s / ours2_s:.2f} on {os.cpu_count()} cores)")
        print(f"ceiling on this machine: the per-frame work alone, two halves at once in two processes, "
              f"x{ceiling:.2f}")
        if not args.skip_devkit:
            dk = run_devkit(python, gt_path, pred_path)
            devkit_s = dk["evaluate_s"] + dk["det_l_ch_s"]
            devkit_cpu = dk["evaluate_cpu_s"] + dk["det_l_ch_cpu_s"]
            print(f"devkit (NumPy {dk['numpy']}) evaluate() without F-score: {dk['evaluate_s']:7.2f} s, "
                  f"+ authors' DET_l_ch: {dk['det_l_ch_s']:7.2f} s  ({1000 * devkit_s / args.frames:.1f} ms/frame)")
            print(f"speed-up, one process: x{devkit_s / ours_s:.0f} wall, x{devkit_cpu / ours_cpu:.0f} CPU  "
                  f"(devkit evaluate() alone: x{dk['evaluate_s'] / ours_s:.0f} wall)")
            worst = max(abs(ours[k] - dk[k]) for k in ("DET_l", "DET_l_ch", "TOP_ll", "DET_t", "TOP_lt"))
            print(f"largest metric difference to the devkit: {worst:.2e}")
    small, large = peak_heap_mb(50), peak_heap_mb(200)
    print(f"evaluator peak heap beyond its inputs: {small:.1f} MB at 50 frames, {large:.1f} MB at 200 frames")


if __name__ == "__main__":
    main()
