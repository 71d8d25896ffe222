"""The committed findings reproduce (issue 15): the cheapest cell of ``reports/cpu/manifest.json``, rerun by its own
command in an empty folder, gives exactly the metrics the manifest recorded (the determinism rule: same config and
seed, same metrics on CPU).

The cheapest cell is one without training (a ``task=prepare`` cell of the split statistics table): it still builds
the default synthetic world and its GT from nothing, which takes a few minutes."""

from __future__ import annotations

import json
import os
import re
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
def test_the_cheapest_findings_cell_reproduces_from_an_empty_folder(tmp_path: Path) -> None:
    assert MANIFEST.is_file(), f"{MANIFEST} is committed with the findings (python -m topomask.report --findings)"
    cell = _cheapest(json.loads(MANIFEST.read_text())["cells"])
    env = {k: v for k, v in os.environ.items() if k not in ("TOPOMASK_RUNS", "TOPOMASK_CACHE")}
    command = cell["command"].split()
    assert command[:3] == ["python", "-m", "topomask.run"]
    run = subprocess.run([sys.executable, *command[1:], "hydra.run.dir=hydra"], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=1800)
    assert run.returncode == 0, run.stderr[-3000:]
    found = re.search(r"record (\S+final_metrics\.json)", run.stdout)
    assert found, run.stdout[-2000:]
    record = Path(found.group(1))
    assert record.is_relative_to(tmp_path), record  # made here, from nothing, not found elsewhere
    assert json.loads(record.read_text())["metrics"] == cell["metrics"]
