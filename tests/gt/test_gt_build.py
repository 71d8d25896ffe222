"""``build_dataset`` / ``python -m topomask.gt``: resume, bad logs, unknown names, parallel = serial."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from topomask.av2 import find_logs, find_map_file
from topomask.gt import GroundTruthBuildError, build_dataset
from topomask.gt.__main__ import main

GOOD = "adcf7d18-0510-35b0-a2fa-b4cea13a6d76"
ALSO_GOOD = "7fab2350-7eaf-3b7e-a39d-6937a4c1bede"


@pytest.fixture()
def two_logs(tmp_path: Path, shared_data) -> Path:
    """A folder with copies (without LiDAR) of two real logs."""
    root = tmp_path / "logs"
    for log_dir in find_logs(shared_data[0]):
        if log_dir.name in (GOOD, ALSO_GOOD):
            shutil.copytree(log_dir, root / log_dir.name, ignore=shutil.ignore_patterns("lidar", "*.npy"))
    return root


def _mtimes(out: Path) -> dict[str, int]:
    return {p.parent.name: p.stat().st_mtime_ns for p in (out / "logs").glob("*/DONE.json")}


def test_resume_skips_finished_logs_and_redoes_half_written_ones(two_logs: Path, tmp_path: Path,
                                                                 shared_data) -> None:
    out = tmp_path / "out"
    first = build_dataset(two_logs, out, openlane_dict=shared_data[1], workers=1, progress=False)
    assert sorted(first.redone) == [ALSO_GOOD, GOOD]
    stamps = _mtimes(out)
    second = build_dataset(two_logs, out, openlane_dict=shared_data[1], workers=1, progress=False)
    assert second.redone == [] and _mtimes(out) == stamps
    # A log killed before its DONE marker (frames.pkl half-written or present) is redone.
    (out / "logs" / GOOD / "DONE.json").unlink()
    (out / "logs" / GOOD / "frames.pkl").write_bytes(b"\x80\x05truncated")
    third = build_dataset(two_logs, out, openlane_dict=shared_data[1], workers=1, progress=False)
    assert third.redone == [GOOD]
    with (out / "logs" / GOOD / "frames.pkl").open("rb") as fh:
        assert len(pickle.load(fh)) == 32
    # Other options (range) are a different dataset: nothing is reused.
    assert sorted(build_dataset(two_logs, out, "r100", openlane_dict=shared_data[1], workers=1,
                                progress=False).redone) == [ALSO_GOOD, GOOD]
    assert not list(out.rglob("*.tmp"))


@pytest.mark.parametrize("breakage", ["missing map", "malformed map", "no poses"])
def test_a_bad_log_names_log_and_file_and_the_others_complete(two_logs: Path, tmp_path: Path, breakage: str,
                                                              capsys: pytest.CaptureFixture) -> None:
    bad = two_logs / GOOD
    if breakage == "missing map":
        find_map_file(bad).unlink()
        expected = f"log {GOOD}: {bad / 'map'}: no map file"
    elif breakage == "malformed map":
        path = find_map_file(bad)
        path.write_text(path.read_text()[:5000])
        expected = f"log {GOOD}: {path}: malformed JSON"
    else:
        (bad / "city_SE3_egovehicle.feather").unlink()
        expected = f"log {GOOD}: {bad / 'city_SE3_egovehicle.feather'}: file not found"
    out = tmp_path / "out"
    with pytest.raises(GroundTruthBuildError) as err:
        build_dataset(two_logs, out, workers=1, progress=False)
    assert expected in err.value.failures[GOOD] and set(err.value.failures) == {GOOD}
    assert (out / "logs" / ALSO_GOOD / "DONE.json").is_file()
    assert not (out / "logs" / GOOD / "DONE.json").exists()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["logs"] == [ALSO_GOOD] and GOOD in manifest["failures"]
    # The command reports it and exits 1; with --skip-bad-logs it writes the split of the good log.
    assert main(["--logs", str(two_logs), "--out", str(out), "--workers", "1", "--no-progress"]) == 1
    assert expected in capsys.readouterr().err
    assert main(["--logs", str(two_logs), "--out", str(out), "--workers", "1", "--no-progress",
                 "--skip-bad-logs"]) == 0
    assert json.loads((out / "splits" / "original.json").read_text())["assignment"].keys() == {ALSO_GOOD}


def test_unknown_split_and_range_list_the_valid_ones(two_logs: Path, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture) -> None:
    assert main(["--logs", str(two_logs), "--out", str(tmp_path / "o"), "--split", "nearest"]) == 2
    assert "valid splits: original, near, farA, farB, farC" in capsys.readouterr().err
    assert main(["--logs", str(two_logs), "--out", str(tmp_path / "o"), "--range", "r75"]) == 2
    assert "valid ranges: r50, r100" in capsys.readouterr().err
    with pytest.raises(ValueError, match="valid splits"):
        build_dataset(two_logs, tmp_path / "o", split="Near", progress=False)
    assert not (tmp_path / "o").exists()  # rejected before any work


def test_a_folder_without_logs_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "empty").mkdir()
    assert main(["--logs", str(tmp_path / "empty"), "--out", str(tmp_path / "o")]) == 2
    assert "no AV2 logs found" in capsys.readouterr().err
    world = tmp_path / "world"
    (world / "logs").mkdir(parents=True)
    (world / "world.json").write_text("{}")
    with pytest.raises(FileNotFoundError, match="no COMPLETE marker"):
        build_dataset(world, tmp_path / "o", progress=False)


def test_splits_without_their_inputs_fail_before_any_work(two_logs: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="split 'near' needs zones"):
        build_dataset(two_logs, tmp_path / "o", split="near", workers=1, progress=False)
    zones = tmp_path / "zones.json"
    zones.write_text(json.dumps({"zones": {}, "far_folds": {"farA": {"train": ["PIT"], "val": ["MIA"]}}}))
    with pytest.raises(ValueError, match="far_folds has no 'farB'; defined folds: farA"):
        build_dataset(two_logs, tmp_path / "o", split="farB", zones=zones, workers=1, progress=False)
    with pytest.raises(FileNotFoundError, match=r"Lilja et al\. list for near/train not found"):
        build_dataset(two_logs, tmp_path / "o", split="near", lilja=tmp_path, workers=1, progress=False)
    assert not (tmp_path / "o").exists()


def test_command_runs_in_parallel_processes_like_in_process(two_logs: Path, tmp_path: Path, shared_data) -> None:
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    cmd = [sys.executable, "-m", "topomask.gt", "--logs", str(two_logs), "--out", str(tmp_path / "par"),
           "--range", "r50", "--openlane-dict", str(shared_data[1]), "--workers", "2", "--info-json"]
    run = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "ground truth r50" in run.stderr  # the progress bar
    assert "overlap val: 0.0% of 32 keyframes" in run.stdout
    serial = build_dataset(two_logs, tmp_path / "ser", openlane_dict=shared_data[1], workers=1, progress=False)
    for part, path in serial.collections.items():
        with (tmp_path / "par" / path.name).open("rb") as fh:
            par = pickle.load(fh)
        with path.open("rb") as fh:
            ser = pickle.load(fh)
        assert par.keys() == ser.keys(), part
        for key in ser:
            for x, y in zip(par[key]["annotation"]["lane_centerline"], ser[key]["annotation"]["lane_centerline"]):
                assert (x["points"] == y["points"]).all()
    assert len(list((tmp_path / "par" / "release" / "original").glob("*/*/info/*.json"))) == 64
