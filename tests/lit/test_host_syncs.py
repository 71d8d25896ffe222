"""HostSyncCounter counts each kind of host sync once where it is called, and leaves torch as it found it."""

from __future__ import annotations

import torch

from topomask.lit.host_syncs import HostSyncCounter


def test_each_host_transfer_and_data_dependent_op_is_counted() -> None:
    x = torch.arange(6.0)
    with HostSyncCounter() as syncs:
        x.cpu()
        x.numpy()
        x.tolist()
        x[0].item()
        bool(x[1] > 0)
        x.to("cpu")
        x.to(x.device)  # the device the code runs on: an upload on a GPU, not counted
        torch.tensor([1, 2], device=x.device)
        torch.tensor([1, 2])  # no device: a host tensor, not a copy
        x.nonzero()
        x[x > 2]
        x.masked_select(x > 3)
        x + 1  # nothing the host waits for
    assert syncs.calls == {"Tensor.cpu": 1, "Tensor.numpy": 1, "Tensor.tolist": 1, "Tensor.item": 1,
                           "Tensor.__bool__": 1, "Tensor.to": 1, "torch.tensor(..., device=)": 1}
    assert syncs.ops["nonzero"] == 1 and syncs.ops["index (boolean mask)"] == 1 and syncs.ops["masked_select"] == 1
    assert syncs.ops["_local_scalar_dense"] == 2  # item() and bool()
    assert syncs.total_calls == 7 and "host-transfer calls: 7" in syncs.summary()


def test_the_patched_methods_are_restored_and_count_nothing_afterwards() -> None:
    before = {name: getattr(torch.Tensor, name) for name in ("cpu", "item", "__bool__", "to")}
    factory = torch.tensor
    with HostSyncCounter() as syncs:
        torch.zeros(2).cpu()
    assert {name: getattr(torch.Tensor, name) for name in before} == before and torch.tensor is factory
    torch.zeros(2).cpu().sum().item()
    assert syncs.total_calls == 1 and syncs.total_ops == 0


def _step_syncs(batch_size: int) -> HostSyncCounter:
    """The host syncs of one tiny-preset training step (forward, losses, backward) at ``batch_size``, with the rig
    digests the loader's collate gives every batch."""
    from tests.lit.builders import random_batch, tiny_config
    from topomask.lit.factory import module_from_config
    from topomask.model.bev import rig_digest

    torch.manual_seed(0)
    module = module_from_config(tiny_config())
    batch = random_batch(batch_size, use_lidar=False)
    batch["rigs"] = [rig_digest(k, e) for k, e in zip(batch["intrinsics"], batch["cam_to_ego"])]
    with HostSyncCounter() as syncs:
        _, losses = module.compute_losses(batch)
        losses["loss"].backward()
    return syncs


def test_a_training_steps_host_syncs_do_not_grow_with_the_batch() -> None:
    """The Hungarian costs leave the device and the indices come back once per matching, not per image, and the
    pooling tables are looked up by the loader's rig digests: a step at batch 3 makes as many host transfers as one
    at batch 1 (before: one ``.numpy()`` per image per matching, and a ``.to("cpu")`` + ``.numpy()`` pair per
    calibration tensor of each sample)."""
    _step_syncs(1)  # the first step of a process also makes the deformable attention's level-size constants
    one, three = _step_syncs(1), _step_syncs(3)
    assert one.total_calls > 0
    assert three.calls == one.calls and three.ops == one.ops, (one.summary(), three.summary())
