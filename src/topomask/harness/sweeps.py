"""Expansion of a sweep (a ``sweeps/<table>.yaml`` file plus command-line overrides) into cells.

A cell is one job of the sweep: its override list, its composed config and its config-group
choices. The expansion follows Hydra's basic sweeper exactly (``hydra.sweeper.params`` first, then
the command line, a later value of the same key replacing an earlier one, cartesian product), so
``report`` and ``report --status`` see the same jobs ``run`` launches.

Composing is the slow part (about half a second a cell on a laptop CPU, Hydra reading and merging every YAML file
of the defaults list), and one process often composes the same cells twice (``findings --restore`` and the report
after it, a report listing a table's cells then rendering it). So, where :func:`composer` initialises Hydra on
``conf/`` itself, :func:`compose_cell` keeps each composed config per override list, as long as no file under
``conf/`` changed (name, size, modification time), and hands every caller a deep copy of its own.
"""

from __future__ import annotations

import copy
import os
from collections import OrderedDict
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from typing import Any, Final

from hydra import compose, initialize_config_dir
from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.global_hydra import GlobalHydra
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import DictConfig, OmegaConf, open_dict

from topomask.harness.resolvers import CONF_DIR, PRIMARY_CONFIG, SWEEPS_DIR, register_resolvers
from topomask.harness.validate import ConfigError, check_renamed_overrides, group_options


@dataclass(frozen=True)
class Cell:
    """One job of a sweep."""

    overrides: tuple[str, ...]
    cfg: DictConfig
    choices: dict[str, str | None]


def sweep_file(name: str) -> DictConfig:
    """The raw (uncomposed) sweep file ``sweeps/<name>.yaml``."""
    path = SWEEPS_DIR / f"{name}.yaml"
    if not path.is_file():
        raise ConfigError(f"sweeps={name!r} is not a valid choice; valid choices: {', '.join(group_options('sweeps'))}")
    return OmegaConf.load(path)


def sweeper_params(sweep: DictConfig) -> dict[str, str]:
    """``hydra.sweeper.params`` of a sweep file as ``{key: sweep string}``."""
    params = OmegaConf.select(sweep, "hydra.sweeper.params", default=None) or {}
    return {str(k): str(v) for k, v in params.items()}


def expand(params: Mapping[str, str], overrides: Sequence[str]) -> list[list[str]]:
    """Override lists of every job, as Hydra's BasicSweeper builds them (a renamed option refused, naming the new one:
    :func:`topomask.harness.validate.check_renamed`)."""
    arguments = [f"{k}={v}" for k, v in params.items()] + list(overrides)
    parsed = OverridesParser.create().parse_overrides(arguments)
    check_renamed_overrides(parsed)
    return BasicSweeper.split_arguments(parsed, None)[0]


MEMO_SIZE: Final[int] = 1024
"""Composed cells kept per process (the CPU findings set has 110; a config is well under a megabyte)."""
_MEMO: OrderedDict[tuple[Any, ...], tuple[DictConfig, dict[str, Any]]] = OrderedDict()
_MEMO_ON: ContextVar[bool] = ContextVar("topomask_compose_memo", default=False)


def _conf_state() -> tuple[tuple[str, int, int], ...]:
    """Every file under ``conf/`` with its size and modification time: a composed config is reused only while
    this is unchanged."""
    state = []
    for root, dirs, files in os.walk(CONF_DIR):
        dirs.sort()
        for name in sorted(files):
            info = os.stat(os.path.join(root, name))
            state.append((os.path.join(root, name), info.st_size, info.st_mtime_ns))
    return tuple(state)


@contextmanager
def composer() -> Iterator[None]:
    """Make ``hydra.compose`` usable: reuse a running Hydra app, else initialise on ``conf/`` (and let
    :func:`compose_cell` reuse configs it composed before: module docstring)."""
    register_resolvers()
    if GlobalHydra.instance().is_initialized():
        yield
        return
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        token = _MEMO_ON.set(True)
        try:
            yield
        finally:
            _MEMO_ON.reset(token)


def _compose(overrides: Sequence[str]) -> tuple[DictConfig, dict[str, Any]]:
    cfg = compose(config_name=PRIMARY_CONFIG, overrides=list(overrides), return_hydra_config=True)
    choices: dict[str, Any] = OmegaConf.to_container(cfg.hydra.runtime.choices)  # type: ignore[assignment]
    with open_dict(cfg):
        del cfg["hydra"]
    return cfg, choices


def compose_cell(overrides: Sequence[str]) -> Cell:
    """Compose the job config for ``overrides`` (call inside :func:`composer`); the caller owns the returned
    config (a deep copy where it was composed before)."""
    if not _MEMO_ON.get() or not GlobalHydra.instance().is_initialized():
        cfg, choices = _compose(overrides)
        return Cell(tuple(overrides), cfg, choices)
    key = (tuple(overrides), _conf_state())
    if key not in _MEMO:
        _MEMO[key] = _compose(overrides)
        while len(_MEMO) > MEMO_SIZE:
            _MEMO.popitem(last=False)
    _MEMO.move_to_end(key)
    cfg, choices = copy.deepcopy(_MEMO[key])
    return Cell(tuple(overrides), cfg, choices)


def sweep_cells(name: str | None, overrides: Sequence[str] = ()) -> list[Cell]:
    """Every cell of sweep ``name`` (None: a plain command-line sweep) with extra ``overrides``."""
    params = sweeper_params(sweep_file(name)) if name else {}
    base = [f"sweeps={name}"] if name else []
    with composer():
        return [compose_cell(base + job) for job in expand(params, overrides)]


def varying_overrides(jobs: Sequence[Sequence[str]]) -> list[str]:
    """Short names of jobs: only the overrides that differ between them (``default`` if none)."""
    common = set(jobs[0]).intersection(*map(set, jobs[1:])) if len(jobs) > 1 else set()
    return [" ".join(o for o in job if o not in common) or "default" for job in jobs]
