"""The README's "What the CPU scale already shows" section says what the committed ``reports/cpu/`` says: the same
verdict per claim, in the same order, and the same count of measured cells (the tables are generated, never
typed; this catches a README left behind by a regenerated report); and its main-job table is the committed
``reports/main_job.md``'s."""

from __future__ import annotations

import json
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
README = REPO / "README.md"
FINDINGS = REPO / "reports" / "cpu" / "FINDINGS.md"
MANIFEST = REPO / "reports" / "cpu" / "manifest.json"
SECTION = "## What the CPU scale already shows"


def _verdict_column(lines: list[str], header: str) -> list[str]:
    """The last column of the Markdown table whose header row starts with ``header``."""
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        rows.append(line.rstrip("|").rsplit("|", 1)[1].strip())
    return rows


def _readme_section() -> list[str]:
    text = README.read_text()
    assert SECTION in text, f"{README}: no {SECTION!r} section"
    body = text.split(SECTION, 1)[1]
    return body.split("\n## ", 1)[0].splitlines()


def test_readme_verdicts_are_the_committed_findings_verdicts() -> None:
    readme = _verdict_column(_readme_section(), "| claim (paper tables) | verdict |")
    findings = _verdict_column(FINDINGS.read_text().splitlines(), "| claim | paper tables | verdict |")
    assert len(findings) == 7, f"{FINDINGS}: expected the paper's seven claims, found {len(findings)}"
    assert readme == findings, f"{README} verdicts {readme} differ from {FINDINGS} {findings}: copy them over"


def test_readme_counts_the_measured_cells_as_the_manifest_does() -> None:
    cells = json.loads(MANIFEST.read_text())["cells"]
    measured = sum(cell["metrics"] is not None for cell in cells)
    found = re.search(r"\*\*Status: (\d+) of (\d+) cells measured", "\n".join(_readme_section()))
    assert found, f"{README}: the findings section states no '**Status: N of M cells measured'"
    assert (int(found.group(1)), int(found.group(2))) == (measured, len(cells)), \
        f"{README} says {found.group(1)} of {found.group(2)} cells; {MANIFEST} has {measured} of {len(cells)}"


MAIN_JOB = REPO / "reports" / "main_job.md"


def test_readme_main_job_table_is_the_committed_report() -> None:
    """The README's main-job table is ``reports/main_job.md``'s (``python -m topomask.report sweeps=main_job
    --baselines``), row for row."""
    table = [line for line in MAIN_JOB.read_text().splitlines() if line.startswith("|")]
    assert len(table) == 8, f"{MAIN_JOB}: expected a header, a rule and six rows, found {len(table)} table lines"
    readme = README.read_text().splitlines()
    start = readme.index(table[0]) if table[0] in readme else None
    assert start is not None, f"{README}: no main-job table; copy {MAIN_JOB}'s table over"
    assert readme[start:start + len(table)] == table, f"{README}'s main-job table differs from {MAIN_JOB}'s"
