"""Evaluator speed: topomask.metrics against the official OpenLane-V2 devkit, same case, one run.

    python benchmarks/evaluate_speed.py --setup-devkit        # once: side venv with the devkit's pins
    python benchmarks/evaluate_speed.py [--frames 200]
    python benchmarks/evaluate_speed.py --cli --frames 80      # the CLI basis (below)

The case is generated in the format of the devkit's reference cases (docs/reference/openlane-v2-metrics.md,
"Reference cases"): about 45 GT lanes (30-60), 150 predictions (100-200), ~44 successor edges and ~3.4
traffic elements per frame. The devkit runs unmodified in a side venv (NumPy 1.23.5, installed with --no-deps;
it is not a project dependency) via benchmarks/_devkit_runner.py, without its F-score (see that file).
Printed: wall times, the speed-up ratio, metric agreement, worker scaling, and the evaluator's own
peak heap (tracemalloc, inputs excluded) at two dataset sizes, which shows it streams per frame.

``--cli`` measures on another basis: the case without traffic elements (the OLS_l metric set), ours timed as a user
runs it, ``python -m topomask.evaluate`` on every frame minus the same on the first frame alone (start-up, imports
and numba's cache loading cancel; pickle loading and the input checks count), the median of 21 paired differences
(wall and CPU), against the devkit's in-process ``evaluate()`` plus the authors' Chamfer pass on the same files.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path
from typing import Any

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


def lanes_only(gt: dict, pred: dict) -> tuple[dict, dict]:
    """The case without traffic elements (in place): what is scored is the OLS_l set (DET_l, DET_l_ch, TOP_ll,
    OLS_l)."""
    for content in [f["annotation"] for f in gt.values()] + [r["predictions"] for r in pred["results"].values()]:
        content["traffic_element"] = []
        content["topology_lcte"] = content["topology_lcte"][:, :0]
    return gt, pred


def write_case(folder: Path, n_frames: int, lanes: bool = False) -> None:
    gt, pred = make_case(n_frames)
    if lanes:
        gt, pred = lanes_only(gt, pred)
    (folder / "gt.pkl").write_bytes(pickle.dumps(gt, protocol=4))
    (folder / "pred.pkl").write_bytes(pickle.dumps(pred, protocol=4))
    one = next(iter(gt))  # the same case's first frame alone: the CLI basis subtracts its run (start-up, JIT load)
    (folder / "gt1.pkl").write_bytes(pickle.dumps({one: gt[one]}, protocol=4))
    (folder / "pred1.pkl").write_bytes(pickle.dumps({**pred, "results": {one: pred["results"][one]}}, protocol=4))


def iqr(values: Any) -> float:
    """Interquartile range."""
    return float(np.subtract(*np.percentile(values, [75, 25])))


def time_cli(folder: Path, pairs: int = 21) -> dict[str, float]:
    """The CLI's cost of the case's frames beyond its first: ``python -m topomask.evaluate --json`` on the case and
    on its first frame alone, alternating ``pairs`` times (a drift of the machine's speed cancels in each pair).

    Returns the medians of the paired differences of wall and of CPU seconds (the child's user + system time,
    less disturbed by the other tenants of a shared VM), their interquartile ranges, and the median wall of each
    run. The start-up alone (about 1.2 s of imports) varies by more than the frames' cost, hence the pairs.
    """
    def run(gt: str, pred: str) -> tuple[float, float]:
        before, start = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
        subprocess.run([sys.executable, "-m", "topomask.evaluate", str(folder / gt), str(folder / pred), "--json"],
                       check=True, capture_output=True)
        wall, after = time.perf_counter() - start, resource.getrusage(resource.RUSAGE_CHILDREN)
        return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)

    run("gt.pkl", "pred.pkl")  # numba's on-disk cache, written once
    many, one = [], []
    for _ in range(pairs):
        many.append(run("gt.pkl", "pred.pkl"))
        one.append(run("gt1.pkl", "pred1.pkl"))
    wall, cpu = (np.subtract([m[k] for m in many], [o[k] for o in one]) for k in (0, 1))
    return {"wall": float(np.median(wall)), "wall_iqr": iqr(wall), "cpu": float(np.median(cpu)), "cpu_iqr": iqr(cpu),
            "many": float(np.median([m[0] for m in many])), "one": float(np.median([o[0] for o in one]))}


_FRESH_PROCESS = """
import sys, time
from topomask.evaluate import main
folder = sys.argv[1]
main([f"{folder}/gt1.pkl", f"{folder}/pred1.pkl", "--json"])
start = time.perf_counter()
main([f"{folder}/gt.pkl", f"{folder}/pred.pkl", "--json"])
print("SECONDS", time.perf_counter() - start)
"""


def time_fresh_processes(folder: Path, runs: int = 11) -> tuple[float, float]:
    """The same quantity without the start-up's noise: in each of ``runs`` fresh interpreters, the CLI's ``main``
    on the first frame (imports, numba's cache loading), then timed on the whole case, as the CLI would run it
    first in its process. Returns the median and the interquartile range (wall seconds)."""
    seconds = []
    for _ in range(runs):
        out = subprocess.run([sys.executable, "-c", _FRESH_PROCESS, str(folder)], check=True, capture_output=True,
                             text=True).stdout
        seconds.append(float(out.rsplit("SECONDS", 1)[1]))
    return float(np.median(seconds)), iqr(seconds)


def cli_basis(args: argparse.Namespace, python: Path) -> None:
    """The ``--cli`` comparison: lanes-only case, ours = CLI on every frame minus CLI on one frame, the devkit's =
    its in-process ``evaluate()`` plus the authors' Chamfer pass (``_devkit_runner.py``), both on one case file."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        subprocess.run([str(python), __file__, "--write-case", tmp, "--frames", str(args.frames), "--lanes-only"],
                       check=True)
        ours = time_cli(folder)
        print(f"case: {args.frames} frames without traffic elements (the OLS_l metric set)")
        print(f"topomask CLI, 21 alternating pairs: median {ours['many']:.3f} s on {args.frames} frames, "
              f"{ours['one']:.3f} s on 1 frame; paired difference {ours['wall']:.3f} s wall "
              f"(IQR {ours['wall_iqr']:.3f}), {ours['cpu']:.3f} s CPU (IQR {ours['cpu_iqr']:.3f})")
        fresh, fresh_iqr = time_fresh_processes(folder)
        print(f"topomask CLI main() on {args.frames} frames after 1, first in each of 11 fresh processes: median "
              f"{fresh:.3f} s (IQR {fresh_iqr:.3f})")
        dk = run_devkit(python, folder / "gt.pkl", folder / "pred.pkl")
        devkit_s, devkit_cpu = dk["evaluate_s"] + dk["det_l_ch_s"], dk["evaluate_cpu_s"] + dk["det_l_ch_cpu_s"]
        print(f"devkit (NumPy {dk['numpy']}) evaluate() without F-score {dk['evaluate_s']:.2f} s + authors' DET_l_ch "
              f"{dk['det_l_ch_s']:.2f} s = {devkit_s:.2f} s wall, {devkit_cpu:.2f} s CPU")
        print(f"speed-up on the CLI basis: x{devkit_s / ours['wall']:.0f} wall, x{devkit_cpu / ours['cpu']:.0f} CPU "
              f"(paired CLI runs); x{devkit_s / fresh:.0f} wall (first call in a fresh process)")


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
    parser.add_argument("--cli", action="store_true",
                        help="the CLI basis instead: a lanes-only case, ours = the CLI on every frame minus the CLI "
                             "on one (use with --frames 80)")
    parser.add_argument("--write-case", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--lanes-only", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.write_case:
        write_case(args.write_case, args.frames, args.lanes_only)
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
    if args.cli:
        if args.skip_devkit:
            sys.exit("--cli compares with the devkit: drop --skip-devkit")
        cli_basis(args, python)
        return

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
