"""bf16-mixed against fp32 on the main job, over seeds: what bf16 buys (seconds per step) and costs (held-out
scores) on this machine's CPU.

Reads the records of the six trainings made by the harness itself,

    python -m topomask.run -m seed=0,1,2 trainer.precision=32-true,bf16-mixed

(rerun the same command to resume a killed sweep), and prints, per precision and seed, the record's CPU kind,
seconds per training step (the fit's wall time over its steps, from the training record; and its CPU seconds, all
threads, which another job sharing the machine inflates less) and the held-out v1.1 mask DET_l, OLS_l and IoU_lane
(x100); then mean ± sample std over the seeds, and the bf16 / fp32 ratios of the mean step times. A training
not yet recorded is listed as missing. Example::

    python benchmarks/precision_main_job.py                # the table, Markdown
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

from topomask.harness.records import read_record
from topomask.harness.status import cell_record
from topomask.harness.sweeps import sweep_cells

PRECISIONS = ("32-true", "bf16-mixed")
METRICS = ("DET_l", "OLS_l", "IoU_lane")


def rows(seeds: list[int]) -> list[dict]:
    """One row per (precision, seed): CPU kind, s/step and the mask metrics (None where not recorded)."""
    out = []
    for precision in PRECISIONS:
        cells = sweep_cells(None, [f"seed={','.join(map(str, seeds))}", f"trainer.precision={precision}"])
        for cell in cells:
            record = cell_record(cell)
            row = {"precision": precision, "seed": int(cell.cfg.seed), "cpu_kind": None, "s_per_step": None,
                   "cpu_s_per_step": None, **dict.fromkeys(METRICS)}
            if record is not None:
                trained = read_record(Path(record.extra["trained_dir"]))
                steps = trained.steps - (trained.resumed_from_step or 0)
                row["cpu_kind"] = trained.hardware.get("cpu_kind")
                row["s_per_step"] = trained.timings_s["fit"] / steps
                row["cpu_s_per_step"] = trained.timings_s["fit_cpu"] / steps
                row |= {m: 100.0 * record.metrics["mask"]["v1.1"][m] for m in METRICS}
            out.append(row)
    return out


def _mean_std(values: list[float]) -> str:
    if not values:
        return "--"
    spread = statistics.stdev(values) if len(values) > 1 else float("nan")
    return f"{statistics.mean(values):.2f} ± {spread:.2f}"


def markdown(table: list[dict]) -> str:
    lines = ["| precision | seed | CPU kind | s/step | CPU s/step | mask DET_l | mask OLS_l | mask IoU_lane |",
             "|---|---|---|---|---|---|---|---|"]
    for r in table:
        if r["s_per_step"] is None:
            lines.append(f"| {r['precision']} | {r['seed']} | missing | | | | | |")
            continue
        lines.append(f"| {r['precision']} | {r['seed']} | {r['cpu_kind']} | {r['s_per_step']:.3f} | "
                     f"{r['cpu_s_per_step']:.3f} | " + " | ".join(f"{r[m]:.1f}" for m in METRICS) + " |")
    means: dict[str, dict[str, float]] = {}
    for precision in PRECISIONS:
        done = [r for r in table if r["precision"] == precision and r["s_per_step"] is not None]
        means[precision] = {k: statistics.mean([r[k] for r in done]) for k in ("s_per_step", "cpu_s_per_step")
                            } if done else {}
        lines.append(f"| **{precision}** | mean ± std ({len(done)}) | | "
                     + " | ".join(_mean_std([r[k] for r in done]) for k in ("s_per_step", "cpu_s_per_step", *METRICS))
                     + " |")
    if all(means.values()):
        wall, cpu = (means["bf16-mixed"][k] / means["32-true"][k] for k in ("s_per_step", "cpu_s_per_step"))
        lines += ["", f"bf16-mixed / fp32 mean seconds per step: x{wall:.2f} wall, x{cpu:.2f} CPU"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = parser.parse_args(argv)
    print(markdown(rows(args.seeds)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
