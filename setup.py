"""Build hook: the wheel carries the top-level ``conf/`` and ``sweeps/`` inside the package, as
``topomask/_configs/{conf,sweeps}``, where :func:`topomask.harness.resolvers.config_root` finds them when the package
runs without its source tree (``pip install .``, a wheel). The folders stay at the top level of the project, where a
checkout and an editable install read them. Everything else is in ``pyproject.toml``."""

from __future__ import annotations

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

PROJECT = Path(__file__).resolve().parent
CONFIG_FOLDERS = ("conf", "sweeps")


class BuildPyWithConfigs(build_py):
    """``build_py`` that also copies :data:`CONFIG_FOLDERS` into ``<build_lib>/topomask/_configs/``."""

    def run(self) -> None:
        super().run()
        target = Path(self.build_lib) / "topomask" / "_configs"
        shutil.rmtree(target, ignore_errors=True)  # a file removed from conf/ must not survive in an old build/
        for name in CONFIG_FOLDERS:
            shutil.copytree(PROJECT / name, target / name, dirs_exist_ok=True,
                            ignore=shutil.ignore_patterns("__pycache__"))


setup(cmdclass={"build_py": BuildPyWithConfigs})
