"""The launcher's host-memory model is not optimistic: a paper-preset rank measured on CPU
(``benchmarks/rank_memory.py``: the paper model with TE on the host, real AV2 image sizes, 2 workers) stays within
``rank_gib + workers x worker_gib`` of ``conf/launcher/submitit_slurm.yaml``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

REPO = Path(__file__).resolve().parents[2]
WORKERS = 2


@pytest.mark.slow
def test_a_paper_rank_fits_the_launchers_memory_model(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, str(REPO / "benchmarks" / "rank_memory.py"), "--work", str(tmp_path),
                           "--workers", str(WORKERS), "--batches", "6", "--frames-per-segment", "2"],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    line = next(x for x in proc.stdout.splitlines() if x.startswith("RANK_MEMORY_RESULT "))
    result = json.loads(line.split(" ", 1)[1])
    model = OmegaConf.load(REPO / "conf" / "launcher" / "submitit_slurm.yaml").slurm_memory
    measured_gib = result["peak"]["total"] / 2**30
    assert result["te"] and result["peak"]["workers"] == WORKERS
    assert measured_gib <= model.rank_gib + WORKERS * model.worker_gib, result
    assert result["launcher"]["cpus_per_task"] == WORKERS + 2
