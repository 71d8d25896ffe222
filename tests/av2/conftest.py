"""Fixtures: the four real AV2 sensor logs in ../shared/data/av2-api-testdata (skipped where absent)."""

from __future__ import annotations

from pathlib import Path

import pytest

from topomask.av2 import find_logs

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared"
AV2_TESTDATA = SHARED / "data" / "av2-api-testdata"
CALIBRATED_LOG = "7fab2350-7eaf-3b7e-a39d-6937a4c1bede"


@pytest.fixture(scope="session")
def real_logs() -> dict[str, Path]:
    """log id -> folder of the real AV2 logs."""
    if not AV2_TESTDATA.is_dir():
        pytest.skip(f"real AV2 test logs not found at {AV2_TESTDATA}")
    return {p.name: p for p in find_logs(AV2_TESTDATA)}


@pytest.fixture(scope="session")
def calibrated_log(real_logs: dict[str, Path]) -> Path:
    """The one real log with calibration feathers and two LiDAR sweeps."""
    return real_logs[CALIBRATED_LOG]
