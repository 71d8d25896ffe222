"""Decoder and target-generation speed on a realistic frame (paper grid 200 x 104 at 0.5 m).

The frame: 200 queries, 40 of them with a direction label (the others no-object, as after the class
threshold), masks with a soft halo and background noise, noisy offsets and heights. Decoded with the
default settings (multi-point proposals, P4+arc, tau 0.95) by

* the batched numba decoder (``topomask.raster.decode_masks`` on numpy arrays),
* the batched torch decoder on CPU (the same call on tensors),
* the straightforward per-query reference (``topomask.raster.decode_reference``), written the way
  the paper describes it,

and the p50 latency of each is printed with the speed-up. Then the p50 time of ``build_targets`` for a
frame with 50 lanes. Run::

    .venv/bin/python benchmarks/decode_speed.py [--repeats 50] [--update-doc]

``--update-doc`` also writes the printed lines into ``docs/measurements/decode-speed.md`` (between the
``<!-- speed:start -->`` / ``<!-- speed:end -->`` markers, atomically).
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from topomask.io import write_bytes_atomic
from topomask.raster import BevGrid, DecodeOptions, QuadDirection, build_targets, decode_masks
from topomask.raster.decode_reference import decode_masks_reference
from topomask.raster.polyline import resample_arc

N_QUERIES = 200
N_DETECTED = 40
DOC = Path(__file__).resolve().parents[1] / "docs" / "measurements" / "decode-speed.md"


def random_lanes(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    """``n`` 11-point lanes inside the +-50 x +-25 m box: longitudinal, lateral and turning, gently hilly."""
    lanes = []
    for _ in range(n):
        kind = rng.choice(["long", "lateral", "turn"], p=[0.6, 0.25, 0.15])
        if kind == "long":
            x = np.linspace(rng.uniform(-50, -10), rng.uniform(10, 50), 200)
            y = rng.uniform(-20, 20) + rng.uniform(-2e-3, 2e-3) * x**2
        elif kind == "lateral":
            y = np.linspace(rng.uniform(-25, -5), rng.uniform(5, 25), 200)
            x = rng.uniform(-40, 40) + rng.uniform(-5e-3, 5e-3) * y**2
        else:
            theta = np.linspace(0, np.pi / 2, 200)
            r = rng.uniform(8, 20)
            x = rng.uniform(-30, 20) + r * np.sin(theta)
            y = rng.uniform(-10, 10) - r * (1 - np.cos(theta))
        z = -0.33 + rng.uniform(-0.03, 0.03) * x + 0.3 * np.sin(x / rng.uniform(15, 40))
        lane = np.stack([x, y, z], 1)
        lanes.append(resample_arc(lane[::-1] if rng.random() < 0.5 else lane, 11))
    return lanes


def realistic_frame(seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(mask_prob (200, H, W) float32, labels (200,), offsets (200, 2, H, W), heights (200, H, W))."""
    rng = np.random.default_rng(seed)
    grid = BevGrid.paper()
    t = build_targets(random_lanes(rng, N_DETECTED), grid)
    shape = (N_QUERIES, *grid.shape)
    prob = rng.uniform(0.0, 0.05, shape).astype(np.float32)
    halo = t.fg & ~t.masks
    prob[:N_DETECTED][halo] = rng.uniform(0.2, 0.9, int(halo.sum()))
    prob[:N_DETECTED][t.masks] = rng.uniform(0.9, 1.0, int(t.masks.sum()))
    labels = np.full(N_QUERIES, QuadDirection.NO_OBJECT, dtype=np.int64)
    labels[:N_DETECTED] = t.labels
    offsets = rng.normal(0.0, 0.3, (N_QUERIES, 2, *grid.shape)).astype(np.float32)
    offsets[:N_DETECTED] += t.offsets
    heights = rng.normal(0.5, 0.01, shape).astype(np.float32)
    heights[:N_DETECTED][t.fg] = t.heights[t.fg]
    order = rng.permutation(N_QUERIES)
    return prob[order], labels[order], offsets[order], heights[order]


def p50_ms(fn: Callable[[], object], repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--update-doc", action="store_true", help=f"write the results into {DOC.name}")
    parser.add_argument("--torch-threads", type=int, default=1,
                        help="torch intra-op threads (1: on a shared 2-core machine more threads only contend)")
    args = parser.parse_args()
    torch.set_num_threads(args.torch_threads)
    grid = BevGrid.paper()
    prob, labels, offsets, heights = realistic_frame()
    options = DecodeOptions()
    tensors = [torch.from_numpy(a) for a in (prob, labels, offsets, heights)]

    ours, valid = decode_masks(prob, labels, offsets, heights, grid)
    ref, ref_valid = decode_masks_reference(prob, labels, offsets, heights, grid, options)
    assert np.array_equal(valid, ref_valid) and np.abs(ours - ref).max() < 1e-4, "decoders disagree"

    batched = p50_ms(lambda: decode_masks(prob, labels, offsets, heights, grid), args.repeats)
    batched_torch = p50_ms(lambda: decode_masks(*tensors, grid), max(args.repeats // 5, 3))
    reference = p50_ms(lambda: decode_masks_reference(prob, labels, offsets, heights, grid, options),
                       max(args.repeats // 5, 3))
    lanes = random_lanes(np.random.default_rng(1), 50)
    targets = p50_ms(lambda: build_targets(lanes, grid), args.repeats)
    lines = [
        f"frame: {N_QUERIES} queries, {int(valid.sum())} decoded, grid {grid.height} x {grid.width}, default options "
        f"({options.proposal}, {options.variant}, tau {options.tau}); {platform.processor() or platform.machine()}, "
        f"torch threads {args.torch_threads}, {args.repeats} repeats, load average {os.getloadavg()[0]:.1f} on "
        f"{os.cpu_count()} cores",
        f"per-query reference (paper-style numpy)  p50 {reference:8.3f} ms",
        f"batched numba decoder (numpy input)      p50 {batched:8.3f} ms  ({reference / batched:.1f}x the reference)",
        f"batched torch decoder (CPU tensors)      p50 {batched_torch:8.3f} ms  ({reference / batched_torch:.1f}x)",
        f"build_targets, 50 lanes                  p50 {targets:8.3f} ms",
    ]
    print("\n".join(lines))
    if args.update_doc:
        block = "```\n" + "\n".join(lines) + "\n```\n"
        text, found = re.subn(r"(<!-- speed:start -->\n).*?(<!-- speed:end -->)",
                              lambda m: m.group(1) + block + m.group(2), DOC.read_text(), flags=re.S)
        if not found:
            raise SystemExit(f"{DOC}: no '<!-- speed:start -->' ... '<!-- speed:end -->' block to update")
        write_bytes_atomic(DOC, text.encode())


if __name__ == "__main__":
    main()
