"""Fixtures: the real AV2 logs and the OpenLane-V2 split file in ../shared (skipped where absent), the
ground truth built from them once per session."""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest

from topomask.gt import build_dataset

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared"
AV2_TESTDATA = SHARED / "data" / "av2-api-testdata"
OPENLANE_DICT = SHARED / "data" / "openlane-v2-split-defs" / "data_dict_subset_A.json"
SEGMENT_OF_LOG = {  # docs/reference/data-formats.md, "Real test data"
    "7fab2350-7eaf-3b7e-a39d-6937a4c1bede": ("val", "10073"),
    "adcf7d18-0510-35b0-a2fa-b4cea13a6d76": ("train", "00469"),
    "3b3570b4-7b0b-3268-a571-b0889dbf40b6": ("val", "10037"),
    "3bffdcff-c3a7-38b6-a0f2-64196d130958": ("val", "10038"),
}


@pytest.fixture(scope="session")
def shared_data() -> tuple[Path, Path]:
    if not AV2_TESTDATA.is_dir() or not OPENLANE_DICT.is_file():
        pytest.skip(f"real AV2 logs / OpenLane-V2 split file not found under {SHARED / 'data'}")
    return AV2_TESTDATA, OPENLANE_DICT


@pytest.fixture(scope="session", params=["r50", "r100"])
def real_gt(request: pytest.FixtureRequest, shared_data: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory):
    """``(result, frames by log id)`` of the ground truth of the four real logs at r50 and r100."""
    logs, openlane = shared_data
    out = tmp_path_factory.mktemp(f"gt-{request.param}")
    result = build_dataset(logs, out, request.param, openlane_dict=openlane, workers=1, progress=False)
    frames = {}
    for log_id in result.logs:
        with (out / "logs" / log_id / "frames.pkl").open("rb") as fh:
            frames[log_id] = pickle.load(fh)
    return result, frames
