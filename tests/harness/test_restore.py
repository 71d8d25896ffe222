"""Records restored from a findings manifest (:mod:`topomask.harness.restore`, ``findings --restore``): a checkout
without the run folders regenerates the same report, skips the restored cells, and is told where a record on disk
disagrees with the manifest or the manifest is not one."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from omegaconf import OmegaConf
from test_findings import FINDINGS, _metrics
from toy_cli import HERE, toy_env

import topomask.findings as findings_cli
import topomask.report as report
from topomask.harness.findings import FindingsSpec
from topomask.harness.jobs import train_dir
from topomask.harness.records import RunRecord, read_record, write_record
from topomask.harness.restore import ManifestError, load_manifest, restore_records
from topomask.harness.status import cell_record, cell_record_dir, count_done
from topomask.harness.sweeps import Cell, sweep_cells
from topomask.harness.tasks import _load_trained

COMMIT = "0123456789abcdef"


def _record_training_and_evaluations(cells: list[Cell]) -> None:
    """What the harness leaves: per cell a training record (timed, resumed at step 150 for seed 1) and its
    evaluation record under the training's folder, metrics in the evaluator's key order."""
    for cell in cells:
        seed = int(cell.cfg.seed)
        trained = train_dir(cell.cfg)
        write_record(trained, RunRecord(
            kind="train", config_hash=trained.name, config={}, seed=seed, git={"commit": COMMIT, "dirty": False},
            metrics={}, timings_s={"fit": 600.0 + seed, "fit_cpu": 1170.0}, hardware={}, steps=1500,
            resumed_from_step=150 if seed == 1 else None))
        job = cell_record_dir(cell)
        write_record(job, RunRecord(
            kind="eval", config_hash=job.name, config={}, seed=seed, git={"commit": COMMIT, "dirty": False},
            metrics=_metrics(cell), timings_s={}, hardware={}, train_hash=trained.name,
            extra={"trained_dir": str(trained)}))


@pytest.fixture(scope="module")
def committed_report(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A findings file and its report written from the harness's records (``reports/``), the run folders then
    deleted, as in a fresh clone. Made once per module (and xdist worker): the tests only read both files."""
    root = tmp_path_factory.mktemp("committed")
    with pytest.MonkeyPatch.context() as patch:
        for key, value in toy_env(root).items():
            patch.setenv(key, value)
        patch.syspath_prepend(str(HERE))
        patch.chdir(root)
        findings = root / "findings.yaml"
        findings.write_text(FINDINGS)
        spec = FindingsSpec.load(findings)
        cells = sweep_cells("split_wise", spec.overrides("split_wise"))
        _record_training_and_evaluations(cells)
        out = root / "reports"
        assert report.main(["--findings", str(findings), "--out", str(out)]) == 0
        shutil.rmtree(root / "runs")
        assert count_done(cells) == 0
    return findings, out


@pytest.fixture
def committed(committed_report: tuple[Path, Path], toy_runs: Path, tmp_path: Path) -> tuple[Path, Path, list[Cell]]:
    """:func:`committed_report` (the report copied into this test's folder) and its cells, composed here, whose
    run folders (this test's, empty) hold no record."""
    findings, report_dir = committed_report
    out = shutil.copytree(report_dir, tmp_path / "reports")
    cells = sweep_cells("split_wise", FindingsSpec.load(findings).overrides("split_wise"))
    assert count_done(cells) == 0
    return findings, out, cells


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def test_restored_records_regenerate_the_report_byte_for_byte(committed: tuple[Path, Path, list[Cell]],
                                                              tmp_path: Path) -> None:
    findings, out, cells = committed
    before = _files(out)
    manifest = json.loads(before["manifest.json"])
    assert [c["record_commits"] for c in manifest["cells"]] == [[COMMIT[:12]]] * len(cells)
    assert findings_cli.main([str(findings), "--restore", str(out / "manifest.json")]) == 0
    assert count_done(cells) == len(cells)
    again = tmp_path / "again"
    assert report.main(["--findings", str(findings), "--out", str(again)]) == 0
    assert _files(again) == before  # tables (CSV row order included), FINDINGS.md, manifest: the same bytes
    record = cell_record(cells[0])
    assert record is not None and record.git == {"commit": None, "dirty": None}
    assert record.extra["restored"]["made_at"] == [COMMIT[:12]]
    assert record.extra["restored"]["manifest"] == str(out / "manifest.json")
    assert len(record.extra["restored"]["manifest_sha256"]) == 64
    first = manifest["cells"][0]
    assert (first["train_wall_min"], first["train_timed_steps"]) == (10.0, 1500)
    resumed = next(c for c in manifest["cells"] if "seed=1" in c["overrides"])
    assert resumed["train_timed_steps"] == 1350  # a resumed training's minutes cover its final attempt only


def test_restore_keeps_records_on_disk_and_reports_those_that_differ(committed: tuple[Path, Path, list[Cell]],
                                                                     capsys: pytest.CaptureFixture[str]) -> None:
    findings, out, cells = committed
    spec = FindingsSpec.load(findings)
    composed = {"split_wise": cells}
    first = restore_records(out / "manifest.json", composed, spec.scale, spec.seeds)
    assert (len(first.restored), len(first.trainings), first.kept, first.differ) == (9, 9, 0, [])
    second = restore_records(out / "manifest.json", composed, spec.scale, spec.seeds)
    assert (len(second.restored), second.kept, second.differ) == (0, 9, [])
    job = cell_record_dir(cells[4])
    record = read_record(job)
    assert record is not None
    changed = json.loads(json.dumps(record.metrics))
    changed["mask"]["remapped"]["OLS_l"] += 0.01
    write_record(job, RunRecord.from_dict({**record.to_dict(), "metrics": changed, "extra": {}}))
    assert findings_cli.main([str(findings), "--restore", str(out / "manifest.json")]) == 1
    err = capsys.readouterr().err
    assert f"`python -m topomask.run {' '.join(cells[4].overrides)}` differs from the manifest" in err
    assert "mask/remapped/OLS_l: record" in err
    assert read_record(job).metrics == changed  # never replaced


def test_a_restored_training_cannot_be_evaluated_under_new_settings(committed: tuple[Path, Path, list[Cell]]
                                                                    ) -> None:
    findings, out, cells = committed
    spec = FindingsSpec.load(findings)
    restore_records(out / "manifest.json", {"split_wise": cells}, spec.scale, spec.seeds)
    trained = train_dir(cells[0].cfg)
    with pytest.raises(FileNotFoundError, match=r"restored from .*manifest.json \(records only, no "
                                                r"checkpoints/last.ckpt\).*delete the folder to train it again"):
        _load_trained(OmegaConf.create({}), trained)


def test_a_cell_without_metrics_is_left_to_train(committed: tuple[Path, Path, list[Cell]], tmp_path: Path) -> None:
    findings, out, cells = committed
    data = json.loads((out / "manifest.json").read_text())
    data["cells"][2]["metrics"] = None
    partial = tmp_path / "partial.json"
    partial.write_text(json.dumps(data))
    spec = FindingsSpec.load(findings)
    result = restore_records(partial, {"split_wise": cells}, spec.scale, spec.seeds)
    assert (len(result.restored), result.without_metrics) == (8, 1)
    assert cell_record(cells[2]) is None and count_done(cells) == 8


@pytest.mark.parametrize(("edit", "message"), [
    (lambda d: d.pop("cells"), r"field 'cells' missing or not a list"),
    (lambda d: d.pop("record_commits"), r"field 'record_commits' missing"),
    (lambda d: d["cells"][3].pop("overrides"), r"cells\[3\]: field\(s\) \['overrides'\] missing"),
    (lambda d: d["cells"][0].update(metrics=[1, 2]), r"cells\[0\]: field 'metrics' must be an object or null"),
    (lambda d: d.update(seeds=[0, 1]), r"scale 'cpu' over seeds \[0, 1\], but the findings set is scale 'cpu' over "
                                       r"seeds \[0, 1, 2\]"),
    (lambda d: d["cells"][5]["overrides"].append("split=farB"), r"cells\[5\] \(split_wise: .*split=farB\) is not a "
                                                                r"cell of the findings set"),
])
def test_a_malformed_or_foreign_manifest_fails_naming_the_file_and_field(
        committed: tuple[Path, Path, list[Cell]], tmp_path: Path, edit, message: str) -> None:
    findings, out, cells = committed
    data = json.loads((out / "manifest.json").read_text())
    edit(data)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    spec = FindingsSpec.load(findings)
    with pytest.raises(ManifestError, match=f"{bad}: {message}"):
        restore_records(bad, {"split_wise": cells}, spec.scale, spec.seeds)
    assert count_done(cells) == 0  # nothing written before the whole manifest is checked


def test_a_manifest_that_is_not_json_fails_naming_the_file(tmp_path: Path) -> None:
    path = tmp_path / "manifest.json"
    path.write_text('{"cells": [')
    with pytest.raises(ManifestError, match=f"{path}: not a readable JSON manifest"):
        load_manifest(path)
