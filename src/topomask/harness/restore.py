"""Run records restored from a committed ``manifest.json``, so a findings set resumes where its committed report
left off in a checkout without the run folders.

The run folders (``runs/<scale>/...``: checkpoints, raw-output caches, records) are never committed. A fresh clone,
or a workspace lost between sessions, has none of them: ``python -m topomask.report --findings`` could not
regenerate the committed report, and ``python -m topomask.findings`` would retrain every cell. The committed
``manifest.json`` (:func:`topomask.harness.findings.manifest`) holds what the report reads from each cell's record:
its metrics, its training minutes and the commits it was made at. :func:`restore_records` writes, for every
manifest cell with metrics whose record is not on disk, the record the harness and the report read, in the folder
the harness would have written it to:

* a ``task=prepare`` cell: its prepare record (``<runs>/prepare/<data key>``);
* a trained cell: its evaluation record (``<train>/eval/<eval hash>``) and, where the training has none, a
  training record (``<train>``), so that the findings runner and ``topomask.run`` skip the cell instead of
  retraining it. A restored training has no checkpoint: evaluating it under settings the manifest lacks fails and
  says so (delete its folder to train it again).

Every restored record says so in ``extra["restored"]`` (the manifest's path and SHA-256, the commits the original
records were made at, the training minutes, the CPU kind they were made on) and has no ``git`` commit of its own: no
code ran to make it. Records already on disk are never replaced; one whose metrics differ from the manifest's is
reported, since a rerun of the same command should reproduce them exactly (the determinism rule).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from omegaconf import OmegaConf

from topomask.harness.jobs import data_key, eval_dir, prepare_dir, train_dir
from topomask.harness.records import RunRecord, read_record, write_record
from topomask.harness.sweeps import Cell

TRAIN_MINUTES_KEYS: Final[tuple[str, ...]] = ("train_wall_min", "train_cpu_min", "train_timed_steps")
CELL_KEYS: Final[tuple[str, ...]] = ("table", "overrides", "metrics")


class ManifestError(ValueError):
    """A manifest file is not a findings manifest, or does not describe the findings set's cells."""


@dataclass
class RestoreResult:
    """What :func:`restore_records` did.

    Attributes:
        restored: folders a record was written to (evaluation / prepare records; training records are counted in
            ``trainings``).
        trainings: training folders given a restored training record.
        kept: cells whose record was already on disk (left as they are).
        differ: ``(command, what differs)`` of kept records whose metrics are not the manifest's.
        without_metrics: manifest cells that had no record when the manifest was written (nothing to restore).
    """

    restored: list[Path] = field(default_factory=list)
    trainings: list[Path] = field(default_factory=list)
    kept: int = 0
    differ: list[tuple[str, str]] = field(default_factory=list)
    without_metrics: int = 0


def load_manifest(path: Path) -> dict[str, Any]:
    """The manifest at ``path``, its structure checked.

    Raises:
        ManifestError: not JSON, or a missing / mistyped field (naming the file, the cell and the field).
    """
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ManifestError(f"{path}: not a readable JSON manifest ({err})") from err
    if not isinstance(data, dict) or not isinstance(data.get("cells"), list):
        raise ManifestError(f"{path}: field 'cells' missing or not a list; expected the manifest.json that "
                            "`python -m topomask.report --findings` writes")
    for key in ("scale", "seeds", "record_commits"):
        if key not in data:
            raise ManifestError(f"{path}: field {key!r} missing; expected the manifest.json that "
                                "`python -m topomask.report --findings` writes")
    for index, cell in enumerate(data["cells"]):
        missing = [key for key in CELL_KEYS if not isinstance(cell, dict) or key not in cell]
        if missing:
            raise ManifestError(f"{path}: cells[{index}]: field(s) {missing} missing (a cell has {list(CELL_KEYS)})")
        if not isinstance(cell["overrides"], list) or not all(isinstance(o, str) for o in cell["overrides"]):
            raise ManifestError(f"{path}: cells[{index}]: field 'overrides' must be a list of strings")
        if cell["metrics"] is not None and not isinstance(cell["metrics"], dict):
            raise ManifestError(f"{path}: cells[{index}]: field 'metrics' must be an object or null, "
                                f"got {type(cell['metrics']).__name__}")
    return data


def _differences(found: Mapping[str, Any], wanted: Mapping[str, Any], prefix: str = "") -> list[str]:
    """Paths (``mask/v1.1/DET_l``) where two nested metric dicts differ, with both values."""
    out = []
    for key in sorted(set(found) | set(wanted)):
        name = f"{prefix}{key}"
        a, b = found.get(key), wanted.get(key)
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            out += _differences(a, b, name + "/")
        elif a != b:
            out.append(f"{name}: record {a!r}, manifest {b!r}")
    return out


def _restored_record(kind: str, config_hash: str, cell: Cell, metrics: dict[str, Any], restored: dict[str, Any],
                     extra: Mapping[str, Any] | None = None, **fields: Any) -> RunRecord:
    seed = cell.cfg.get("seed")
    return RunRecord(kind=kind, config_hash=config_hash, config=OmegaConf.to_container(cell.cfg, resolve=True),
                     seed=None if seed is None else int(seed), git={"commit": None, "dirty": None}, metrics=metrics,
                     timings_s={}, hardware={}, overrides=list(cell.overrides),
                     extra={"restored": restored, **(extra or {})}, **fields)


def restore_records(manifest_path: Path, cells: Mapping[str, Sequence[Cell]], scale: str,
                    seeds: Sequence[int]) -> RestoreResult:
    """Write the records of ``manifest_path``'s cells that are not on disk (module docstring).

    ``cells``: sweep -> its composed cells, the findings set's (of scale ``scale`` over ``seeds``).

    Raises:
        ManifestError: a malformed manifest, another scale or seeds, or a manifest cell that is not one of
            ``cells`` (a manifest written for another findings file).
    """
    data = load_manifest(manifest_path)
    if data["scale"] != scale or list(data["seeds"]) != list(seeds):
        raise ManifestError(f"{manifest_path}: scale {data['scale']!r} over seeds {data['seeds']}, but the findings "
                            f"set is scale {scale!r} over seeds {list(seeds)}")
    by_key = {(sweep, tuple(cell.overrides)): cell for sweep, group in cells.items() for cell in group}
    source = {"manifest": str(manifest_path), "manifest_sha256": hashlib.sha256(manifest_path.read_bytes()).hexdigest()}
    matched = []
    for index, row in enumerate(data["cells"]):  # every cell matched before anything is written
        cell = by_key.get((row["table"], tuple(row["overrides"])))
        if cell is None:
            raise ManifestError(f"{manifest_path}: cells[{index}] ({row['table']}: python -m topomask.run "
                                f"{' '.join(row['overrides'])}) is not a cell of the findings set; was the manifest "
                                "written for another findings file?")
        matched.append((row, cell))
    result = RestoreResult()
    for row, cell in matched:
        command = "python -m topomask.run " + " ".join(row["overrides"])
        if row["metrics"] is None:
            result.without_metrics += 1
            continue
        restored = {**source, "made_at": list(row.get("record_commits") or data["record_commits"]),
                    "train_minutes": {key: row.get(key) for key in TRAIN_MINUTES_KEYS},
                    "cpu_kind": row.get("cpu_kind")}
        if cell.cfg.task == "prepare":
            job, key = prepare_dir(cell.cfg), None
        else:
            trained = Path(cell.cfg.eval_run) if cell.cfg.get("eval_run") else train_dir(cell.cfg)
            job = eval_dir(cell.cfg, trained)
            key = job.name  # eval_dir's last part is eval_hash(cell.cfg, trained.name)
        existing = read_record(job)
        if existing is not None:
            result.kept += 1
            differences = _differences(existing.metrics, row["metrics"])
            if differences:
                result.differ.append((command, "; ".join(differences[:3]) + (" ..." if len(differences) > 3 else "")))
            continue
        if key is None:
            write_record(job, _restored_record("prepare", job.name, cell, row["metrics"], restored))
        else:
            if read_record(trained) is None:
                write_record(trained, _restored_record("train", trained.name, cell, {}, restored))
                result.trainings.append(trained)
            facts = {"trained_dir": str(trained), "raw_cache_key": data_key(cell.cfg)}
            write_record(job, _restored_record("eval", key, cell, row["metrics"], restored, facts,
                                               train_hash=trained.name))
        result.restored.append(job)
    return result
