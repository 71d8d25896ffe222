"""Hydra callbacks: validate every cell before a multirun starts, summarise it at the end.

Validation up front means an invalid cell (say a BDA run without the Bezier head) stops the sweep
before any job trains, with the valid choices in the message. The summary lists each job's state
from the run folders (not from in-process return values, so it also holds for joblib / submitit).
"""

from __future__ import annotations

import logging
import shlex
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from topomask.harness.sweeps import compose_cell, composer, expand, sweep_file, varying_overrides
from topomask.harness.validate import validate

log = logging.getLogger(__name__)


def _master_cells(config: DictConfig) -> list[Any]:
    params = OmegaConf.select(config, "hydra.sweeper.params", default=None) or {}
    overrides = list(OmegaConf.select(config, "hydra.overrides.task", default=[]) or [])
    with composer():
        return [compose_cell(job) for job in expand({str(k): str(v) for k, v in params.items()}, overrides)]


class SweepSummary(Callback):
    """Validate all cells on multirun start; print done / failed / missing per cell at the end."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        cells = _master_cells(config)
        for cell in cells:
            try:
                validate(cell.cfg, cell.choices)
            except ValueError as err:
                raise ValueError(f"sweep cell {' '.join(cell.overrides)}: {err}") from err
        log.info("validated %d sweep cells", len(cells))

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        from topomask.harness.status import cell_status

        rows = [(cell, cell_status(cell)) for cell in _master_cells(config)]
        names = varying_overrides([cell.overrides for cell, _ in rows])
        width = max((len(name) for name in names), default=10)
        lines = [
            f"  {name:<{width}}  {status.state.value:<8} {status.detail.splitlines()[0] if status.detail else ''}"
            for name, (_, status) in zip(names, rows)
        ]
        counts: dict[str, int] = {}
        for _, status in rows:
            counts[status.state.value] = counts.get(status.state.value, 0) + 1
        print("[topomask] sweep summary: " + ", ".join(f"{n} {k}" for k, n in sorted(counts.items())))
        print("\n".join(lines))
        line = report_line(list(OmegaConf.select(config, "hydra.overrides.task", default=[]) or []))
        if line:
            print(line)


def report_line(overrides: list[str]) -> str | None:
    """The sweep's last line: the ``python -m topomask.report`` command that makes its table, with the sweep's
    command-line ``overrides`` (the run's, minus ``-m`` and Hydra's own ``hydra.*`` keys, which the report does not
    compose) so that it finds exactly the sweep's cells, and the files it writes. None for a plain ``-m`` sweep,
    which names no table (``sweeps=<table>``), or a sweep file without a ``report:`` block."""
    tables = [o.split("=", 1)[1] for o in overrides if o.startswith("sweeps=")]
    if len(tables) != 1 or "report" not in sweep_file(tables[0]):
        return None
    kept = [o for o in overrides if not o.lstrip("+~").startswith("hydra.")]
    command = shlex.join(["python", "-m", "topomask.report", *kept])
    return f"[topomask] table: {command}   (writes reports/{tables[0]}.{{csv,tex,md,png}})"
