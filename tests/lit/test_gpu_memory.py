"""recipe=paper fits one 80 GB GPU at batch 8, by the memory model of ``benchmarks/gpu_memory_model.py``: the tensors
a bf16-mixed step saves for backward (measured on CPU under autocast, extrapolated in image pixels to the paper's
inputs) times 8, plus fp32 weights, gradients and AdamW moments, at most 72 GiB with TE on. Without the frozen stem
+ layer1 and BatchNorm eval mode that ``bev=paper`` now sets (TopoNet's ``frozen_stages=1``, ``norm_eval``) the model
gave 78.3 GiB."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

BENCHMARK = Path(__file__).resolve().parents[2] / "benchmarks" / "gpu_memory_model.py"
BUDGET_GIB = 72.0


@pytest.mark.slow
def test_the_paper_recipe_at_batch_8_is_modelled_within_72_gib() -> None:
    spec = importlib.util.spec_from_file_location("gpu_memory_model", BENCHMARK)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    result = bench.model(te=True, batch=8)
    per_sample = result["per_sample_bytes"]
    assert {"bev.backbone", "pixel_decoder", "te_branch", "topology_head"} <= set(per_sample)
    assert all(value > 0 for value in per_sample.values()), per_sample
    assert result["params"]["parameters"] > 90e6  # the TE branch's second ResNet-50 is in
    assert result["peak_bytes"] / 2**30 <= BUDGET_GIB, {k: round(v / 2**30, 2) for k, v in per_sample.items()}
