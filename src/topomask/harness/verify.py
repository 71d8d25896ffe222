"""Regenerating findings cells on another machine, honestly: compare a cell rerun from an empty folder with the
metrics its committed ``manifest.json`` row holds.

The determinism rule is bitwise on one CPU kind (:mod:`topomask.harness.machine`): same config, seed and kind, same
metrics. Across kinds a training's kernels sum in another order and its metrics drift, so a rerun there can only
claim to lie within the cell's own seed-to-seed spread:

* **exact**: the rerun was made on the cell's CPU kind, or the cell trains nothing (a ``task=prepare`` cell: split
  statistics, the same on any machine). Every metric must equal the manifest's, bit for bit.
* **within**: another CPU kind. Per metric, the difference from the manifest next to twice the sample standard
  deviation (ddof 1) of that metric over the cell's seeds (the manifest rows with the same overrides but ``seed=``);
  the claim is that every difference lies within it.

Either way the rerun's metrics also replace the cell's in the findings (:func:`flipped_verdicts`): an effect whose
verdict changes is reported as such.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

EXACT: Final[str] = "exact"
WITHIN: Final[str] = "within"


@dataclass(frozen=True)
class MetricDifference:
    """One metric of a rerun cell next to the manifest's value and the cell's seed spread (``two_sigma``: twice
    the sample standard deviation over the cell's seeds; None where fewer than 2 seeds have the metric)."""

    name: str
    manifest: float
    rerun: float | None
    two_sigma: float | None

    @property
    def difference(self) -> float | None:
        return None if self.rerun is None else self.rerun - self.manifest

    def holds(self, rule: str) -> bool:
        """Whether this metric meets ``rule`` (:data:`EXACT`: equal; :data:`WITHIN`: inside twice sigma)."""
        if self.rerun is None:
            return False
        if rule == EXACT:
            return self.rerun == self.manifest or (math.isnan(self.rerun) and math.isnan(self.manifest))
        return self.two_sigma is not None and abs(self.rerun - self.manifest) <= self.two_sigma


@dataclass(frozen=True)
class CellCheck:
    """A rerun cell compared with its manifest row under ``rule`` (module docstring)."""

    command: str
    rule: str
    cell_cpu_kind: str | None
    rerun_cpu_kind: str
    metrics: list[MetricDifference] = field(default_factory=list)

    @property
    def failed(self) -> list[MetricDifference]:
        return [m for m in self.metrics if not m.holds(self.rule)]

    @property
    def passed(self) -> bool:
        return bool(self.metrics) and not self.failed


def flat_metrics(metrics: Mapping[str, Any], prefix: str = "") -> Iterator[tuple[str, float]]:
    """``(path, value)`` of every number in a record's nested metrics (``mask/v1.1/DET_l``), in the record's order."""
    for key, value in metrics.items():
        path = f"{prefix}/{key}" if prefix else str(key)
        if isinstance(value, Mapping):
            yield from flat_metrics(value, path)
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            yield path, float(value)


def without_seed(overrides: Sequence[str]) -> tuple[str, ...]:
    """A cell's overrides without its ``seed=`` (the key its seed siblings share)."""
    return tuple(o for o in overrides if not o.startswith("seed="))


def seed_siblings(row: Mapping[str, Any], rows: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The manifest rows of ``row``'s cell over every seed (``row`` included) that have metrics."""
    key = (row["table"], without_seed(row["overrides"]))
    return [r for r in rows if (r["table"], without_seed(r["overrides"])) == key and r.get("metrics") is not None]


def rule_for(row: Mapping[str, Any], rerun_cpu_kind: str) -> str:
    """:data:`EXACT` where the rerun ran on the cell's CPU kind or the cell trains nothing (no precision), else
    :data:`WITHIN`."""
    return EXACT if row.get("precision") is None or row.get("cpu_kind") == rerun_cpu_kind else WITHIN


def check_cell(row: Mapping[str, Any], rows: Sequence[Mapping[str, Any]], rerun: Mapping[str, Any],
               rerun_cpu_kind: str) -> CellCheck:
    """Compare the rerun metrics ``rerun`` of manifest row ``row`` (``rows``: the whole manifest) with the row."""
    spread: dict[str, list[float]] = {}
    for sibling in seed_siblings(row, rows):
        for name, value in flat_metrics(sibling["metrics"]):
            spread.setdefault(name, []).append(value)
    rerun_flat = dict(flat_metrics(rerun))
    metrics = []
    for name, value in flat_metrics(row["metrics"]):
        values = [v for v in spread.get(name, []) if math.isfinite(v)]
        two_sigma = 2.0 * statistics.stdev(values) if len(values) >= 2 else None
        metrics.append(MetricDifference(name, value, rerun_flat.get(name), two_sigma))
    return CellCheck(row["command"], rule_for(row, rerun_cpu_kind), row.get("cpu_kind"), rerun_cpu_kind, metrics)


def check_lines(check: CellCheck, shown: int = 8) -> list[str]:
    """Human-readable lines of ``check``: the verdict, then the metrics that fail (at most ``shown``) or, for a
    passing cross-kind check, the largest differences relative to their spread."""
    verdict = "PASS" if check.passed else "FAIL"
    where = (f"cell made on {check.cell_cpu_kind or 'an unrecorded CPU kind'}, rerun on {check.rerun_cpu_kind}")
    lines = [f"[topomask] verify {verdict} ({check.rule}; {where}): {check.command}"]
    if check.rule == EXACT:
        lines.append(f"  {len(check.metrics) - len(check.failed)} of {len(check.metrics)} metrics bitwise equal")
    else:
        lines.append(f"  {len(check.metrics) - len(check.failed)} of {len(check.metrics)} metrics within twice "
                     "the sample std of the cell's seeds")
    listed = check.failed or (sorted(check.metrics, key=_relative, reverse=True) if check.rule == WITHIN else [])
    for m in listed[:shown]:
        diff = "missing" if m.difference is None else f"{m.difference:+.4f}"
        bound = "" if check.rule == EXACT else f" (2 sigma {'n/a' if m.two_sigma is None else f'{m.two_sigma:.4f}'})"
        lines.append(f"  {m.name}: manifest {m.manifest:.4f}, rerun "
                     f"{'--' if m.rerun is None else f'{m.rerun:.4f}'}, difference {diff}{bound}")
    return lines


def _relative(m: MetricDifference) -> float:
    if m.difference is None or not m.two_sigma:
        return math.inf if m.difference else 0.0
    return abs(m.difference) / m.two_sigma
