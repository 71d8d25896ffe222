"""Helpers of the harness tests: run ``python -m topomask.run`` on the toy pipeline.

A module of its own (not ``conftest``), so tests import it by a unique name: several test folders
have a ``conftest.py``, and a bare ``from conftest import ...`` inside a test gets whichever was
imported last."""

from __future__ import annotations

import contextlib
import io
import logging
import os
import subprocess
import sys
import traceback
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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


@dataclass(frozen=True)
class InProcessRun:
    """What :func:`run_in_process` gives back: the fields of ``subprocess.CompletedProcess`` the tests read."""

    returncode: int
    stdout: str
    stderr: str


def run_in_process(args: list[str], cwd: Path, monkeypatch: Any, env: dict[str, str] | None = None,
                   check: bool = True) -> InProcessRun:
    """``python -m topomask.run <args>`` in ``cwd`` with the toy environment (or ``env``), run by Hydra's entry
    point in this process (``sys.argv`` set, stdout / stderr captured): what :func:`run_cli` does without a new
    interpreter's ~7 s of imports. For runs a test needs no separate process for (no signal, no DDP rank, no
    import-time rank); ``env`` replaces the environment (a variable it lacks is unset) until ``monkeypatch``
    undoes it."""
    from topomask.run import main

    env = env or toy_env(cwd)
    for key in [k for k in os.environ if k not in env]:
        monkeypatch.delenv(key)
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    monkeypatch.chdir(cwd)
    if str(HERE) not in sys.path:
        monkeypatch.syspath_prepend(str(HERE))
    out, err, code = io.StringIO(), io.StringIO(), 0
    argv, root = sys.argv, logging.getLogger()
    handlers, level = list(root.handlers), root.level
    sys.argv = ["topomask.run", *args]
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), warnings.catch_warnings():
            try:
                main()
            except SystemExit as exit_:
                code = exit_.code if isinstance(exit_.code, int) else 1
            except Exception:
                traceback.print_exc()
                code = 1
    finally:  # Hydra's job logging (console and file handlers) ends with the run, as it would with the process
        sys.argv = argv
        for handler in [h for h in root.handlers if h not in handlers]:
            root.removeHandler(handler)
            handler.close()
        root.handlers[:] = handlers
        root.setLevel(level)
    proc = InProcessRun(code, out.getvalue(), err.getvalue())
    if check and proc.returncode != 0:
        raise AssertionError(f"exit {proc.returncode}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}")
    return proc
