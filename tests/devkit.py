"""Test support: the unmodified official OpenLane-V2 devkit (``openlanev2==2.1.0``, NumPy 1.23) in its side venv.

The devkit cannot live in the project venv (it pins ``numpy<1.24``, ``shapely<2.1``), so it runs in a side
venv (``$TOPOMASK_DEVKIT_VENV``, default ``<repo>/.cache/devkit-venv``) through ``benchmarks/_devkit_runner.py``.
:func:`devkit_python` builds that venv where it is missing (once, under a file lock shared by pytest-xdist
workers) and fails the test, never skips it, where it cannot be built::

    python = devkit_python()
    devkit_check("sub.pkl")                              # check_results, in the devkit's own venv
    devkit_score("gt.pkl", "sub.pkl", frames=3)         # {DET_l, DET_t, TOP_ll, TOP_lt, DET_l_ch}
    devkit_collect(root, root / "data_dict_subset_A.json", out)   # {part: data_dict_subset_A_<part>.pkl}
"""

from __future__ import annotations

import functools
import importlib.util
import json
import os
import subprocess
from pathlib import Path
from typing import Any

import pytest
from filelock import FileLock, Timeout

REPO = Path(__file__).resolve().parents[1]
RUNNER = REPO / "benchmarks" / "_devkit_runner.py"
SETUP_SCRIPT = REPO / "benchmarks" / "evaluate_speed.py"
BUILD_BY_HAND = ".venv/bin/python benchmarks/evaluate_speed.py --setup-devkit [--devkit-venv PATH]"
SCORES = ("DET_l", "DET_t", "TOP_ll", "TOP_lt", "DET_l_ch")
BUILD_TIMEOUT_S = 1800
RUN_TIMEOUT_S = 900
_BUILD_FAILURES: dict[Path, str] = {}
"""venv -> why its build failed in this process (later tests fail at once instead of rebuilding)."""


def devkit_venv() -> Path:
    """Where the side venv is: ``$TOPOMASK_DEVKIT_VENV``, default ``<repo>/.cache/devkit-venv``."""
    return Path(os.environ.get("TOPOMASK_DEVKIT_VENV", REPO / ".cache" / "devkit-venv"))


def _works(python: Path) -> bool:
    """Whether ``python`` exists and imports the devkit and what its checker needs."""
    if not python.is_file():
        return False
    probe = subprocess.run([str(python), "-c", "import numpy, iso3166, openlanev2.centerline.preprocessing"],
                           capture_output=True, timeout=120)
    return probe.returncode == 0


def _build(venv: Path) -> None:
    """``setup_devkit`` of benchmarks/evaluate_speed.py (loaded from its file path); a failure fails the test."""
    spec = importlib.util.spec_from_file_location("topomask_benchmark_evaluate_speed", SETUP_SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    try:
        module.setup_devkit(venv)
    except (RuntimeError, OSError) as exc:
        error = str(exc)
    else:
        return
    _BUILD_FAILURES[venv] = (f"could not build the devkit side venv at {venv}: {error}\n"
                             f"Build it by hand from the repository root: {BUILD_BY_HAND}")
    pytest.fail(_BUILD_FAILURES[venv], pytrace=False)


@functools.cache
def devkit_python() -> Path:
    """The side venv's python, building the venv first where it is missing or broken.

    Raises:
        pytest.fail.Exception: the build failed (with pip's error tail and how to build it by hand).
    """
    venv = devkit_venv()
    if venv in _BUILD_FAILURES:
        pytest.fail(_BUILD_FAILURES[venv], pytrace=False)
    python = venv / "bin" / "python"
    if _works(python):
        return python
    venv.parent.mkdir(parents=True, exist_ok=True)
    lock = FileLock(f"{venv}.lock", timeout=BUILD_TIMEOUT_S)
    try:
        lock.acquire()
    except Timeout:
        pytest.fail(f"waited {BUILD_TIMEOUT_S} s for another process building {venv}; build it by hand: "
                    f"{BUILD_BY_HAND}", pytrace=False)
    try:
        if not _works(python):
            _build(venv)
    finally:
        lock.release()
    if not _works(python):
        pytest.fail(f"the devkit side venv at {venv} was built but does not import openlanev2; rebuild it: "
                    f"rm -rf {venv} && {BUILD_BY_HAND}", pytrace=False)
    return python


def _run(mode: str, *args: str | os.PathLike[str], timeout: float = RUN_TIMEOUT_S) -> tuple[dict[str, Any], str]:
    """``_devkit_runner.py <mode> <args>`` in the side venv -> (its JSON result, its stdout).

    Raises:
        AssertionError: the devkit failed (with its stderr).
    """
    command = [str(devkit_python()), str(RUNNER), mode, *map(str, args)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
    if done.returncode:
        raise AssertionError(f"the devkit's {mode} failed (exit {done.returncode}): {' '.join(command)}\n"
                             f"{done.stderr[-4000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1]), done.stdout


def devkit_check(submission_path: str | os.PathLike[str], require_valid: bool = True) -> None:
    """The devkit's ``check_results`` on a submission file, loaded in its venv (NumPy 1.23).

    Args:
        require_valid: also fail where it accepts the format but reports missing meta keys (not a valid
            submission for the test server).

    Raises:
        AssertionError: the file does not load or is rejected (with the devkit's message).
    """
    result, stdout = _run("check", submission_path)
    if require_valid and not result["valid"]:
        raise AssertionError(f"the devkit's check_results: {submission_path} is not a valid submission:\n{stdout}")


def devkit_score(gt_path: str | os.PathLike[str], submission_path: str | os.PathLike[str],
                 frames: int | None = None) -> dict[str, float]:
    """The devkit's DET_l, DET_t, TOP_ll, TOP_lt (V1.1) and the authors' DET_l_ch (Chamfer AP with the devkit's
    functions, as benchmarks/_devkit_runner.py computes it), on the first ``frames`` GT frames (all if None)."""
    extra = () if frames is None else ("--frames", str(frames))
    result, _ = _run("score", gt_path, submission_path, *extra)
    return {key: result[key] for key in SCORES}


def devkit_describe(gt_path: str | os.PathLike[str]) -> dict[str, Any]:
    """How a GT pickle loads in the devkit's venv: ``{numpy, frames, points: [K, 3], dtype, topology}`` (of the
    first frame's first lane and its ``topology_lclc``)."""
    return _run("describe", gt_path)[0]


def devkit_collect(root: str | os.PathLike[str], data_dict_json: str | os.PathLike[str],
                   out_dir: str | os.PathLike[str], timeout: float = RUN_TIMEOUT_S) -> dict[str, Path]:
    """The official pickles of a release in the OpenLane-V2 layout, by the unmodified devkit's ``collect``.

    As its ``data/OpenLane-V2/preprocess.py``: per part of ``data_dict_json`` (``<root>/<part>/<segment>/info/
    <ts>.json`` files), ``point_interval`` 1 for train and 20 for val / test, written as
    ``<out_dir>/<json stem>_<part>.pkl`` (e.g. ``data_dict_subset_A_train.pkl``); ``root`` is left untouched.

    Returns:
        part -> pickle path.

    Raises:
        AssertionError: the devkit failed (with its stderr).
    """
    result, _ = _run("collect", root, data_dict_json, out_dir, timeout=timeout)
    return {part: Path(path) for part, path in result.items()}
