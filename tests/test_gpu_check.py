"""``benchmarks/gpu_check.py``: its failure paths (a killed run, a missing device, a section timeout, bad arguments)
and the rank-write audit its DDP smoke relies on. What its CPU fallback (``--device cpu --tiny``) must show is
:func:`tests.gpu_check_table.assert_cpu_table`, asserted on the table of the suite's one full run of it,
``tests/test_device_kit.py``'s rehearsal from the device kit, so the one-shot script cannot rot while no GPU is lent.

That run's ``ddp`` section is also the suite's one real DDP run: ``python -m topomask.run trainer=ddp
trainer.accelerator=cpu trainer.devices=2`` on topomask's own stack (tiny synthetic world, gloo, 2 steps) trains in
two processes and leaves one record, written by rank 0, that states the global batch; rank 1 writes nothing under
the run's runs folder or data cache. The section's folder is kept (``--ddp-work``) so that the test reads the
record itself."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.gpu_check_table import value
from topomask.harness.tasks import global_rank

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "benchmarks" / "gpu_check.py"


def run_check(*args: str, timeout: float = 900) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.slow
def test_a_check_killed_half_way_keeps_its_finished_sections_in_out(tmp_path: Path) -> None:
    """A device call that runs out of time kills the check mid-section: ``--out`` already holds every finished
    section's rows (written after each one), and the run was started from an empty folder."""
    out = tmp_path / "table.csv"
    proc = subprocess.Popen([sys.executable, str(SCRIPT), "--device", "cpu", "--tiny", "--sections", "cuda,train_ma",
                             "--out", str(out)], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    deadline = time.monotonic() + 300
    try:
        while not out.exists():
            assert proc.poll() is None, proc.communicate()[0][-3000:]
            assert time.monotonic() < deadline, "no --out after 300 s"
            time.sleep(0.1)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the check and its train_ma child, mid-section
        printed = proc.communicate()[0]
    rows = list(csv.DictReader(out.open()))
    assert rows and {r["section"] for r in rows} == {"cuda"}, rows
    assert "section wall time" in printed  # the section's rows were printed as it ended


def test_missing_device_fails_the_run(tmp_path: Path) -> None:
    """``--device cuda`` on a machine without CUDA: the cuda section fails, so does the run; CSV written."""
    if __import__("torch").cuda.is_available():
        pytest.skip("this machine has CUDA")
    out = tmp_path / "table.csv"
    proc = run_check("--device", "cuda", "--sections", "cuda", "--out", str(out), timeout=120)
    assert proc.returncode == 1 and "gpu_check: 1 failed" in proc.stdout
    rows = list(csv.DictReader(out.open()))
    assert list(rows[0]) == ["section", "metric", "value", "unit", "reference", "status", "note"]
    assert value(rows, "cuda", "cuda available")["status"] == "fail"


def test_section_past_its_timeout_is_killed_and_fails(tmp_path: Path) -> None:
    out = tmp_path / "table.json"
    proc = run_check("--device", "cpu", "--tiny", "--sections", "evaluator", "--timeout", "0.5", "--out", str(out),
                     timeout=120)
    assert proc.returncode == 1
    (only,) = json.loads(out.read_text())
    assert (only["section"], only["value"], only["status"]) == ("evaluator", "timeout", "fail")


def test_bad_arguments_fail_fast_naming_the_option() -> None:
    proc = run_check("--sections", "cuda,gpu", timeout=60)
    assert proc.returncode == 2 and "--sections" in proc.stderr and "gpu" in proc.stderr
    proc = run_check("--out", "table.txt", timeout=60)
    assert proc.returncode == 2 and "--out" in proc.stderr and ".csv or .json" in proc.stderr


def test_rank_audit_logs_what_a_rank_above_zero_writes(tmp_path: Path) -> None:
    """The DDP smoke's evidence: a rank-1 process's writes (plain, atomic rename, mkdir) under the watched root
    are logged, reads and writes elsewhere are not; a rank-0 process logs nothing."""
    root, log = tmp_path / "runs", tmp_path / "audit"
    root.mkdir()
    log.mkdir()
    (root / "old.txt").write_text("x")
    code = ("import os, pathlib; r = pathlib.Path(os.environ['GPU_CHECK_AUDIT_ROOT']); (r / 'old.txt').read_text();"
            "(r / 'new.txt').write_text('y'); (r / 'tmp').write_text('z'); os.replace(r / 'tmp', r / 'final');"
            "(r / 'dir').mkdir(exist_ok=True);"
            "open(os.path.join(os.environ['GPU_CHECK_AUDIT_LOG'], '..', 'outside'), 'w')")
    for rank_env in ({"LOCAL_RANK": "1", "NODE_RANK": "0"}, {"RANK": "0"}):
        env = {k: v for k, v in os.environ.items() if k not in ("RANK", "LOCAL_RANK", "NODE_RANK")}
        env.update(rank_env, GPU_CHECK_AUDIT_ROOT=str(root), GPU_CHECK_AUDIT_LOG=str(log),
                   PYTHONPATH=str(REPO / "benchmarks" / "rank_audit"))
        subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=60)
    (audit,) = log.glob("rank*.txt")
    assert audit.name.startswith("rank1-")
    lines = audit.read_text().splitlines()
    real = root.resolve()
    assert lines[0] == "started"
    assert f"open {real / 'new.txt'}" in lines and f"os.rename {real / 'final'}" in lines
    assert f"os.mkdir {real / 'dir'}" in lines
    assert not any("old.txt" in line or "outside" in line for line in lines)


@pytest.mark.parametrize(("env", "rank"), [({"LOCAL_RANK": "1", "NODE_RANK": "0", "WORLD_SIZE": "2"}, 1),
                                           ({"LOCAL_RANK": "0", "NODE_RANK": "0", "WORLD_SIZE": "2"}, 0),
                                           ({"LOCAL_RANK": "0", "NODE_RANK": "1", "WORLD_SIZE": "4"}, 4)])
def test_global_rank_under_lightnings_own_launcher(monkeypatch: pytest.MonkeyPatch, env: dict, rank: int) -> None:
    """``trainer.devices=2`` without SLURM: Lightning re-runs the command for rank 1 with ``LOCAL_RANK=1`` and no
    ``RANK``; that process must not count as rank 0 (it appended a second attempt and rewrote job.json)."""
    for key in ("RANK", "SLURM_PROCID", "SLURM_NTASKS", "LOCAL_RANK", "NODE_RANK", "WORLD_SIZE"):
        monkeypatch.delenv(key, raising=False)
    for key, val in env.items():
        monkeypatch.setenv(key, val)
    assert (global_rank() == 0) == (rank == 0)
    assert global_rank() == rank
