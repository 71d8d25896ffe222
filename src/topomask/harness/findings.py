"""The paper's findings measured at one scale: claims as data, effects over seeds, verdicts, and the files.

A findings file (``conf/findings/<scale>.yaml``) names the sweep set (sweep -> extra overrides, beyond
``+scale=<scale> seed=<seeds>``), the cells cut for the compute budget, where the scale departs from the paper's
setting (``deviations``), and the claims. A claim holds one or more
**effects**, each a signed sum of table cells of one sweep: ``sum(plus) - sum(minus)`` of one metric (x100, as
the tables show it), which the claim predicts to be positive. Cells are selected on the tidy fields of the sweep's
records (:func:`topomask.harness.tables.collect`: the sweep's ``report.fields``, plus ``output_type``,
``topology``, ``metric``), baselines included.

Per effect and seed the value is computed from that seed's records; over the seeds, the mean and the two-sided 95%
Student-t interval (``n - 1`` degrees of freedom; no interval below two seeds). **Verdict rule** (stated in
FINDINGS.md too):

* an effect predicted positive (``expect: positive``, the default) is *reproduced* when its interval lies above 0,
  *not reproduced* when it lies below 0, and *inconclusive* otherwise (the interval holds 0, fewer than two seeds,
  or a cell without a record);
* an effect predicted flat (``expect: flat``, with a ``tolerance`` in table points) is *reproduced* when its
  interval lies within ``[-tolerance, +tolerance]``, *not reproduced* when it lies wholly outside, and
  *inconclusive* otherwise;
* a claim is *reproduced* when all its effects are, *not reproduced* when any of them is not, and *inconclusive*
  otherwise.

:func:`write_findings` writes ``FINDINGS.md`` and ``manifest.json`` (every cell: its table, overrides, the exact
command that makes it from an empty folder (naming its precision), its precision and the CPU kind its record was
made on, its training minutes, its recorded metrics, the commits its record was made at) from the records alone, so
regenerating them from the same records gives the same bytes. Both name the command that produced them and the
commits the records were made at (never the commit of the report run, which would change the bytes). The manifest
holds everything the report reads from a record, so a checkout without the run folders restores the records from it
(:mod:`topomask.harness.restore`) and regenerates the same files.
"""

from __future__ import annotations

import json
import math
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import pandas as pd
from omegaconf import OmegaConf
from scipy import stats

from topomask.baselines import BASELINE_TYPES
from topomask.harness.records import RunRecord, read_record
from topomask.harness.status import cell_record
from topomask.harness.sweeps import Cell, sweep_cells, sweep_file
from topomask.harness.tables import TableSpec, collect
from topomask.io import write_bytes_atomic

VERDICTS = ("reproduced", "not reproduced", "inconclusive")
CONFIDENCE = 0.95
VERDICT_RULE = (
    "An effect the paper predicts positive is **reproduced** when its 95% interval over seeds (two-sided Student "
    "t, n - 1 degrees of freedom) lies above 0, **not reproduced** when it lies below 0, and **inconclusive** "
    "otherwise (the interval holds 0, fewer than two seeds, or a cell without a record). An effect the paper "
    "predicts flat (marked 'flat within ±t') is reproduced when its interval lies within [-t, +t], not reproduced "
    "when it lies wholly outside, inconclusive otherwise. A claim is reproduced when all its effects are, not "
    "reproduced when any of them is not, and inconclusive otherwise.")
EXPECTATIONS = ("positive", "flat")
SELECTOR_DEFAULTS = ("output_type", "topology", "metric")


@dataclass(frozen=True)
class Effect:
    """``sum(plus) - sum(minus)`` over cells of ``sweep`` (x100), predicted > 0.

    Attributes:
        plus, minus: cell selectors, ``{tidy field: value}``, over ``defaults`` (``output_type``, ``topology``,
            ``metric``); each must match exactly one cell per seed.
        paper: the paper's value of the same effect (x100), or None where the paper lacks a cell.
        expect / tolerance: ``positive`` (the claim predicts > 0) or ``flat`` (within ``+-tolerance``, x100).
    """

    name: str
    sweep: str
    plus: tuple[Mapping[str, Any], ...]
    minus: tuple[Mapping[str, Any], ...]
    defaults: Mapping[str, Any] = field(default_factory=dict)
    paper: float | None = None
    paper_source: str = ""
    expect: str = "positive"
    tolerance: float = 0.0

    def selectors(self) -> list[tuple[int, dict[str, Any]]]:
        """``(sign, full selector)`` of every term."""
        return [(sign, {**self.defaults, **sel}) for sign, group in ((1, self.plus), (-1, self.minus)) for sel in group]


@dataclass(frozen=True)
class Claim:
    id: str
    title: str
    paper_tables: tuple[str, ...]
    effects: tuple[Effect, ...]


def _overrides(value: Any) -> tuple[str, ...]:
    """A sweep's extra overrides: a list of override strings (quote those with commas in YAML), or one string of
    whitespace-separated overrides."""
    if value is None:
        return ()
    return tuple(shlex.split(value)) if isinstance(value, str) else tuple(str(v) for v in value)


@dataclass(frozen=True)
class FindingsSpec:
    """A findings file (module docstring)."""

    scale: str
    seeds: tuple[int, ...]
    sweeps: Mapping[str, tuple[str, ...]]
    claims: tuple[Claim, ...]
    cuts: tuple[str, ...] = ()
    deviations: tuple[str, ...] = ()
    source: str = ""
    unrecorded_cpu_kind: str = "unknown"

    @classmethod
    def load(cls, path: str | Path) -> FindingsSpec:
        """Parse ``path``; every effect's sweep must be in ``sweeps``.

        Raises:
            ValueError: a missing key or an effect on a sweep outside the set (naming the file and the claim).
        """
        data = OmegaConf.to_container(OmegaConf.load(path), resolve=True)
        assert isinstance(data, dict)
        for key in ("scale", "seeds", "sweeps", "claims"):
            if key not in data:
                raise ValueError(f"{path}: missing key {key!r} (a findings file has scale, seeds, sweeps, claims)")
        claims = []
        for claim in data["claims"]:
            effects = []
            for item in claim["effects"]:
                if item["sweep"] not in data["sweeps"]:
                    raise ValueError(f"{path}: claim {claim['id']}: effect {item['name']!r} uses sweep "
                                     f"{item['sweep']!r}, which is not in the file's sweeps")
                effects.append(Effect(
                    name=str(item["name"]), sweep=str(item["sweep"]),
                    plus=tuple(item.get("plus") or ()), minus=tuple(item.get("minus") or ()),
                    defaults={k: item[k] for k in SELECTOR_DEFAULTS if k in item},
                    paper=None if item.get("paper") is None else float(item["paper"]),
                    paper_source=str(item.get("paper_source", "")), expect=str(item.get("expect", "positive")),
                    tolerance=float(item.get("tolerance", 0.0))))
                if effects[-1].expect not in EXPECTATIONS:
                    raise ValueError(f"{path}: claim {claim['id']}: effect {item['name']!r}: expect must be one of "
                                     f"{list(EXPECTATIONS)}, got {effects[-1].expect!r}")
            claims.append(Claim(str(claim["id"]), str(claim["title"]), tuple(claim.get("paper_tables") or ()),
                                tuple(effects)))
        return cls(scale=str(data["scale"]), seeds=tuple(int(s) for s in data["seeds"]),
                   sweeps={str(k): _overrides(v) for k, v in data["sweeps"].items()}, claims=tuple(claims),
                   cuts=tuple(data.get("cuts") or ()), deviations=tuple(data.get("deviations") or ()),
                   source=str(path), unrecorded_cpu_kind=str(data.get("unrecorded_cpu_kind", "unknown")))

    def overrides(self, sweep: str) -> list[str]:
        """The command-line overrides of ``sweep`` in this findings set (``+scale``, seeds, cuts); a sweep of
        ``task: prepare`` (split statistics: no training, nothing seeded) gets no seed axis."""
        seeds = [] if sweep_file(sweep).get("task") == "prepare" else ["seed=" + ",".join(map(str, self.seeds))]
        return [f"+scale={self.scale}", *seeds, *self.sweeps[sweep]]

    def command(self, sweep: str) -> str:
        """The command that runs ``sweep``'s cells (all seeds)."""
        return " ".join(["python -m topomask.run", f"sweeps={sweep}", *self.overrides(sweep)])


@dataclass(frozen=True)
class EffectResult:
    """An effect measured: per-seed values (NaN: a cell without a record), mean, interval, verdict."""

    effect: Effect
    per_seed: Mapping[int, float]
    mean: float
    low: float
    high: float
    n: int
    verdict: str


def interval(values: Sequence[float], confidence: float = CONFIDENCE) -> tuple[float, float, float, int]:
    """``(mean, low, high, n)`` of the finite ``values``: the two-sided Student-t interval (NaN bounds below two
    values; zero width when all values are equal)."""
    finite = [v for v in values if math.isfinite(v)]
    n = len(finite)
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    mean = sum(finite) / n
    if n < 2:
        return mean, math.nan, math.nan, n
    sd = math.sqrt(sum((v - mean) ** 2 for v in finite) / (n - 1))
    half = float(stats.t.ppf(0.5 + confidence / 2, n - 1)) * sd / math.sqrt(n)
    return mean, mean - half, mean + half, n


def effect_verdict(low: float, high: float, complete: bool, expect: str = "positive", tolerance: float = 0.0
                   ) -> str:
    """The effect rule of :data:`VERDICT_RULE`."""
    if not complete or not (math.isfinite(low) and math.isfinite(high)):
        return "inconclusive"
    if expect == "flat":
        if -tolerance <= low and high <= tolerance:
            return "reproduced"
        return "not reproduced" if low > tolerance or high < -tolerance else "inconclusive"
    if low > 0:
        return "reproduced"
    if high < 0:
        return "not reproduced"
    return "inconclusive"


def claim_verdict(verdicts: Sequence[str]) -> str:
    """The claim rule of :data:`VERDICT_RULE`."""
    if verdicts and all(v == "reproduced" for v in verdicts):
        return "reproduced"
    if any(v == "not reproduced" for v in verdicts):
        return "not reproduced"
    return "inconclusive"


def _table_spec(sweep: str) -> TableSpec:
    """The sweep's table spec with no filter and every baseline kept (effects select their cells themselves)."""
    spec = TableSpec.from_config(sweep_file(sweep).report, source=f"sweeps/{sweep}.yaml")
    return replace(spec, where={}, baselines=tuple(BASELINE_TYPES))


def sweep_tidy(spec: FindingsSpec, sweep: str, cells: list[Cell] | None = None,
               records: Sequence[RunRecord | None] | None = None) -> tuple[pd.DataFrame, list[Cell], list[Cell]]:
    """``(tidy rows of the records, every cell, cells without a record)`` of ``sweep`` in ``spec`` (``cells``: the
    sweep's cells when already composed; ``records``: their records, in their order, when already read)."""
    cells = sweep_cells(sweep, spec.overrides(sweep)) if cells is None else cells
    tidy, missing = collect(_table_spec(sweep), cells, records)
    return tidy, cells, missing


def measure(effect: Effect, tidy: pd.DataFrame, seeds: Sequence[int], scale: float = 100.0) -> EffectResult:
    """``effect`` per seed on ``tidy`` (a sweep's tidy rows), its interval and verdict.

    Raises:
        ValueError: a selector names a field the records lack, or matches several rows of one seed.
    """
    per_seed: dict[int, float] = {}
    for seed in seeds:
        total = 0.0
        for sign, selector in effect.selectors():
            rows = tidy[tidy["seed"] == seed] if not tidy.empty else tidy
            for key, value in selector.items():
                if not rows.empty and key not in rows:
                    raise ValueError(f"effect {effect.name!r}: no field {key!r} in sweep {effect.sweep}'s records "
                                     f"(fields: {sorted(rows.columns)})")
                rows = rows[rows[key] == value] if not rows.empty else rows
            if len(rows) > 1:
                raise ValueError(f"effect {effect.name!r}: selector {selector} matches {len(rows)} rows of seed "
                                 f"{seed} in sweep {effect.sweep} (add fields to select one cell)")
            total = total + sign * float(rows["value"].iloc[0]) * scale if len(rows) == 1 else math.nan
        per_seed[seed] = total
    mean, low, high, n = interval(list(per_seed.values()))
    verdict = effect_verdict(low, high, n == len(seeds), effect.expect, effect.tolerance)
    return EffectResult(effect, per_seed, mean, low, high, n, verdict)


def _fmt(value: float | None, digits: int = 1) -> str:
    return "--" if value is None or not math.isfinite(value) else f"{value:+.{digits}f}"


def made_at(record: RunRecord | None) -> list[str]:
    """The commits (12 hex digits, ``-dirty`` for a dirty tree) ``record`` was made at: its own, or for a record
    restored from a manifest (:mod:`topomask.harness.restore`) those the manifest gives for it."""
    if record is None:
        return []
    if "restored" in record.extra:
        return list(record.extra["restored"]["made_at"])
    if not record.git.get("commit"):
        return []
    return [str(record.git["commit"])[:12] + ("-dirty" if record.git.get("dirty") else "")]


def record_commits(cells: Sequence[Cell], records: Sequence[RunRecord | None] | None = None) -> list[str]:
    """The commits the records of ``cells`` were made at (:func:`made_at`), sorted (``records``: the cells' records,
    in their order, where already read)."""
    records = [cell_record(cell) for cell in cells] if records is None else records
    return sorted({commit for record in records for commit in made_at(record)})


def _train_minutes(record: RunRecord | None) -> dict[str, float | int | None]:
    """The wall and CPU minutes of the training behind a cell's ``record`` and the steps they cover (None where not
    recorded).

    The minutes are those of the training's final attempt (the record's fit timings). A training resumed from a
    checkpoint ran its first ``resumed_from_step`` steps in earlier, untimed attempts, so ``train_timed_steps``
    says how many of its steps the minutes cover.
    """
    if record is not None and "restored" in record.extra:
        return dict(record.extra["restored"]["train_minutes"])
    trained_dir = None if record is None else record.extra.get("trained_dir")
    trained = None if trained_dir is None else read_record(Path(trained_dir))
    if trained is None:
        return {"train_wall_min": None, "train_cpu_min": None, "train_timed_steps": None}
    timings = trained.timings_s
    cpu = timings.get("fit_cpu")
    timed = None if trained.steps is None else trained.steps - (trained.resumed_from_step or 0)
    return {"train_wall_min": round(float(timings["fit"]) / 60, 2),
            "train_cpu_min": None if cpu is None else round(float(cpu) / 60, 2),
            "train_timed_steps": timed}


TRAIN_MINUTES_NOTE = ("train_wall_min and train_cpu_min: wall-clock and CPU minutes of the cell's training in its "
                      "final attempt, which ran train_timed_steps of its steps (a training resumed from a "
                      "checkpoint ran the others in earlier attempts, not timed); null for a cell without a training")


def cell_precision(cell: Cell, record: RunRecord | None) -> str | None:
    """The training precision of ``cell`` (its record's resolved ``trainer.precision``, else the composed one);
    None for a cell that trains nothing (``task=prepare``)."""
    if cell.cfg.get("task") == "prepare":
        return None
    trainer = (record.config.get("trainer") or {}) if record is not None else {}
    return str(trainer.get("precision") or cell.cfg.trainer.precision)


def record_cpu_kind(spec: FindingsSpec, record: RunRecord | None) -> str | None:
    """The CPU kind ``record`` was made on: its own (``hardware.cpu_kind``), the manifest's for a restored record,
    else the findings file's ``unrecorded_cpu_kind`` (records made before records named it); None without a
    record."""
    if record is None:
        return None
    if "restored" in record.extra and record.extra["restored"].get("cpu_kind"):
        return str(record.extra["restored"]["cpu_kind"])
    return str(record.hardware.get("cpu_kind") or spec.unrecorded_cpu_kind)


def cell_command(cell: Cell, precision: str | None) -> str:
    """The command that reruns ``cell``, naming its precision (a training key the CPU recipe could set
    otherwise on another version) unless its overrides already do."""
    named = any(o.startswith("trainer.precision=") for o in cell.overrides)
    extra = [] if precision is None or named else [f"trainer.precision={precision}"]
    return " ".join(["python -m topomask.run", *cell.overrides, *extra])


def manifest(spec: FindingsSpec, cells: Mapping[str, Sequence[Cell]], command: str,
             records: Mapping[str, Sequence[RunRecord | None]]) -> dict[str, Any]:
    """``manifest.json``'s content: every cell of every sweep of the set, with its exact command, its precision
    and the CPU kind its record was made on (``records``: sweep -> its cells' records, in their order)."""
    rows = []
    for sweep, sweep_cells_ in cells.items():
        for cell, record in zip(sweep_cells_, records[sweep], strict=True):
            precision = cell_precision(cell, record)
            rows.append({
                "table": sweep,
                "overrides": list(cell.overrides),
                "command": cell_command(cell, precision),
                "precision": precision,
                "cpu_kind": record_cpu_kind(spec, record),
                **_train_minutes(record),
                "metrics": None if record is None else record.metrics,
                "record_commits": made_at(record),
            })
    every = [c for group in cells.values() for c in group]
    commits = record_commits(every, [record for sweep in cells for record in records[sweep]])
    return {"scale": spec.scale, "seeds": list(spec.seeds), "command": command, "record_commits": commits,
            "train_minutes": TRAIN_MINUTES_NOTE, "cells": rows}


VERIFY_RULE = (
    "`python -m topomask.findings <findings file> --verify CELL...` reruns cells from an empty folder and compares "
    "them with the manifest. On the CPU kind a cell was made on (or for a cell that trains nothing) the rerun must "
    "be **exact**, bit for bit: the determinism rule. On another CPU kind the fp32 kernels sum in another order and "
    "a training drifts, so there the claim is only that every metric lies **within** twice the sample standard "
    "deviation of that cell over its seeds; the rerun's metrics also replace the cell's in the effects, and a "
    "verdict that changes is reported as a flip.")


def made_where(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """FINDINGS.md's table of where the cells were made: per table, its recorded cells by precision and CPU
    kind."""
    counts: dict[tuple[str, str, str], int] = {}
    for row in rows:
        if row.get("metrics") is None:
            continue
        key = (str(row["table"]), str(row.get("precision") or "none (no training)"), str(row.get("cpu_kind")))
        counts[key] = counts.get(key, 0) + 1
    lines = ["| table | precision | CPU kind | cells |", "|---|---|---|---|"]
    return lines + [f"| {table} | {precision} | {kind} | {n} |" for (table, precision, kind), n in counts.items()]


def findings_markdown(spec: FindingsSpec, results: Mapping[str, list[EffectResult]], command: str,
                      commits: Sequence[str], missing: int, total: int,
                      rows: Sequence[Mapping[str, Any]] = ()) -> str:
    """``FINDINGS.md``: per claim the paper's numbers, ours with their intervals, and the verdicts; then where
    the cells were made (``rows``: the manifest's cells) and how to verify them on another machine."""
    lines = [f"# The paper's findings at {spec.scale.upper()} scale", "",
             f"Generated by `{command}` from the run records (made at commit(s) "
             f"{', '.join(commits) or 'none yet'}); every number is x100, mean over seeds {list(spec.seeds)}, with "
             "its 95% interval. Tables: the files beside this one; every cell and its command: `manifest.json`.", "",
             "**Verdict rule.** " + VERDICT_RULE, ""]
    if missing:
        lines += [f"**{missing} of {total} cells have no record yet**: their effects are inconclusive.", ""]
    if spec.cuts:
        lines += ["**Cells cut for the compute budget:**", "", *[f"- {cut}" for cut in spec.cuts], ""]
    if spec.deviations:
        lines += ["**Where this scale departs from the paper's setting:**", "",
                  *[f"- {item}" for item in spec.deviations], ""]
    lines += ["| claim | paper tables | verdict |", "|---|---|---|"]
    for claim in spec.claims:
        verdict = claim_verdict([r.verdict for r in results[claim.id]])
        lines.append(f"| {claim.title} | {', '.join(claim.paper_tables)} | {verdict} |")
    for claim in spec.claims:
        verdict = claim_verdict([r.verdict for r in results[claim.id]])
        lines += ["", f"## {claim.title}", "", f"Paper tables {', '.join(claim.paper_tables)}. Verdict: **{verdict}**.",
                  "", "| effect | sweep | paper | ours (mean) | 95% interval | seeds | verdict |",
                  "|---|---|---|---|---|---|---|"]
        for result in results[claim.id]:
            effect = result.effect
            what = ", ".join(f"{k}={v}" for k, v in effect.defaults.items())
            if effect.expect == "flat":
                what += f"; flat within ±{effect.tolerance:g}"
            lines.append(f"| {effect.name} ({what}) | {effect.sweep} | {_fmt(effect.paper)} | {_fmt(result.mean)} | "
                         f"[{_fmt(result.low)}, {_fmt(result.high)}] | {result.n} | {result.verdict} |")
        sources = [r.effect.paper_source for r in results[claim.id] if r.effect.paper_source]
        if sources:
            lines += ["", "Paper numbers: " + "; ".join(dict.fromkeys(sources)) + "."]
    lines += ["", "## Where the cells were made", "",
              "Each cell's precision and the CPU kind (`topomask.harness.machine.cpu_kind`: the instruction-set "
              "class that decides the kernels) its record was made on; `manifest.json` gives them per cell.", "",
              *made_where(rows), "", "**Verifying on another machine.** " + VERIFY_RULE]
    return "\n".join(lines) + "\n"


def measure_claims(spec: FindingsSpec, tidy: Mapping[str, pd.DataFrame]) -> dict[str, list[EffectResult]]:
    """Every claim's effects measured on ``tidy`` (sweep -> its tidy rows)."""
    return {claim.id: [measure(e, tidy[e.sweep], spec.seeds) for e in claim.effects] for claim in spec.claims}


@dataclass(frozen=True)
class ManifestRecord:
    """The part of a record the tables read (its kind and metrics), taken from a manifest row."""

    kind: str
    metrics: dict[str, Any]


def manifest_verdicts(spec: FindingsSpec, cells: Mapping[str, Sequence[Cell]], rows: Sequence[Mapping[str, Any]],
                      replaced: Mapping[tuple[str, ...], Mapping[str, Any]] | None = None) -> dict[str, str]:
    """``{"<claim id>: <effect name>": verdict}`` measured from a manifest's ``rows`` for the cells of the effects'
    sweeps (``cells``: sweep -> its composed cells), with the metrics of the cells whose overrides are keys of
    ``replaced`` taken from there instead (a cell rerun elsewhere)."""
    by_overrides = {tuple(r["overrides"]): r for r in rows}
    tidy: dict[str, pd.DataFrame] = {}
    for sweep in {e.sweep for claim in spec.claims for e in claim.effects}:
        records: list[ManifestRecord | None] = []
        for cell in cells[sweep]:
            row = by_overrides.get(tuple(cell.overrides))
            metrics = (replaced or {}).get(tuple(cell.overrides), None if row is None else row.get("metrics"))
            records.append(None if metrics is None else ManifestRecord("eval", dict(metrics)))
        tidy[sweep], _, _ = sweep_tidy(spec, sweep, list(cells[sweep]), records)  # type: ignore[arg-type]
    return {f"{claim_id}: {r.effect.name}": r.verdict
            for claim_id, results in measure_claims(spec, tidy).items() for r in results}


def write_findings(spec: FindingsSpec, out_dir: Path, command: str,
                   composed: Mapping[str, list[Cell]] | None = None,
                   records: Mapping[str, Sequence[RunRecord | None]] | None = None) -> dict[str, Any]:
    """Measure every claim of ``spec`` from the records and write ``<out_dir>/FINDINGS.md`` and
    ``manifest.json`` (atomically); ``composed``: sweep -> its cells, where already composed (composing is the slow
    part); ``records``: sweep -> those cells' records, in their order, where already read (each lookup hashes the
    resolved config). Returns ``{"paths", "results", "missing", "total"}``.

    The manifest keeps the records' key order (metrics as the evaluator wrote them, not sorted), since the tables'
    CSV rows follow it: records restored from the manifest give the same tables, byte for byte."""
    tidy: dict[str, pd.DataFrame] = {}
    cells: dict[str, list[Cell]] = {}
    read: dict[str, Sequence[RunRecord | None]] = {}
    missing = 0
    for sweep in spec.sweeps:
        given_cells = (composed or {}).get(sweep)
        cells[sweep] = sweep_cells(sweep, spec.overrides(sweep)) if given_cells is None else given_cells
        given = (records or {}).get(sweep) if given_cells is not None else None
        read[sweep] = [cell_record(cell) for cell in cells[sweep]] if given is None else given
        tidy[sweep], _, lacking = sweep_tidy(spec, sweep, cells[sweep], read[sweep])
        missing += len(lacking)
    results = measure_claims(spec, tidy)
    total = sum(len(c) for c in cells.values())
    content = manifest(spec, cells, command, read)
    md = findings_markdown(spec, results, command, content["record_commits"], missing, total, content["cells"])
    paths = {"md": write_bytes_atomic(out_dir / "FINDINGS.md", md.encode()),
             "manifest": write_bytes_atomic(out_dir / "manifest.json",
                                            (json.dumps(content, indent=1) + "\n").encode())}
    return {"paths": paths, "results": results, "missing": missing, "total": total}
