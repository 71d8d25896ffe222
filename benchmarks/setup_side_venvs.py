"""Side venvs for the checks against official packages that cannot live in the project venv.

    .venv/bin/python benchmarks/setup_side_venvs.py av2        # .cache/av2-venv (or --av2-venv PATH)
    .venv/bin/python benchmarks/setup_side_venvs.py devkit     # same as evaluate_speed.py --setup-devkit

* ``av2``: ``av2==0.3.6`` pins ``opencv-python``, which clashes with the project's ``opencv-python-headless``.
  The venv sees the project venv's site-packages and ``src/`` through a ``.pth`` file and adds only
  ``av2 --no-deps`` and ``universal-pathlib``; ``tests/av2/test_av2_crosscheck.py`` runs in it (with
  ``TOPOMASK_REQUIRE_AV2=1`` a missing av2 fails that test instead of skipping it)::

      TOPOMASK_REQUIRE_AV2=1 .cache/av2-venv/bin/python -m pytest -n 0 tests/av2/test_av2_crosscheck.py

* ``devkit``: the official OpenLane-V2 devkit (``openlanev2==2.1.0`` under NumPy 1.23), see
  ``evaluate_speed.setup_devkit``.

Run it with the project venv's python: the av2 venv takes that interpreter's version and site-packages.
Each build prints the seconds it took.
"""

from __future__ import annotations

import argparse
import os
import site
import sys
import time
from pathlib import Path

from evaluate_speed import DEFAULT_VENV, REPO, run_checked, setup_devkit

DEFAULT_AV2_VENV = REPO / ".cache" / "av2-venv"
AV2_PINS = ["av2==0.3.6"]
AV2_EXTRAS = ["universal-pathlib"]


def av2_python(venv: Path) -> Path:
    return venv / "bin" / "python"


def setup_av2(venv: Path) -> float:
    """Create (or complete) the av2 side venv on top of the running interpreter's venv.

    Returns:
        The seconds it took.

    Raises:
        RuntimeError: venv creation or a pip install failed (the message holds pip's output tail).
    """
    start = time.perf_counter()
    run_checked([sys.executable, "-m", "venv", str(venv)], "creating the av2 venv")
    python = av2_python(venv)
    venv_site = Path(run_checked([str(python), "-c", "import site; print(site.getsitepackages()[0])"],
                                 "locating the av2 venv's site-packages").strip())
    # the project's packages (its editable install's own .pth is not read from a .pth-added folder, hence src/)
    (venv_site / "topomask-project.pth").write_text(f"{site.getsitepackages()[0]}\n{REPO / 'src'}\n")
    pip = [str(python), "-m", "pip", "install", "-q"]
    run_checked([*pip, "--no-deps", *AV2_PINS], "installing av2 (--no-deps)")
    run_checked([*pip, *AV2_EXTRAS], "installing av2's extra dependency")
    run_checked([str(python), "-c", "import av2.map.map_api, av2.utils.io, topomask.av2, pytest"],
                "importing av2 and topomask in the av2 venv")
    seconds = time.perf_counter() - start
    print(f"av2 venv ready: {venv} ({seconds:.0f} s)")
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("venvs", nargs="+", choices=("av2", "devkit"))
    parser.add_argument("--av2-venv", type=Path, default=DEFAULT_AV2_VENV)
    parser.add_argument("--devkit-venv", type=Path, default=Path(os.environ.get("TOPOMASK_DEVKIT_VENV", DEFAULT_VENV)))
    args = parser.parse_args()
    try:
        for name in args.venvs:
            if name == "av2":
                setup_av2(args.av2_venv)
            else:
                setup_devkit(args.devkit_venv)
    except RuntimeError as exc:
        sys.exit(str(exc))


if __name__ == "__main__":
    main()
