"""How far the synthetic world's sensors see, beside real Argoverse 2 sensors: road-level LiDAR returns by distance,
and the distance at which a lane line spans one camera pixel.

    .venv/bin/python benchmarks/sensor_range.py --world <synthetic world root> \
        [--real '<AV2 logs>/**/sensors/lidar/*.feather']

* LiDAR: per ring of distance from the ego origin, the share of 1 m x 1 m BEV cells holding at least one return
  below the ego origin's height (z < 0 m in the ego frame: the road surface, about 0.34 m below the rear axle, and
  whatever lies as low), and those returns per square metre, averaged over sweeps; the ratio synthetic / real
  where real sweeps are given.
* Cameras: ``fx * w`` metres, the distance at which a lane line of width ``w`` (0.15 m, a US line) seen across
  the viewing direction covers one pixel, per camera of one log's calibration (``calibration/intrinsics.feather``).

Without ``--real`` only the synthetic figures are printed.
"""

from __future__ import annotations

import argparse
import glob
import itertools
from pathlib import Path

import numpy as np
import pyarrow.feather as feather

RINGS_M = (0, 10, 20, 30, 40, 50, 75, 100)
CELL_M = 1.0
LINE_WIDTH_M = 0.15


def lidar_by_distance(files: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(share of 1 m cells with a road-level return, returns per m^2) per ring of :data:`RINGS_M`, mean over
    ``files`` (AV2 lidar sweeps: x, y, z in the ego frame, metres)."""
    half = RINGS_M[-1]
    n = int(2 * half / CELL_M)
    centres = (np.arange(n) + 0.5) * CELL_M - half
    cell_r = np.hypot(*np.meshgrid(centres, centres, indexing="ij"))
    rings = [(cell_r >= a) & (cell_r < b) for a, b in itertools.pairwise(RINGS_M)]
    area = np.pi * np.diff(np.square(RINGS_M))
    occupied = np.zeros(len(rings))
    density = np.zeros(len(rings))
    for path in files:
        table = feather.read_table(path, columns=["x", "y", "z"])
        x, y, z = (np.asarray(table[c], dtype=np.float64) for c in ("x", "y", "z"))
        low = z < 0.0
        x, y = x[low], y[low]
        ix, iy = np.floor((x + half) / CELL_M).astype(int), np.floor((y + half) / CELL_M).astype(int)
        inside = (ix >= 0) & (ix < n) & (iy >= 0) & (iy < n)
        grid = np.zeros((n, n), dtype=bool)
        grid[ix[inside], iy[inside]] = True
        r = np.hypot(x, y)
        occupied += [grid[ring].mean() for ring in rings]
        density += np.histogram(r, bins=RINGS_M)[0] / area
    return occupied / len(files), density / len(files)


def one_pixel_distance(intrinsics: Path) -> dict[str, float]:
    """Per camera, the distance (m) at which a :data:`LINE_WIDTH_M` line covers one pixel: ``fx * w``."""
    table = feather.read_table(intrinsics).to_pandas()
    return {str(row.sensor_name): float(row.fx_px) * LINE_WIDTH_M for row in table.itertuples()
            if str(row.sensor_name).startswith("ring_")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--world", type=Path, required=True, help="a synthetic world's root (its logs/ folder inside)")
    parser.add_argument("--real", default=None, help="glob of real AV2 lidar sweeps (recursive **)")
    parser.add_argument("--sweeps", type=int, default=60, help="synthetic sweeps, evenly spaced over the world's")
    args = parser.parse_args()
    synth_files = sorted(glob.glob(str(args.world / "logs" / "*" / "sensors" / "lidar" / "*.feather")))
    if not synth_files:
        raise SystemExit(f"{args.world}: no logs/*/sensors/lidar/*.feather (not a synthetic world's root?)")
    synth_files = synth_files[:: max(1, len(synth_files) // args.sweeps)][: args.sweeps]
    real_files = sorted(glob.glob(args.real, recursive=True)) if args.real else []
    if args.real and not real_files:
        raise SystemExit(f"--real {args.real}: no files match")
    s_occ, s_den = lidar_by_distance(synth_files)
    print(f"LiDAR returns below the ego origin (z < 0 m), synthetic {len(synth_files)} sweeps"
          + (f", real {len(real_files)} sweeps" if real_files else ""))
    if real_files:
        r_occ, r_den = lidar_by_distance(real_files)
        print("ring (m)   cells with a return: synth / real   returns per m^2: synth / real (ratio)")
        for k in range(len(s_occ)):
            print(f"{RINGS_M[k]:3d}-{RINGS_M[k + 1]:3d}    {s_occ[k] * 100:5.1f} % / {r_occ[k] * 100:5.1f} %"
                  f"             {s_den[k]:7.3f} / {r_den[k]:7.3f} (x{s_den[k] / r_den[k]:.2f})")
    else:
        for k in range(len(s_occ)):
            print(f"{RINGS_M[k]:3d}-{RINGS_M[k + 1]:3d} m: cells with a return {s_occ[k] * 100:5.1f} %, "
                  f"returns per m^2 {s_den[k]:.3f}")
    synth_cal = next(args.world.glob("logs/*/calibration/intrinsics.feather"))
    synth_px = one_pixel_distance(synth_cal)
    line = f"cameras: a {LINE_WIDTH_M} m line covers one pixel out to {min(synth_px.values()):.1f}-" \
           f"{max(synth_px.values()):.1f} m (synthetic)"
    if real_files:
        real_cal = next(Path(real_files[0]).parents[2].glob("calibration/intrinsics.feather"), None)
        if real_cal is not None:
            real_px = one_pixel_distance(real_cal)
            line += f", {min(real_px.values()):.0f}-{max(real_px.values()):.0f} m (real; x" \
                    f"{np.mean(list(real_px.values())) / np.mean(list(synth_px.values())):.1f})"
    print(line)


if __name__ == "__main__":
    main()
