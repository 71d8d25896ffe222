"""The package installs as a wheel and runs without its source tree: the wheel carries ``conf/`` and ``sweeps/``
(``setup.py``'s build hook), a fresh venv holding only the wheel runs a 1-step job and a report from an empty folder
through the console scripts.

The fresh venv gets the wheel alone (``--no-deps``); its dependencies come from this interpreter's site-packages
through a ``.pth`` line, which adds the folder to ``sys.path`` without running the editable install's finder there,
so ``import topomask`` can only find the wheel's copy (asserted).
"""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _run(cmd: list[str], cwd: Path, env: dict[str, str] | None = None, timeout: float = 600) -> str:
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, (f"{' '.join(cmd)} exited {proc.returncode}:\n{proc.stdout[-3000:]}\n"
                                  f"{proc.stderr[-3000:]}")
    return proc.stdout + proc.stderr


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv with the project's wheel installed, built from the repository without build isolation."""
    work = tmp_path_factory.mktemp("wheel")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--wheel-dir",
          str(work / "dist"), str(REPO)], cwd=work)
    (wheel,) = (work / "dist").glob("topomask-*.whl")
    env_dir = work / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    python = env_dir / "bin" / "python"
    site = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=work)
                .strip().splitlines()[-1])
    (site / "_topomask_test_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-index", str(wheel)],
         cwd=work)
    return env_dir


def test_the_wheel_carries_the_configs_and_the_package_finds_them_there(installed: Path) -> None:
    python = installed / "bin" / "python"
    out = _run([str(python), "-c", "import topomask, topomask.harness.resolvers as r; "
                "print(topomask.__file__); print(r.CONF_DIR); print(r.SWEEPS_DIR)"], cwd=installed)
    package, conf, sweeps = (Path(line) for line in out.strip().splitlines()[-3:])
    assert installed in package.parents and REPO not in package.parents
    assert conf == package.parent / "_configs" / "conf" and (conf / "run.yaml").is_file()
    assert sorted(p.name for p in sweeps.glob("*.yaml")) == sorted(p.name for p in (REPO / "sweeps").glob("*.yaml"))
    assert len(list(conf.rglob("*.yaml"))) == len(list((REPO / "conf").rglob("*.yaml")))


@pytest.mark.slow
def test_a_job_and_a_report_run_from_an_empty_folder(installed: Path, tmp_path: Path) -> None:
    empty = tmp_path / "elsewhere"
    empty.mkdir()
    env = {**os.environ, "TOPOMASK_RUNS": str(empty / "runs"), "TOPOMASK_CACHE": str(empty / "cache")}
    # output=bezier: the wheel's copy of the numba kernels compiles from a cold cache (keyed by the source path);
    # the mask decoder's kernels alone took 22 of the job's 69 s, and decoding is not what this test is about
    out = _run([str(installed / "bin" / "topomask-run"), "data=synthetic_tiny", "trainer.max_steps=1",
                "trainer.enable_progress_bar=false", "baselines.types=[empty]", "output=bezier"], cwd=empty, env=env)
    assert "[topomask] trained: record" in out
    assert list((empty / "runs" / "train").glob("*/eval/*/final_metrics.json"))
    status = _run([str(installed / "bin" / "topomask-report"), "--status", "sweeps=threshold",
                   "data=synthetic_tiny"], cwd=empty, env=env)
    assert "== threshold:" in status
