"""Hungarian assignment of a batch's cost matrices with two host transfers in all, whatever the batch size.

Mask2Former's ``HungarianMatcher`` (and DETR's, which TopoNet and DAB-DETR reuse) solves each image's
``(Q, L_b)`` cost matrix with ``scipy.optimize.linear_sum_assignment`` on the CPU and returns the indices as CPU
tensors; each later use on the GPU (``labels[tgt]``, ``.to(device)`` per image) is one more blocking copy.
:func:`hungarian` instead copies every cost matrix of the batch to the host at once, solves them, and sends every
index back to the predictions' device at once: one device-to-host and one host-to-device copy per matching.
The assignment itself is unchanged (the same costs, the same solver).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment
from torch import Tensor


def hungarian(costs: Sequence[Tensor], device: torch.device) -> list[tuple[Tensor, Tensor]]:
    """The minimum-cost assignment of each ``(Q, L_b)`` matrix of ``costs`` (any device, one dtype).

    Returns:
        per matrix ``(rows, cols)``: int64 tensors on ``device`` of length ``min(Q, L_b)``, rows ascending
        (``linear_sum_assignment``'s order), views of one tensor sent in a single copy.
    """
    if not costs:
        return []
    host = torch.cat([cost.detach().reshape(-1) for cost in costs]).cpu().numpy()  # the one device -> host copy
    solved, start = [], 0
    for cost in costs:
        size = cost.numel()
        solved.append(linear_sum_assignment(host[start:start + size].reshape(cost.shape)))
        start += size
    flat = torch.from_numpy(np.concatenate([np.concatenate(pair) for pair in solved]).astype(np.int64))
    on_device = flat.to(device)  # the one host -> device copy
    out, start = [], 0
    for rows, _ in solved:
        n = len(rows)
        out.append((on_device[start:start + n], on_device[start + n:start + 2 * n]))
        start += 2 * n
    return out
