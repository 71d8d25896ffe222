"""Fixtures of the harness tests (helpers live in :mod:`toy_cli`)."""

from __future__ import annotations

from pathlib import Path

import pytest
from toy_cli import HERE, toy_env


@pytest.fixture
def toy_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """In-process equivalent of :func:`toy_env` (for compose-based tests); returns the runs folder."""
    for key, value in toy_env(tmp_path).items():
        monkeypatch.setenv(key, value)
    monkeypatch.syspath_prepend(str(HERE))
    monkeypatch.chdir(tmp_path)
    return tmp_path / "runs"
