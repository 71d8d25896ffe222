"""``python -m topomask.report``: regenerate paper tables from the run records.

    python -m topomask.report sweeps=split_wise             # reports/split_wise.{csv,tex,md,png}
    python -m topomask.report sweeps=split_wise seed=0,1,2  # the same cells over three seeds (mean ± std)
    python -m topomask.report --all                         # every sweeps/*.yaml
    python -m topomask.report --status sweeps=split_wise    # done / running / failed / missing per cell
    python -m topomask.report sweeps=threshold --allow-partial   # '--' for cells without a record
    python -m topomask.report sweeps=split_wise --baselines # + empty / constant / retrieval baseline rows
    python -m topomask.report --findings conf/findings/cpu.yaml           # reports/cpu: tables, FINDINGS.md, manifest
    python -m topomask.report --findings conf/findings/cpu.yaml --status  # every cell of the findings sweeps
    python -m topomask.report sweeps=threshold logger=mlflow  # + the report files as artifacts of run sweep:threshold

Arguments with ``=`` are the same overrides the sweep was run with (``run``'s command line minus
``-m``), so the report finds exactly the jobs the sweep launched. Tables come from the records
(``final_metrics.json``), never from logger files. Missing cells fail the report, listing them.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from topomask.baselines import BASELINE_TYPES
from topomask.harness.findings import FindingsSpec, record_commits, write_findings
from topomask.harness.records import RunRecord
from topomask.harness.render import bar_chart, to_csv, to_latex, to_markdown
from topomask.harness.status import cell_record, cell_status, count_done
from topomask.harness.sweeps import Cell, sweep_cells, sweep_file, varying_overrides
from topomask.harness.tables import (
    MissingCellsError,
    TableSpec,
    absent_metrics,
    aggregate,
    collect,
    expected_values,
    pivot,
    quoted_values,
    row_texts,
    title,
)
from topomask.harness.tracking import log_sweep_report, tracker_nodes
from topomask.harness.validate import ConfigError, check_renamed, group_options
from topomask.io import write_bytes_atomic


def _spec(name: str, baselines: bool = False) -> TableSpec:
    """The table spec of sweep ``name``; ``baselines`` adds every baseline as extra rows where the table's
    rows are output types (other tables are left as they are)."""
    sweep = sweep_file(name)
    if "report" not in sweep:
        raise ConfigError(f"sweeps/{name}.yaml has no report: block (table spec)")
    spec = TableSpec.from_config(sweep.report, source=f"sweeps/{name}.yaml")
    if baselines and "output_type" in spec.rows and not spec.baselines:
        spec = spec.with_baselines(BASELINE_TYPES)
    return spec


def status_lines(cells: list[Cell]) -> list[str]:
    """One line per cell: its varying overrides, state and detail."""
    names = varying_overrides([c.overrides for c in cells])
    width = max((len(n) for n in names), default=8)
    lines = []
    for name, cell in zip(names, cells):
        status = cell_status(cell)
        detail = status.detail.splitlines()[0] if status.detail else ""
        lines.append(f"{name:<{width}}  {status.state.value:<8} {detail}".rstrip())
    return lines


def _figures(spec: TableSpec, cells: list[Cell], out_dir: Path, count: int) -> list[Path]:
    """BEV / camera pictures of the first ``count`` frames of the table's first trained run."""
    from topomask.viz import render_run

    for cell in cells:
        record = cell_record(cell)
        if record is None or record.kind != "eval" or not record.train_hash:
            continue
        trained = Path(record.extra.get("trained_dir", ""))
        wanted = spec.where.get("output_type", "mask")
        output_type = wanted if isinstance(wanted, str) else list(wanted)[-1]
        return render_run(trained, list(range(count)), output_type, out_dir / "figures" / spec.name, [])
    return []


def build_table(
    name: str, overrides: list[str], out_dir: Path, allow_partial: bool, figures: int = 0, baselines: bool = False,
    provenance: str | None = None, cells: list[Cell] | None = None, cells_command: str | None = None,
    records: Sequence[RunRecord | None] | None = None,
) -> dict[str, Path]:
    """Write ``<out_dir>/<table>.{csv,tex,md,png}`` for sweep ``name``; returns the paths.

    ``figures`` > 0 also draws that many frames of the table's first trained run
    (``reports/figures/<table>/``) and links them from the Markdown. ``baselines``: see :func:`_spec`.
    ``provenance`` (a command; the commits of the table's records are added) heads the CSV (``#`` line) and the
    TeX (``%`` line), ends the Markdown and is the PNG's description; ``cells_command``, the command that made the
    cells (a findings table: its scale, seeds and cuts, e.g. ``sensor=camera_lidar`` where the caption says
    camera), is named there too. ``cells``: the sweep's cells where already composed; ``records``: those cells'
    records, in their order, where already read (each cell's record is looked up once either way).
    """
    spec = _spec(name, baselines)
    cells = sweep_cells(name, overrides) if cells is None else cells
    records = [cell_record(cell) for cell in cells] if records is None else records
    tidy, missing = collect(spec, cells, records)
    if missing and not allow_partial:
        listing = "\n  ".join(status_lines(missing))
        raise MissingCellsError(
            f"table {name}: {len(missing)} of {len(cells)} cells have no record (run "
            f"`python -m topomask.run sweeps={name} {' '.join(overrides)}` or pass --allow-partial):\n  {listing}"
        )
    if tidy.empty:
        raise MissingCellsError(f"table {name}: no records at all for its {len(cells)} cells")
    absent = absent_metrics(spec, tidy)
    if absent:
        kept = set(quoted_values(spec, "metric"))
        fate = [f"{m} {'shown as -- beside the quoted values' if m in kept else 'left out'}" for m in absent]
        print(f"[topomask] {name}: no record has {', '.join(absent)} (DET_t, TOP_lt and OLS need GT with traffic "
              f"elements, te=on): {'; '.join(fate)}", file=sys.stderr)
    agg = aggregate(spec, tidy)
    mean, std = pivot(spec, agg, expected_values(spec, cells))
    texts = row_texts(spec, agg, mean.index) if spec.text_columns else None
    stem = out_dir / spec.name
    heading = title(spec, cells)  # the caption and the setting the cells ran in (their resolved configs)
    line = None
    if provenance:
        commits = ", ".join(record_commits(cells, records)) or "none"
        made_by = f"the records of `{cells_command}`, made" if cells_command else "records made"
        line = f"generated by `{provenance}` from {made_by} at commit(s) {commits}"
    head = (lambda mark: f"{mark} {line}\n") if line else (lambda mark: "")
    tail = f"\n_{line}_\n" if line else ""
    paths = {
        "csv": write_bytes_atomic(stem.with_suffix(".csv"), (head("#") + to_csv(agg)).encode()),
        "tex": write_bytes_atomic(stem.with_suffix(".tex"), (head("%") + to_latex(spec, mean, std, texts)).encode()),
        "md": write_bytes_atomic(stem.with_suffix(".md"),
                                 (to_markdown(spec, mean, std, texts, heading) + tail).encode()),
    }
    paths["png"] = bar_chart(spec, mean, std, stem.with_suffix(".png"), line, heading)
    if figures:
        try:
            pictures = _figures(spec, cells, out_dir, figures)
        except Exception as err:  # pictures need topomask's own stack (camera frames); tables do not
            print(f"[topomask] {name}: no pictures ({type(err).__name__}: {err})", file=sys.stderr)
            pictures = []
        if pictures:
            links = "\n".join(f"![{p.stem}]({p.relative_to(out_dir)})" for p in pictures)
            md = paths["md"].read_text() + f"\n{links}\n"
            write_bytes_atomic(paths["md"], md.encode())
    return paths


def findings_report(path: Path, out_dir: Path | None, allow_partial: bool, status: bool) -> int:
    """``--findings``: every table of the findings set (``topomask.harness.findings``) into ``out_dir`` (default
    ``reports/<scale>``), then ``FINDINGS.md`` and ``manifest.json``; or, with ``status``, each cell's state."""
    spec = FindingsSpec.load(path)
    if status:
        done = total = 0
        for sweep in spec.sweeps:
            cells = sweep_cells(sweep, spec.overrides(sweep))
            finished = count_done(cells)
            done, total = done + finished, total + len(cells)
            print(f"== {sweep}: {finished}/{len(cells)} done   ({spec.command(sweep)})")
            print("\n".join(status_lines(cells)))
        print(f"== findings {path}: {done}/{total} cells done")
        return 0 if done == total else 1
    out_dir = out_dir or Path("reports") / spec.scale
    command = f"python -m topomask.report --findings {path}" + (" --allow-partial" if allow_partial else "")
    failed = 0
    composed = {sweep: sweep_cells(sweep, spec.overrides(sweep)) for sweep in spec.sweeps}
    records = {sweep: [cell_record(cell) for cell in cells] for sweep, cells in composed.items()}  # read once
    for sweep in spec.sweeps:
        try:
            paths = build_table(sweep, spec.overrides(sweep), out_dir, allow_partial, baselines=True,
                                provenance=command, cells=composed[sweep], cells_command=spec.command(sweep),
                                records=records[sweep])
            print(f"[topomask] {sweep}: " + " ".join(str(p) for p in paths.values()))
        except (MissingCellsError, ConfigError, ValueError) as err:
            print(f"[topomask] {sweep}: {err}", file=sys.stderr)
            failed += 1
    written = write_findings(spec, out_dir, command, composed, records)
    print(f"[topomask] findings: {written['total'] - written['missing']}/{written['total']} cells with a record; "
          + " ".join(str(p) for p in written["paths"].values()))
    return 1 if failed else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m topomask.report", description=__doc__.split("\n")[0])
    parser.add_argument("overrides", nargs="*", help="sweeps=<table> plus the sweep's overrides")
    parser.add_argument("--all", action="store_true", help="every table in sweeps/")
    parser.add_argument("--status", action="store_true", help="list each cell as done / running / failed / missing")
    parser.add_argument("--allow-partial", action="store_true", help="render missing cells as '--'")
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder (default: ./reports; with --findings ./reports/<scale>)")
    parser.add_argument("--findings", type=Path, default=None,
                        help="a findings file (conf/findings/<scale>.yaml): its tables, FINDINGS.md and manifest.json")
    parser.add_argument("--figures", type=int, default=2, help="frames to draw per table (0: none)")
    parser.add_argument("--baselines", action="store_true",
                        help="add the empty / constant / retrieval baselines as rows to tables whose rows are "
                             "output types")
    args = parser.parse_intermixed_args(argv)
    try:
        check_renamed(args.overrides)
    except ConfigError as err:
        print(f"[topomask] invalid config: {err}", file=sys.stderr)
        return 2
    if args.findings is not None:
        return findings_report(args.findings, args.out, args.allow_partial, args.status)
    tables = [o.split("=", 1)[1] for o in args.overrides if o.startswith("sweeps=")]
    overrides = [o for o in args.overrides if not o.startswith("sweeps=")]
    if args.all:
        tables = [t for t in group_options("sweeps") if "report" in sweep_file(t)]
    if not tables:
        parser.error(f"give sweeps=<table> or --all; tables: {', '.join(group_options('sweeps'))}")
    failed = 0
    for name in tables:
        try:
            if args.status:
                cells = sweep_cells(name, overrides)
                lines = status_lines(cells)
                done = count_done(cells)
                print(f"== {name}: {done}/{len(cells)} done")
                print("\n".join(lines))
                continue
            cells = sweep_cells(name, overrides)
            paths = build_table(name, overrides, args.out or Path("reports"), args.allow_partial, args.figures,
                                args.baselines, cells=cells)
            print(f"[topomask] {name}: " + " ".join(str(p) for p in paths.values()))
            if cells and tracker_nodes(cells[0].cfg):  # logger=mlflow / tensorboard among the overrides
                log_sweep_report(cells[0].cfg, name, overrides, paths, Path(cells[0].cfg.paths.runs_dir))
        except (MissingCellsError, ConfigError, ValueError) as err:
            print(f"[topomask] {name}: {err}", file=sys.stderr)
            failed += 1
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
