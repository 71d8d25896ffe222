"""Raw-output cache at paper scale: bytes per frame, peak RSS and seconds per frame, the dense in-memory cache
(baseline) beside the streamed sparse one (:mod:`topomask.harness.raw_cache`), in one run.

Frames have the paper preset's shapes: ``--queries`` (100, ``model.predict_top_k``) queries on the 200 x 104 grid,
float16 masks, offsets and heights, float32 scores, Bezier points and the Q x Q topology. Each query's mask is a
lane: a random segment whose probability falls off with the distance to it, scaled so that ``--coverage`` of the
frame's query pixels are at probability >= 0.01 (default 0.086: the most any of the CPU recipe's 224 trained val
frames covered; their mean is 0.045). A pool of ``--pool`` distinct frames is cycled under new keys, so the
writer packs and the reader decodes every frame.

* baseline: the cache before streaming. Every frame's dense fields in memory until the run ends, pickled whole.
  Measured on ``--baseline-frames`` frames (it would need about 167 GB at 10,000) and extrapolated linearly.
* ours: ``--frames`` (10,000) frames through :class:`FrameWriter` to disk, then re-read through
  :class:`RawCache` and decoded (mask output, the paper's decoding) into predictions held in memory, as the eval
  task's ``score`` holds one output type's predictions.

Prints one line per path and ``RAW_CACHE_RESULT <json>`` (bytes per frame, peak RSS, s/frame, the ratios). Peak RSS
is the process's high-water mark (``VmHWM``, :func:`topomask.harness.machine.peak_rss_bytes`), so the baseline runs in
a child process of its own.

Example::

    python benchmarks/raw_cache_budget.py --work .cache/raw_cache_budget --frames 10000
"""

from __future__ import annotations

import argparse
import json
import pickle
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from topomask.harness.machine import peak_rss_bytes
from topomask.harness.raw_cache import write_cache
from topomask.lit.predictions import decode_options, frame_predictions
from topomask.raster.grid import BevGrid

RESULT_TAG = "RAW_CACHE_RESULT "
MIB = 2**20


def lane_masks(rng: np.random.Generator, n_queries: int, height: int, width: int, coverage: float) -> np.ndarray:
    """``(Q, H, W)`` float32 probabilities: per query a segment of 40-100 % of the grid's length, probability
    ``exp(-(d / s)^2)`` at distance ``d`` px, with ``s`` chosen so that ``coverage`` of the pixels are >= 0.01
    (``d <= s * sqrt(ln 100)``)."""
    rows, cols = np.mgrid[0:height, 0:width].astype(np.float32)
    masks = np.empty((n_queries, height, width), dtype=np.float32)
    for q in range(n_queries):
        length = rng.uniform(0.4, 1.0) * height
        start = np.array([rng.uniform(0, height - length), rng.uniform(0, width)])
        angle = rng.uniform(-0.4, 0.4)
        direction = np.array([np.cos(angle), np.sin(angle)])
        rel_r, rel_c = rows - start[0], cols - start[1]
        along = np.clip(rel_r * direction[0] + rel_c * direction[1], 0.0, length)
        dist = np.hypot(rel_r - along * direction[0], rel_c - along * direction[1])
        reach = np.quantile(dist, coverage)  # the distance within which `coverage` of the pixels lie
        masks[q] = np.exp(-((dist / (reach / np.sqrt(np.log(100.0)))) ** 2))
    return masks


def paper_frame(rng: np.random.Generator, n_queries: int, grid: BevGrid, coverage: float) -> dict[str, np.ndarray]:
    """One frame of raw outputs with the paper preset's fields and shapes (see the module docstring)."""
    h, w = grid.height, grid.width
    probs = rng.dirichlet(np.ones(5), size=n_queries).astype(np.float32)
    scores = probs[:, :4].max(1)
    order = np.argsort(-scores)
    return {
        "scores": scores[order], "labels": probs[order, :4].argmax(1).astype(np.int64),
        "class_probs": probs[order], "query_index": order.astype(np.int64),
        "masks": lane_masks(rng, n_queries, h, w, coverage).astype(np.float16),
        "offsets": rng.uniform(-0.5, 0.5, (n_queries, 2, h, w)).astype(np.float16),
        "heights": rng.uniform(0.4, 0.6, (n_queries, h, w)).astype(np.float16),
        "beziers": rng.uniform(0, 1, (n_queries, 4, 3)).astype(np.float32),
        "topology": rng.uniform(0, 1, (n_queries, n_queries)).astype(np.float32),
    }


def peak_rss_mib() -> float:
    """This process's peak resident memory in MiB (``VmHWM``; ``ru_maxrss`` where /proc has none)."""
    peak = peak_rss_bytes()
    if peak is None:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux
    return peak / 2**20


def run_baseline(args: argparse.Namespace) -> dict[str, float]:
    """The dense in-memory cache: all frames held, then pickled as one file."""
    rng = np.random.default_rng(0)
    grid = BevGrid.paper()
    pool = [paper_frame(rng, args.queries, grid, args.coverage) for _ in range(args.pool)]
    rss_before = peak_rss_mib()
    start = time.perf_counter()
    raw = {i: {k: v.copy() for k, v in pool[i % args.pool].items()} for i in range(args.baseline_frames)}
    path = args.work / "baseline.pkl"
    with path.open("wb") as fh:
        pickle.dump(raw, fh, protocol=pickle.HIGHEST_PROTOCOL)
    seconds = time.perf_counter() - start
    per_frame = path.stat().st_size / args.baseline_frames
    path.unlink()
    rss_per_frame = (peak_rss_mib() - rss_before) / args.baseline_frames
    return {"frames": args.baseline_frames, "bytes_per_frame": per_frame, "peak_rss_mib": peak_rss_mib(),
            "rss_mib_per_frame": rss_per_frame, "write_s_per_frame": seconds / args.baseline_frames}


def run_streamed(args: argparse.Namespace) -> dict[str, float]:
    """``--frames`` frames streamed to disk, then re-read and decoded one at a time."""
    rng = np.random.default_rng(0)
    grid = BevGrid.paper()
    pool = [paper_frame(rng, args.queries, grid, args.coverage) for _ in range(args.pool)]
    coverage = float(np.mean([np.mean(f["masks"].astype(np.float64) >= 0.01) for f in pool]))
    path = args.work / "streamed.frames"
    start = time.perf_counter()

    def fill(writer) -> None:
        for first in range(0, args.frames, args.batch):
            writer.add_batch({i: pool[i % args.pool] for i in range(first, min(first + args.batch, args.frames))})

    cache = write_cache(path, fill)
    write_s = time.perf_counter() - start
    rss_after_write = peak_rss_mib()
    options, use_offset, use_height = decode_options({})
    start = time.perf_counter()
    predictions = {key: frame_predictions(cache[key], grid, "mask", options, use_offset, use_height)
                   for key in cache}
    decode_s = time.perf_counter() - start
    size = path.stat().st_size
    path.unlink()
    return {"frames": len(predictions), "coverage": coverage, "bytes_per_frame": size / args.frames,
            "peak_rss_mib": peak_rss_mib(), "peak_rss_after_write_mib": rss_after_write,
            "write_s_per_frame": write_s / args.frames, "decode_s_per_frame": decode_s / args.frames}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--work", type=Path, default=Path(".cache/raw_cache_budget"))
    parser.add_argument("--frames", type=int, default=10_000)
    parser.add_argument("--baseline-frames", type=int, default=48)
    parser.add_argument("--queries", type=int, default=100)
    parser.add_argument("--coverage", type=float, default=0.086)
    parser.add_argument("--pool", type=int, default=16)
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--only", choices=["baseline", "streamed"], help=argparse.SUPPRESS)
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    if args.only:
        result = run_baseline(args) if args.only == "baseline" else run_streamed(args)
        print(RESULT_TAG + json.dumps(result))
        return 0
    results = {}
    for name in ("baseline", "streamed"):  # each in its own process: the peak is a high-water mark
        proc = subprocess.run([sys.executable, __file__, *sys.argv[1:], "--only", name], capture_output=True,
                              text=True, check=True)
        line = next(x for x in proc.stdout.splitlines() if x.startswith(RESULT_TAG))
        results[name] = json.loads(line[len(RESULT_TAG):])
    base, ours = results["baseline"], results["streamed"]
    base_rss_at_n = base["peak_rss_mib"] + base["rss_mib_per_frame"] * (ours["frames"] - base["frames"])
    print(f"paper-shape frames: {args.queries} queries x {BevGrid.paper().height} x {BevGrid.paper().width}, "
          f"coverage at p >= 0.01: {ours['coverage']:.3f}")
    print(f"  baseline (dense, in memory) {base['frames']:>6d} frames: {base['bytes_per_frame'] / MIB:6.2f} MiB/frame, "
          f"peak RSS {base['peak_rss_mib'] / 1024:6.2f} GiB ({base['rss_mib_per_frame']:.1f} MiB/frame; "
          f"{base_rss_at_n / 1024:.0f} GiB at {ours['frames']} frames, extrapolated)")
    print(f"  streamed (sparse, on disk)  {ours['frames']:>6d} frames: {ours['bytes_per_frame'] / MIB:6.2f} MiB/frame, "
          f"peak RSS {ours['peak_rss_mib'] / 1024:6.2f} GiB, write {ours['write_s_per_frame'] * 1e3:.1f} ms/frame, "
          f"re-read + decode {ours['decode_s_per_frame'] * 1e3:.1f} ms/frame")
    ratios = {"bytes": base["bytes_per_frame"] / ours["bytes_per_frame"],
              "rss_at_frames": base_rss_at_n / ours["peak_rss_mib"]}
    print(f"  ratio baseline / streamed: {ratios['bytes']:.1f}x bytes per frame, {ratios['rss_at_frames']:.0f}x "
          f"peak RSS at {ours['frames']} frames")
    print(RESULT_TAG + json.dumps({"baseline": base, "streamed": ours, "ratios": ratios,
                                   "baseline_rss_mib_extrapolated": base_rss_at_n}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
