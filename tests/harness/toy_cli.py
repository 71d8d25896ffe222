"""Helpers of the harness tests: run ``python -m topomask.run`` on the toy pipeline.

A module of its own (not ``conftest``), so tests import it by a unique name: several test folders
have a ``conftest.py``, and a bare ``from conftest import ...`` inside a test gets whichever was
imported last."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]

# Point every builder at the toy pipeline (tests/harness/toy_pipeline.py); no model groups needed.
TOY = [
    "pipeline.requires=[]",
    *(f"pipeline.{name}._target_=toy_pipeline.{fn}" for name, fn in [
        ("fingerprint", "fingerprint"), ("prepare", "prepare"), ("datamodule", "datamodule"), ("module", "module"),
        ("decoder", "decode"), ("ground_truth", "ground_truth"), ("evaluator", "evaluate"),
        ("baselines", "baselines"),
    ]),
    "trainer.max_steps=16",
    "trainer.enable_progress_bar=false",
    "checkpoint_every_n_steps=4",
    "logger=csv",
]


def toy_env(tmp_path: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["TOPOMASK_RUNS"] = str(tmp_path / "runs")
    env["TOPOMASK_CACHE"] = str(tmp_path / "cache")
    env["PYTHONPATH"] = os.pathsep.join([str(HERE), env.get("PYTHONPATH", "")])
    env["OMP_NUM_THREADS"] = "1"
    return env


def run_cli(
    args: list[str], tmp_path: Path, check: bool = True, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    """``python -m topomask.run <args>`` in ``tmp_path`` with the toy environment (or ``env``)."""
    proc = subprocess.run(
        [sys.executable, "-m", "topomask.run", *args],
        cwd=tmp_path, env=env or toy_env(tmp_path), capture_output=True, text=True, timeout=300,
    )
    if check and proc.returncode != 0:
        raise AssertionError(f"exit {proc.returncode}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}")
    return proc
