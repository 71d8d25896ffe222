"""What a training step keeps for its backward pass, by module: the activation part of a GPU memory model, measured
on CPU.

Autograd keeps, from the forward pass to the backward pass, every tensor an operation saves for its gradient. On a
GPU these saved tensors are most of a step's peak memory, beside the weights, their gradients and the optimiser
state. :class:`SavedTensorMeter` records them through ``torch.autograd.graph.saved_tensors_hooks`` while a forward
pass runs, each storage once (views of one storage share it), leaving out the parameters themselves (the weights
count once, in the weight budget), and attributes each to the innermost region (a named module) running when it was
saved; what no region covers (the losses, glue between modules) is ``"other"``.

Under ``torch.autocast`` the saved copies carry autocast's dtypes (bf16 inputs of convolutions and matrix products,
fp32 where autocast keeps fp32), so a forward under CPU autocast gives the dtypes of a bf16-mixed step; CPU and CUDA
autocast share their lower-precision list (convolutions, linear layers, matrix products) and differ in details of
their fp32 lists.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from typing import Any

import torch
from torch import Tensor, nn

OTHER = "other"


class SavedTensorMeter:
    """Context manager: bytes of the tensors autograd saves inside it, ``by_region`` and ``by_dtype``.

    Args:
        regions: ``{name: module}``; a tensor saved while a module's ``forward`` runs counts for the innermost such
            module (nested regions: the inner one). The modules' parameters are left out.
    """

    def __init__(self, regions: Mapping[str, nn.Module]) -> None:
        self.regions = dict(regions)
        self.by_region: Counter = Counter()
        self.by_dtype: Counter = Counter()
        self._stack: list[str] = []
        self._seen: set[int] = set()
        self._params: set[int] = set()
        self._handles: list[Any] = []
        self._hooks: Any = None

    @property
    def total(self) -> int:
        return sum(self.by_region.values())

    def _pack(self, tensor: Tensor) -> Tensor:
        storage = tensor.untyped_storage()
        key = storage.data_ptr()
        if key not in self._seen and key not in self._params and storage.nbytes() > 0:
            self._seen.add(key)
            region = self._stack[-1] if self._stack else OTHER
            self.by_region[region] += storage.nbytes()
            self.by_dtype[str(tensor.dtype).removeprefix("torch.")] += storage.nbytes()
        return tensor

    def _enter(self, name: str) -> None:
        self._stack.append(name)

    def _leave(self) -> None:  # returns None: a forward hook's return value would replace the module's output
        self._stack.pop()

    def __enter__(self) -> SavedTensorMeter:
        for module in self.regions.values():
            self._params.update(p.untyped_storage().data_ptr() for p in module.parameters())
        for name, module in self.regions.items():
            self._handles.append(module.register_forward_pre_hook(lambda *_, n=name: self._enter(n)))
            self._handles.append(module.register_forward_hook(lambda *_: self._leave()))
        self._hooks = torch.autograd.graph.saved_tensors_hooks(self._pack, lambda tensor: tensor)
        self._hooks.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self._hooks.__exit__(*exc)
        for handle in self._handles:
            handle.remove()
        self._handles.clear()
