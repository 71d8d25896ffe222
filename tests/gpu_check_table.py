"""What the CPU fallback of ``benchmarks/gpu_check.py`` (``--device cpu --tiny``) must show, asserted on the table
of the suite's one full run of it (``tests/test_device_kit.py``: the check run from the device kit alone)."""

from __future__ import annotations

import json
from pathlib import Path

from topomask.harness.raw_cache import RAW_DIR
from topomask.harness.records import RECORD_FILE
from topomask.harness.tasks import ATTEMPTS_FILE

SECTIONS = {"cuda", "train_te", "data_path", "eval_cache", "pool_table", "train_ma", "train_bda", "bev_pool",
            "evaluator", "ddp"}


def value(rows: list[dict], section: str, metric: str) -> dict:
    """The one row of ``section`` named ``metric``."""
    (match,) = [r for r in rows if r["section"] == section and r["metric"] == metric]
    return match


def assert_cpu_table(rows: list[dict], printed: str, ddp_work: Path) -> None:
    """What ``gpu_check.py --device cpu --tiny --ddp-work DDP_WORK`` must show: every section ran and passed, with
    its figures in their places, and the 2-rank run's folder holds one record from rank 0. Rows are read from
    ``--out`` (CSV or JSON: values as text). ``tests/test_device_kit.py`` runs the check from the device kit alone and
    asserts this on its table, so the whole CPU fallback runs once in the suite."""
    assert "gpu_check: 0 failed" in printed and "bev.weights=null" in printed
    assert {r["section"] for r in rows} == SECTIONS
    assert all(r["status"] in ("pass", "info") for r in rows), [r for r in rows if r["status"] == "fail"]
    for attention, reference in (("ma", "24.8 ms"), ("bda", "18.5 ms")):
        step = value(rows, f"train_{attention}", "train step, batch 1")
        assert step["status"] == "pass" and float(step["value"]) > 0
        decoder = value(rows, f"train_{attention}", "decoder forward")
        assert float(decoder["value"]) > 0 and reference in decoder["reference"]
    te_step = value(rows, "train_te", "train step, batch 1")
    assert te_step["status"] == "pass" and float(te_step["value"]) > 0
    assert float(value(rows, "data_path", "samples/s, one worker")["value"]) > 0
    assert 17.0 < float(value(rows, "data_path", "bytes a sample")["value"]) < 18.0  # real AV2 sizes, uint8
    consumed = float(value(rows, "data_path", "samples/s the train_te step consumes")["value"])
    assert abs(consumed - 1000 / float(te_step["value"])) <= 1e-3 * consumed + 1e-3  # batch 1 over the step
    assert int(value(rows, "data_path", "workers a rank to keep up")["value"]) >= 1
    assert value(rows, "eval_cache", "bytes a frame at a trained model's density")["status"] == "pass"
    assert float(value(rows, "eval_cache", "bytes a predicted frame, random weights")["value"]) > 0
    assert value(rows, "pool_table", "device vs host: samples in another voxel")["value"] == "0"
    assert float(value(rows, "pool_table", "table size")["value"]) > 0
    assert value(rows, "bev_pool", "csr vs naive max rel. difference")["status"] == "pass"
    assert value(rows, "evaluator", "metrics in [0, 1], second run identical")["status"] == "pass"
    assert value(rows, "ddp", "rank > 0 processes seen")["value"] == "1"
    assert value(rows, "ddp", "files rank > 0 wrote under runs/ or cache/")["value"] == "0"
    assert value(rows, "ddp", "attempts / records / steps")["value"] == "[1] / 1 / [2]"
    assert_one_ddp_record_from_rank_zero(ddp_work / "runs")


def assert_one_ddp_record_from_rank_zero(runs: Path) -> None:
    """The 2-rank run's folder: one training with one attempt, its record (2 steps, the DDP trainer, the global
    batch split over 2 processes), its raw outputs and one eval record, and one prepare record."""
    (job,) = runs.glob("train/*")
    (attempts,) = [json.loads(p.read_text()) for p in runs.rglob(ATTEMPTS_FILE)]
    assert len(attempts) == 1
    record = json.loads((job / RECORD_FILE).read_text())
    assert (record["kind"], record["steps"]) == ("train", 2)
    trainer = record["config"]["trainer"]
    assert (trainer["strategy"], trainer["devices"], trainer["accelerator"]) == ("ddp", 2, "cpu")
    global_batch = record["config"]["data"]["global_batch_size"]
    assert record["extra"]["batch"] == {"global": global_batch, "per_process": global_batch // 2, "processes": 2}
    assert (job / RAW_DIR).is_dir() and len(list(job.glob(f"eval/*/{RECORD_FILE}"))) == 1
    assert len(list(runs.glob(f"prepare/*/{RECORD_FILE}"))) == 1
