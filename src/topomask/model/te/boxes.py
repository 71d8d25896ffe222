"""DAB-DETR's inverse sigmoid, which the TE detector refines its normalised anchor boxes through.

Boxes are normalised ``(cx, cy, w, h)`` of the front image (``[0, 1]``, x right, y down; see
:mod:`topomask.model.te.image` for the pixel frames); corner conversions use ``torchvision.ops.box_convert``.
"""

from __future__ import annotations

import torch
from torch import Tensor


def inverse_sigmoid(x: Tensor, eps: float = 1e-5) -> Tensor:
    """``log(x / (1 - x))`` with ``x`` clamped to ``[eps, 1 - eps]`` (DAB-DETR's ``inverse_sigmoid``, eps 1e-5)."""
    x = x.clamp(0.0, 1.0)
    return torch.log(x.clamp(min=eps) / (1 - x).clamp(min=eps))
