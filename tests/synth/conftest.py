"""Fixtures: one tiny synthetic world per test session (generated once, ~10-30 s on 2 cores)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from topomask.synth import generate_world, make_config

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared"
AV2_TESTDATA = SHARED / "data" / "av2-api-testdata"


@pytest.fixture(scope="session")
def tiny_cfg():
    return make_config("tiny", seed=3, workers=2)


@pytest.fixture(scope="session")
def tiny_world(tmp_path_factory: pytest.TempPathFactory, tiny_cfg) -> Path:
    """Root of a freshly generated tiny world."""
    return generate_world(tiny_cfg, tmp_path_factory.mktemp("synth") / "world", progress=False)


@pytest.fixture(scope="session")
def world_doc(tiny_world: Path) -> dict:
    return json.loads((tiny_world / "world.json").read_text())


@pytest.fixture(scope="session")
def log_dirs(tiny_world: Path) -> list[Path]:
    return sorted((tiny_world / "logs").iterdir())


@pytest.fixture(scope="session")
def real_log_dirs() -> list[Path]:
    if not AV2_TESTDATA.is_dir():
        pytest.skip(f"real AV2 test logs not found at {AV2_TESTDATA}")
    from topomask.av2 import find_logs

    return [p for p in find_logs(AV2_TESTDATA) if (p / "city_SE3_egovehicle.feather").is_file()]
