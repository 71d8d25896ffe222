"""Count the operations that would make a GPU training step wait for the device, on any device (CPU included).

On a GPU, the host blocks wherever it needs a value the device computes: a copy to the host (``.cpu()``,
``.numpy()``, ``.tolist()``, ``.item()``), a Python ``bool`` of a tensor (``if mask.any():``), and every op whose
output size depends on the data (``nonzero``, boolean-mask indexing, ``masked_select``), which must read the mask
before allocating. A host tensor built with ``torch.tensor(data, device=...)`` is a blocking pageable copy the other
way. On the CPU none of these waits, so a step's count of them has to be taken where they are called, not timed.
:class:`HostSyncCounter` counts them two ways, as issue trackers of GPU training code do:

* ``calls``: the Python-level calls, by wrapping the ``torch.Tensor`` methods ``cpu``, ``numpy``, ``item``,
  ``tolist``, ``__bool__`` and ``to`` (counted when it names the CPU by name) and ``torch.tensor`` /
  ``torch.as_tensor`` given a ``device``;
* ``ops``: the ATen operators that need a device value on the host, seen by a ``TorchDispatchMode``
  (``aten._local_scalar_dense``, which ``.item()`` and ``bool()`` lower to, ``nonzero``, ``masked_select``,
  and ``index`` / ``index_put_`` with a boolean index).

The two overlap (an ``.item()`` is one call and one ``_local_scalar_dense``); each is a budget of its own.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from typing import Any

import torch
from torch.utils._python_dispatch import TorchDispatchMode

WRAPPED_METHODS = ("cpu", "numpy", "item", "tolist", "__bool__", "to")
"""``torch.Tensor`` methods counted under ``calls`` (``to`` only with ``"cpu"`` as its device)."""
WRAPPED_FACTORIES = ("tensor", "as_tensor")
"""``torch`` factories counted under ``calls`` when given a ``device``."""
_SYNC_OPS = {"_local_scalar_dense", "nonzero", "masked_select"}
_BOOL_INDEX_OPS = {"index", "index_put", "index_put_"}


def _to_cpu(args: tuple, kwargs: dict) -> bool:
    """Whether ``Tensor.to(*args, **kwargs)`` names the CPU by name (``"cpu"``, ``"cpu:0"``). A ``torch.device``
    argument (``x.to(other.device)``) is the device the code runs on, the CPU here but the GPU there, so it is not
    counted: on the CPU the two cannot be told apart otherwise."""
    device = kwargs.get("device")
    candidates = [device] if device is not None else list(args)
    return any(isinstance(c, str) and torch.device(c).type == "cpu" for c in candidates)


def _given_device(args: tuple, kwargs: dict) -> bool:
    """Whether a ``torch.tensor`` / ``torch.as_tensor`` call names a device (a copy from host data to it)."""
    return kwargs.get("device") is not None


class _SyncOps(TorchDispatchMode):
    def __init__(self, counts: Counter) -> None:
        super().__init__()
        self.counts = counts

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):  # type: ignore[no-untyped-def]
        name = func.overloadpacket.__name__
        if name in _SYNC_OPS:
            self.counts[name] += 1
        elif name in _BOOL_INDEX_OPS:
            indices = args[1] if len(args) > 1 else ()
            if any(isinstance(i, torch.Tensor) and i.dtype == torch.bool for i in indices or ()):
                self.counts[f"{name} (boolean mask)"] += 1
        return func(*args, **(kwargs or {}))


class HostSyncCounter:
    """Context manager: ``calls`` and ``ops`` (both :class:`collections.Counter`, by name) of the host syncs inside.

    Example::

        with HostSyncCounter() as syncs:
            loss = module.compute_losses(batch)[1]["loss"]
            loss.backward()
        syncs.total_calls, syncs.ops["nonzero"]

    Not re-entrant, and not thread-safe (it patches ``torch.Tensor`` methods for the duration).
    """

    def __init__(self) -> None:
        self.calls: Counter = Counter()
        self.ops: Counter = Counter()
        self._saved: dict[tuple[Any, str], Callable] = {}
        self._mode: _SyncOps | None = None

    @property
    def total_calls(self) -> int:
        return sum(self.calls.values())

    @property
    def total_ops(self) -> int:
        return sum(self.ops.values())

    def _patch(self, owner: Any, name: str, label: str, counts_call: Callable[[tuple, dict], bool]) -> None:
        """Replace ``owner.name`` by a wrapper that counts ``label`` under ``calls`` where ``counts_call(args,
        kwargs)`` holds; the original is put back on exit."""
        original = getattr(owner, name)
        counts = self.calls

        def counted(*args: Any, **kwargs: Any) -> Any:
            if counts_call(args, kwargs):
                counts[label] += 1
            return original(*args, **kwargs)

        self._saved[(owner, name)] = original
        setattr(owner, name, counted)

    def __enter__(self) -> HostSyncCounter:
        for name in WRAPPED_METHODS:  # args[0] is the tensor itself
            when = (lambda args, kwargs: _to_cpu(args[1:], kwargs)) if name == "to" else (lambda args, kwargs: True)
            self._patch(torch.Tensor, name, f"Tensor.{name}", when)
        for name in WRAPPED_FACTORIES:
            self._patch(torch, name, f"torch.{name}(..., device=)", _given_device)
        self._mode = _SyncOps(self.ops)
        self._mode.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        assert self._mode is not None
        self._mode.__exit__(*exc)
        for (owner, name), original in self._saved.items():
            setattr(owner, name, original)
        self._saved.clear()

    def summary(self) -> str:
        """One line per counted name, calls then ops, with the totals."""
        lines = [f"host-transfer calls: {self.total_calls}"]
        lines += [f"  {name}: {n}" for name, n in sorted(self.calls.items())]
        lines.append(f"sync ops at dispatch: {self.total_ops}")
        lines += [f"  {name}: {n}" for name, n in sorted(self.ops.items())]
        return "\n".join(lines)
