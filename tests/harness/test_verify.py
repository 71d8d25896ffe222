"""``findings --verify``'s comparison (:mod:`topomask.harness.verify`): exact on the cell's CPU kind or for a cell
that trains nothing, within twice the seed spread on another kind; and the selection of manifest cells."""

from __future__ import annotations

from pathlib import Path

import pytest

from topomask.findings import select_rows
from topomask.harness.verify import EXACT, WITHIN, check_cell, check_lines, flat_metrics


def _row(seed: int, det: float, kind: str | None = "avx2", precision: str | None = "32-true") -> dict:
    overrides = ["sweeps=split_wise", "split=near", "+scale=cpu", f"seed={seed}"]
    return {"table": "split_wise", "overrides": overrides, "command": "python -m topomask.run " + " ".join(overrides),
            "precision": precision, "cpu_kind": kind,
            "metrics": {"mask": {"v1.1": {"DET_l": det, "OLS_l": 0.5}}, "empty": {"v1.1": {"DET_l": 0.0}}}}


ROWS = [_row(0, 0.10), _row(1, 0.12), _row(2, 0.14)]  # DET_l: sample std 0.02, twice it 0.04


def test_flat_metrics_walk_the_record_in_order() -> None:
    assert list(flat_metrics(ROWS[0]["metrics"])) == [("mask/v1.1/DET_l", 0.10), ("mask/v1.1/OLS_l", 0.5),
                                                     ("empty/v1.1/DET_l", 0.0)]


def test_same_cpu_kind_must_be_bitwise() -> None:
    same = check_cell(ROWS[1], ROWS, ROWS[1]["metrics"], "avx2")
    assert same.rule == EXACT and same.passed
    drifted = {"mask": {"v1.1": {"DET_l": 0.12 + 1e-9, "OLS_l": 0.5}}, "empty": {"v1.1": {"DET_l": 0.0}}}
    check = check_cell(ROWS[1], ROWS, drifted, "avx2")
    assert not check.passed and [m.name for m in check.failed] == ["mask/v1.1/DET_l"]
    assert "verify FAIL (exact" in check_lines(check)[0]


def test_another_cpu_kind_is_judged_against_twice_the_seed_spread() -> None:
    near = {"mask": {"v1.1": {"DET_l": 0.12 + 0.039, "OLS_l": 0.5}}, "empty": {"v1.1": {"DET_l": 0.0}}}
    check = check_cell(ROWS[1], ROWS, near, "avx512_bf16")
    assert check.rule == WITHIN and check.passed
    (det,) = [m for m in check.metrics if m.name == "mask/v1.1/DET_l"]
    assert det.two_sigma == pytest.approx(0.04) and det.difference == pytest.approx(0.039)
    far = {"mask": {"v1.1": {"DET_l": 0.12 + 0.041, "OLS_l": 0.5}}, "empty": {"v1.1": {"DET_l": 0.0}}}
    failed = check_cell(ROWS[1], ROWS, far, "avx512_bf16")
    assert [m.name for m in failed.failed] == ["mask/v1.1/DET_l"]
    assert "2 sigma 0.0400" in "\n".join(check_lines(failed))
    # a metric the rerun lacks fails under either rule
    assert not check_cell(ROWS[1], ROWS, {"mask": {"v1.1": {"DET_l": 0.12}}}, "avx2").passed


def test_a_cell_that_trains_nothing_is_exact_on_every_machine() -> None:
    prepare = {**_row(0, 0.1, kind="avx2", precision=None), "table": "dataset_splits"}
    assert check_cell(prepare, [prepare], prepare["metrics"], "amx").rule == EXACT


def test_cells_are_selected_by_index_overrides_or_command(tmp_path: Path) -> None:
    manifest = tmp_path / "manifest.json"
    assert select_rows(ROWS, ["2"], manifest) == [ROWS[2]]
    assert select_rows(ROWS, [" ".join(ROWS[1]["overrides"])], manifest) == [ROWS[1]]
    assert select_rows(ROWS, [ROWS[0]["command"]], manifest) == [ROWS[0]]
    with pytest.raises(ValueError, match=r"--verify 7: .*manifest.json has cells 0\.\.2"):
        select_rows(ROWS, ["7"], manifest)
    with pytest.raises(ValueError, match=r"no cell of .* has these overrides"):
        select_rows(ROWS, ["sweeps=split_wise split=farB"], manifest)
