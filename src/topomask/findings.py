"""``python -m topomask.findings``: run, or resume, every sweep of a findings set through the harness.

    python -m topomask.findings conf/findings/cpu.yaml                # every sweep, in the file's order
    python -m topomask.findings conf/findings/cpu.yaml --dry-run      # print the commands, run nothing
    python -m topomask.findings conf/findings/cpu.yaml --only metric_modes split_wise
    python -m topomask.findings conf/findings/cpu.yaml -- trainer.enable_progress_bar=False
    python -m topomask.findings conf/findings/cpu.yaml --restore reports/cpu/manifest.json   # records from a manifest
    python -m topomask.findings conf/findings/cpu.yaml --verify 0 "sweeps=split_wise ... seed=1"   # rerun, compare

Each sweep runs as its own ``python -m topomask.run sweeps=<name> +scale=<scale> seed=<seeds> <its overrides>``
(:meth:`topomask.harness.findings.FindingsSpec.command`, the command ``manifest.json`` and ``--status`` name). So
a killed findings run, rerun, resumes through the harness's own checkpoints and records: finished cells are
skipped, interrupted trainings go on from their last checkpoint. A sweep whose cells are all done is skipped
without starting Hydra. A sweep that exits nonzero, or leaves a cell without a record (a multirun reports a failed
job and goes on), counts as failed: it is reported, the next one runs, and the exit status is 1.
Overrides after ``--`` are appended to every command. One that changes a training key gives other hashes than
the findings file's cells, so use it only for settings outside the hash, such as the progress bar.

``--restore`` writes, in a checkout without the run folders (a fresh clone), the records of every cell the
committed ``manifest.json`` has metrics for (:mod:`topomask.harness.restore`) and runs nothing: the report then
regenerates from them, and a findings run trains only the cells the manifest lacks. It exits 1 when a record
already on disk has other metrics than the manifest's.

``--verify CELL...`` reruns manifest cells (each named by its index in the manifest's ``cells`` or by its
overrides, as the manifest lists them) from an empty folder and compares each with its manifest row
(:mod:`topomask.harness.verify`): exact on the CPU kind the cell was made on, within twice its seed spread on
another; an effect verdict the rerun flips is reported. It exits 1 when a cell fails its rule.

The sweeps run in the findings file's order, and trainings are shared across sweeps: a later sweep whose trainings
an earlier one made re-decodes them only. Then ``python -m topomask.report --findings <file>`` writes the report.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from topomask.harness.findings import FindingsSpec
from topomask.harness.resolvers import register_resolvers
from topomask.harness.validate import ConfigError, check_renamed

Runner = Callable[[list[str]], int]


def sweep_done(spec: FindingsSpec, sweep: str) -> tuple[int, int]:
    """``(done, total)`` cells of ``sweep`` in ``spec`` (records on disk, as ``report --status`` counts them)."""
    from topomask.harness.status import count_done
    from topomask.harness.sweeps import sweep_cells

    cells = sweep_cells(sweep, spec.overrides(sweep))
    return count_done(cells), len(cells)


def selected_sweeps(spec: FindingsSpec, only: Sequence[str] | None) -> list[str]:
    """The sweeps to run, in the findings file's order: all, or those named in ``only``.

    Raises:
        ValueError: a name in ``only`` that is not one of the file's sweeps (naming the file and the choices).
    """
    unknown = [name for name in only or () if name not in spec.sweeps]
    if unknown:
        raise ValueError(f"{spec.source}: --only {', '.join(unknown)}: not a sweep of this findings file "
                         f"(its sweeps: {', '.join(spec.sweeps)})")
    return [name for name in spec.sweeps if not only or name in only]


def _subprocess(command: list[str]) -> int:
    return subprocess.run(command, check=False).returncode


def run_findings(spec: FindingsSpec, sweeps: Sequence[str], extra: Sequence[str] = (), dry_run: bool = False,
                 runner: Runner = _subprocess, done: Callable[[FindingsSpec, str], tuple[int, int]] = sweep_done
                 ) -> list[str]:
    """Run ``sweeps`` of ``spec`` one after another; returns the names of those that failed (a nonzero exit, or
    cells still without a record after the run).

    ``runner`` runs one argv (default: a subprocess of this Python); ``done`` counts a sweep's finished cells.
    With ``dry_run`` the commands are printed and nothing runs.
    """
    failed = []
    for index, sweep in enumerate(sweeps, 1):
        command = f"{spec.command(sweep)}{''.join(' ' + e for e in extra)}"
        if dry_run:
            print(command)
            continue
        finished, total = done(spec, sweep)
        head = f"[topomask] findings {index}/{len(sweeps)} {sweep}: {finished}/{total} cells done"
        if finished == total:
            print(f"{head}, skipped", flush=True)
            continue
        print(f"{head}; running {command}", flush=True)
        start = time.monotonic()
        argv = [sys.executable, "-m", "topomask.run", f"sweeps={sweep}", *spec.overrides(sweep), *extra]
        code = runner(argv)
        minutes = (time.monotonic() - start) / 60
        finished, total = done(spec, sweep)  # a multirun goes on past a failed job and exits 0: count the records
        if code != 0 or finished < total:
            failed.append(sweep)
        print(f"[topomask] findings {sweep}: exit {code} after {minutes:.1f} min, {finished}/{total} cells done",
              flush=True)
    return failed


def restore(spec: FindingsSpec, manifest: Path) -> int:
    """``--restore``: the manifest's records for the cells of ``spec`` that have none; 1 when a record on disk
    differs from the manifest."""
    from topomask.harness.restore import restore_records
    from topomask.harness.sweeps import sweep_cells

    cells = {sweep: sweep_cells(sweep, spec.overrides(sweep)) for sweep in spec.sweeps}
    result = restore_records(manifest, cells, spec.scale, spec.seeds)
    print(f"[topomask] restore {manifest}: {len(result.restored)} record(s) written ({len(result.trainings)} of "
          f"them with a restored training record, no checkpoint), {result.kept} already on disk, "
          f"{result.without_metrics} manifest cell(s) without metrics")
    for command, what in result.differ:
        print(f"[topomask] restore: the record on disk of `{command}` differs from the manifest: {what}",
              file=sys.stderr)
    return 1 if result.differ else 0


def select_rows(rows: Sequence[dict], selectors: Sequence[str], manifest: Path) -> list[dict]:
    """The manifest rows ``selectors`` name: an index into ``cells`` or a cell's overrides (space-separated, or its
    whole command).

    Raises:
        ValueError: a selector that names no cell (naming the manifest).
    """
    chosen = []
    for selector in selectors:
        if selector.isdigit():
            if int(selector) >= len(rows):
                raise ValueError(f"--verify {selector}: {manifest} has cells 0..{len(rows) - 1}")
            chosen.append(rows[int(selector)])
            continue
        words = selector.split()
        words = words[3:] if words[:3] == ["python", "-m", "topomask.run"] else words
        match = [r for r in rows if r["overrides"] == words or r["command"].split()[3:] == words]
        if not match:
            raise ValueError(f"--verify {selector!r}: no cell of {manifest} has these overrides (see its 'cells')")
        chosen.append(match[0])
    return chosen


def rerun_metrics(row: dict, work: Path) -> dict:
    """The metrics of ``row``'s cell rerun by its own overrides in the empty folder ``work`` (runs and caches
    there; the child's progress goes to this process's stderr)."""
    import json
    import os
    import re

    env = dict(os.environ, TOPOMASK_RUNS=str(work / "runs"), TOPOMASK_CACHE=str(work / "cache"))
    proc = subprocess.run([sys.executable, "-m", "topomask.run", *row["overrides"], f"hydra.run.dir={work / 'hydra'}"],
                          cwd=work, env=env, stdout=subprocess.PIPE, text=True)
    found = re.search(r"record (\S+final_metrics\.json)", proc.stdout)
    if proc.returncode != 0 or not found:
        raise RuntimeError(f"--verify: `{row['command']}` exited {proc.returncode} without a record:\n"
                           f"{proc.stdout[-2000:]}")
    record = Path(found.group(1))  # a job prints its record relative to its working folder where it lies under it
    return json.loads((record if record.is_absolute() else work / record).read_text())["metrics"]


def verify(spec: FindingsSpec, manifest: Path, selectors: Sequence[str]) -> int:
    """``--verify``: rerun the named cells and compare them with ``manifest`` (module docstring)."""
    import tempfile

    from topomask.harness.findings import manifest_verdicts
    from topomask.harness.machine import cpu_kind
    from topomask.harness.restore import load_manifest
    from topomask.harness.sweeps import sweep_cells
    from topomask.harness.verify import check_cell, check_lines

    rows = load_manifest(manifest)["cells"]
    chosen = select_rows(rows, selectors, manifest)
    kind = cpu_kind()
    failed = 0
    effect_sweeps = {e.sweep for claim in spec.claims for e in claim.effects}
    cells: dict = {}
    before: dict[str, str] = {}
    if any(row["table"] in effect_sweeps for row in chosen):  # composing is the slow part: once, and only if read
        cells = {sweep: sweep_cells(sweep, spec.overrides(sweep)) for sweep in effect_sweeps}
        before = manifest_verdicts(spec, cells, rows)
    for row in chosen:
        with tempfile.TemporaryDirectory(prefix="topomask-verify-") as tmp:
            rerun = rerun_metrics(row, Path(tmp))
        check = check_cell(row, rows, rerun, kind)
        failed += not check.passed
        print("\n".join(check_lines(check)), flush=True)
        if row["table"] in effect_sweeps:
            after = manifest_verdicts(spec, cells, rows, {tuple(row["overrides"]): rerun})
            flips = [f"{name}: {before[name]} -> {after[name]}" for name in before if before[name] != after[name]]
            print("\n".join(f"  verdict flipped by the rerun: {f}" for f in flips) if flips
                  else "  no effect verdict changes with the rerun's metrics", flush=True)
    print(f"[topomask] verify: {len(chosen) - failed} of {len(chosen)} cell(s) pass on this {kind} CPU")
    return 1 if failed else 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m topomask.findings", description=__doc__.split("\n")[0])
    parser.add_argument("findings", type=Path, help="a findings file, e.g. conf/findings/cpu.yaml")
    parser.add_argument("--only", nargs="+", default=None, metavar="SWEEP", help="run only these of its sweeps")
    parser.add_argument("--dry-run", action="store_true", help="print each sweep's command, run nothing")
    parser.add_argument("--restore", type=Path, default=None, metavar="MANIFEST",
                        help="write the records of a committed manifest.json for cells without one, run nothing")
    parser.add_argument("--verify", nargs="+", default=None, metavar="CELL",
                        help="rerun these manifest cells (index or overrides) from an empty folder and compare")
    parser.add_argument("--manifest", type=Path, default=None,
                        help="the manifest --verify compares with (default: reports/<scale>/manifest.json)")
    parser.epilog = "Overrides after -- are appended to every sweep's command."
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    args = parser.parse_args(argv[:argv.index("--")] if "--" in argv else argv)
    if not args.findings.is_file():
        parser.error(f"{args.findings}: no such findings file (conf/findings/<scale>.yaml)")
    try:
        check_renamed(extra)
    except ConfigError as err:
        print(f"[topomask] invalid config: {err}", file=sys.stderr)
        return 2
    register_resolvers()
    spec = FindingsSpec.load(args.findings)
    if args.restore is not None:
        from topomask.harness.restore import ManifestError

        try:
            return restore(spec, args.restore)
        except ManifestError as err:
            parser.error(str(err))
    if args.verify is not None:
        from topomask.harness.restore import ManifestError

        manifest = args.manifest or Path("reports") / spec.scale / "manifest.json"
        try:
            return verify(spec, manifest, args.verify)
        except (ManifestError, ValueError) as err:
            parser.error(str(err))
    try:
        sweeps = selected_sweeps(spec, args.only)
    except ValueError as err:
        parser.error(str(err))
    failed = run_findings(spec, sweeps, extra, args.dry_run)
    if args.dry_run:
        return 0
    if failed:
        print(f"[topomask] findings: {len(failed)} sweep(s) failed: {', '.join(failed)}; rerun the same command "
              "to retry them (finished cells are kept)", file=sys.stderr)
        return 1
    print(f"[topomask] findings: every cell has a record; report: python -m topomask.report --findings "
          f"{args.findings}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
