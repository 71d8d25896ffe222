"""Where one main-job run falls in the main job's seed spread.

One seed is not a result: the CPU recipe's training is chaotic enough that a change in summation order (another
seed, another CPU kind) moves held-out mask DET_l by a factor of two. So the main job (``python -m topomask.run``
with no overrides but its seed and its progress bar) prints, after its table, each headline metric next to the
mean ± std of the same job over seeds 0-2 as the committed ``reports/main_job.csv`` holds it (``python -m
topomask.run sweeps=main_job``, then ``python -m topomask.report sweeps=main_job --baselines``; the README says
which CPU kind it was measured on).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import pandas as pd

MAIN_JOB_TABLE: Final[str] = "main_job"
HEADLINE: Final[tuple[tuple[str, str], ...]] = (("mask", "DET_l"), ("mask", "OLS_l"), ("mask", "IoU_lane"))
"""(output type, metric) pairs printed against the spread, v1.1 topology (the table's)."""
SAME_JOB: Final[tuple[str, ...]] = ("seed=", "trainer.enable_progress_bar=")
"""Overrides that leave a run the main job (its seed; what it shows while it runs)."""


def is_main_job(overrides: Sequence[str]) -> bool:
    """Whether a run with these command-line overrides is the main job (module docstring)."""
    return all(o.startswith(SAME_JOB) for o in overrides)


def spread_lines(metrics: Mapping[str, Any], table: Path) -> list[str]:
    """Lines placing ``metrics`` (a record's, v1.1 read) in the spread of ``table`` (the main-job CSV: columns
    ``output_type, metric, mean, std, n``, x100); none where the table is absent."""
    if not table.is_file():
        return []
    frame = pd.read_csv(table, comment="#")
    lines = [f"[topomask] this run against the main job over seeds ({table}, mean ± std, x100):"]
    for output_type, metric in HEADLINE:
        row = frame[(frame["output_type"] == output_type) & (frame["metric"] == metric)]
        value = metrics.get(output_type, {}).get("v1.1", {}).get(metric)
        if row.empty or value is None:
            continue
        mean, std, n = float(row["mean"].iloc[0]), float(row["std"].iloc[0]), int(row["n"].iloc[0])
        ours = 100.0 * float(value)
        where = (f"{(ours - mean) / std:+.1f} std from the mean" if std > 0 and math.isfinite(std)
                 else "no spread recorded")
        low, high = mean - std, mean + std
        inside = "inside" if low <= ours <= high else "outside"
        lines.append(f"  {output_type} {metric} {ours:.1f}: {n} seeds gave {mean:.1f} ± {std:.1f}, {inside} "
                     f"[{low:.1f}, {high:.1f}], {where}")
    return lines if len(lines) > 1 else []
