"""The committed findings reproduce (docs/harness.md, "Scales and findings"), checked the way a user checks them on
another machine: ``python -m topomask.findings conf/findings/cpu.yaml --verify CELL`` reruns the cheapest cell of
``reports/cpu/manifest.json`` by its own command in an empty folder and compares it with the manifest
(:mod:`topomask.harness.verify`).

The cheapest cell is one without training (a ``task=prepare`` cell of the split statistics table), which must be
exact on any machine: it still builds the default synthetic world and its GT from nothing (a minute or two)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
MANIFEST = REPO / "reports" / "cpu" / "manifest.json"


def _cheapest(cells: list[dict]) -> dict:
    """The recorded cell with the fewest training minutes (a cell without training counts 0)."""
    recorded = [c for c in cells if c["metrics"] is not None]
    assert recorded, f"{MANIFEST}: no cell has recorded metrics"
    return min(recorded, key=lambda c: (c["train_wall_min"] or 0.0, c["command"]))


@pytest.mark.slow
def test_the_cheapest_findings_cell_verifies_exactly_from_an_empty_folder() -> None:
    assert MANIFEST.is_file(), f"{MANIFEST} is committed with the findings (python -m topomask.report --findings)"
    cell = _cheapest(json.loads(MANIFEST.read_text())["cells"])
    assert cell["precision"] is None  # trains nothing: exact on every CPU kind
    env = {k: v for k, v in os.environ.items() if k not in ("TOPOMASK_RUNS", "TOPOMASK_CACHE")}
    run = subprocess.run([sys.executable, "-m", "topomask.findings", "conf/findings/cpu.yaml", "--verify",
                          " ".join(cell["overrides"])], cwd=REPO, env=env, capture_output=True, text=True,
                         timeout=1800)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert "[topomask] verify PASS (exact; cell made on avx2, rerun on " in run.stdout
    assert "[topomask] verify: 1 of 1 cell(s) pass" in run.stdout
