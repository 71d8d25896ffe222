"""SavedTensorMeter: the bytes autograd keeps for backward, each storage once, parameters left out, by region."""

from __future__ import annotations

import torch
from torch import nn

from topomask.lit.saved_tensors import OTHER, SavedTensorMeter


def test_saved_storages_are_counted_once_by_innermost_region_and_dtype() -> None:
    torch.manual_seed(0)
    first, second = nn.Linear(10, 20), nn.Linear(20, 5)
    net = nn.Sequential(first, nn.ReLU(), second)
    x = torch.rand(4, 10)
    with SavedTensorMeter({"net": net, "first": first, "second": second}) as meter:
        out = net(x)  # first saves x; ReLU saves its output; second saves that same output (one storage)
        loss = (out * out).sum()  # outside the regions: `other` holds the product's saved `out`
    loss.backward()
    assert meter.by_region == {"first": 4 * 10 * 4, "net": 4 * 20 * 4, OTHER: 4 * 5 * 4}
    assert meter.by_dtype == {"float32": meter.total} and meter.total == 4 * (40 + 80 + 20)
    assert first.weight.grad is not None  # the hooks left the graph intact
    with torch.autocast("cpu", dtype=torch.bfloat16), SavedTensorMeter({"first": first}) as bf16:
        first(x)  # the weight's gradient needs the input: autocast's bf16 copy of it
        first(x.clone().requires_grad_())  # the input's gradient needs the weight too: its bf16 copy (a new storage)
    assert bf16.by_dtype == {"bfloat16": 2 * (4 * 10 * 2) + 20 * 10 * 2}
