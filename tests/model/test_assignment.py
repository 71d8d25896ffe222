"""Hungarian assignment of a batch (:func:`topomask.model.assignment.hungarian`): scipy's optimum per matrix, the
indices on the predictions' device in one tensor (one host-to-device copy per matching), empty matrices handled."""

from __future__ import annotations

import numpy as np
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment

from topomask.lit.host_syncs import HostSyncCounter
from topomask.model.assignment import hungarian


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), shapes=st.lists(st.tuples(st.integers(1, 9), st.integers(0, 9)), min_size=1,
                                                        max_size=5))
def test_each_matrix_gets_scipys_assignment(seed: int, shapes: list[tuple[int, int]]) -> None:
    rng = np.random.default_rng(seed)
    costs = [torch.from_numpy(rng.normal(size=shape).astype(np.float32)) for shape in shapes]
    pairs = hungarian(costs, torch.device("cpu"))
    assert len(pairs) == len(costs)
    for cost, (rows, cols) in zip(costs, pairs):
        expected_rows, expected_cols = linear_sum_assignment(cost.numpy())
        assert rows.dtype == cols.dtype == torch.int64 and len(rows) == min(cost.shape)
        assert rows.tolist() == expected_rows.tolist() and cols.tolist() == expected_cols.tolist()


def test_all_indices_are_views_of_one_copy_and_costs_leave_the_device_once() -> None:
    costs = [torch.rand(6, 3), torch.rand(6, 0), torch.rand(6, 4)]
    with HostSyncCounter() as syncs:
        pairs = hungarian(costs, torch.device("cpu"))
    storages = {t.untyped_storage().data_ptr() for pair in pairs for t in pair}
    assert len(storages) == 1  # one tensor: a single host -> device transfer
    assert syncs.calls.get("Tensor.cpu", 0) == 1 and syncs.calls.get("Tensor.numpy", 0) == 1, syncs.summary()
    assert [len(rows) for rows, _ in pairs] == [3, 0, 4] and hungarian([], torch.device("cpu")) == []
