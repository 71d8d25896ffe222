"""Suite-wide settings. Under pytest-xdist (``-n``, the default in pyproject's ``addopts``) each worker gets its
share of the cores as torch / OpenMP threads, inherited by the trainings the tests start as subprocesses, and the
``slow`` tests are scheduled first.

Two workers that each ran two OpenMP threads on this project's 2-core machines would oversubscribe the cores,
and an oversubscribed OpenMP barrier makes a training step several times slower (docs/model.md, "Where a
training step goes").
"""

from __future__ import annotations

import os

import torch


def _threads_per_worker() -> int | None:
    """Cores // workers under xdist (at least 1); None outside xdist (torch's own default)."""
    workers = os.environ.get("PYTEST_XDIST_WORKER_COUNT")
    if not workers:
        return None
    return max(1, (os.cpu_count() or 1) // int(workers))


_THREADS = _threads_per_worker()
if _THREADS is not None:
    os.environ["OMP_NUM_THREADS"] = os.environ["MKL_NUM_THREADS"] = str(_THREADS)
    torch.set_num_threads(_THREADS)


def pytest_collection_modifyitems(config, items: list) -> None:
    """Schedule the ``training`` tests first, then the other ``slow`` ones, then the rest (a stable sort: the order
    within each group is the collection order).

    xdist's ``worksteal`` hands each worker a contiguous share of this list and lets an idle worker take half of
    another's pending tail, so the long tests that start first overlap with the short ones, and what is left at the
    end to balance is short. Collected last, a multi-minute training started when the other worker had nothing left
    to steal, and the run waited for it alone.

    The ``paper_scale`` tests (about 17 GiB resident each, on a machine without swap) run only where the ``-m``
    expression names them (``pytest -m paper_scale -n 0``, a phase of its own in ``.ci/run``); any other run
    deselects them, as pytest reports.
    """
    if "paper_scale" not in (config.option.markexpr or ""):
        kept = [item for item in items if item.get_closest_marker("paper_scale") is None]
        if len(kept) < len(items):
            config.hook.pytest_deselected(items=[item for item in items if item not in kept])
            items[:] = kept
    items.sort(key=lambda item: (item.get_closest_marker("training") is None, item.get_closest_marker("slow") is None))
