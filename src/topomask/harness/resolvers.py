"""OmegaConf resolvers used by ``conf/`` and the project folders the harness composes from.

``${topomask_root:}`` is the folder holding ``conf/`` and ``sweeps/`` (:data:`CONFIG_ROOT`): the project folder of a
source checkout or an editable install, where they sit at the top level, and the package's ``_configs/`` in an
installed wheel, which ships copies of both (the build hook in ``setup.py``).
``${topomask_cwd:}`` is the folder the command was started in (runs, caches and reports go there).
``${topomask_dirname:<override_dirname>}`` turns Hydra's override-derived job name into a folder
name: ``default`` when a job has no overrides, a hash tail when the name would be too long.
``${topomask_slurm_mem_gb:<ranks>,<workers>,<memory model>}`` sizes a SLURM node's memory (:func:`slurm_mem_gb`);
``${topomask_add:<a>,<b>}`` is ``a + b`` (the CPUs of a task: its workers and two).
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Final

from omegaconf import OmegaConf

PROJECT_ROOT: Final[Path] = Path(__file__).resolve().parents[3]
"""The source checkout the package runs from (``src/topomask/harness`` three levels up); in an installed wheel,
whatever folder lies there (``lib/pythonX.Y``), which holds no configs."""
PRIMARY_CONFIG: Final[str] = "run"


def config_root(project_root: Path = PROJECT_ROOT) -> Path:
    """The folder whose ``conf/`` and ``sweeps/`` the harness composes from: ``project_root`` when it holds
    ``conf/run.yaml`` and ``sweeps/`` (a checkout, an editable install), else the installed package's ``_configs/``.

    Raises:
        FileNotFoundError: neither has them (a wheel built without the ``setup.py`` hook).
    """
    for root in (project_root, Path(__file__).resolve().parents[1] / "_configs"):
        if (root / "conf" / f"{PRIMARY_CONFIG}.yaml").is_file() and (root / "sweeps").is_dir():
            return root
    raise FileNotFoundError(f"topomask: no conf/{PRIMARY_CONFIG}.yaml and sweeps/ beside the package "
                            f"({project_root}) or inside it ({Path(__file__).resolve().parents[1] / '_configs'}): "
                            f"install from the project folder (pip install .), whose build copies them in")


CONFIG_ROOT: Final[Path] = config_root()
CONF_DIR: Final[Path] = CONFIG_ROOT / "conf"
SWEEPS_DIR: Final[Path] = CONFIG_ROOT / "sweeps"


MAX_DIRNAME: Final[int] = 120


def _dirname(override_dirname: str = "") -> str:
    """Folder name of a job: its overrides, ``default`` without any, hashed-tail when too long."""
    if not override_dirname:
        return "default"
    name = override_dirname.replace("/", "_")
    if len(name) <= MAX_DIRNAME:
        return name
    tail = hashlib.sha256(name.encode()).hexdigest()[:12]
    return f"{name[: MAX_DIRNAME - 13]}-{tail}"


SOURCES_WITH_TRAFFIC_ELEMENTS: Final[frozenset[str]] = frozenset({"openlane_v2"})
"""``data.source`` values whose GT ships traffic elements by itself (OpenLane-V2 Subset A). Argoverse 2 logs have
none; the synthetic world places them only when asked (``te=on``)."""


def ships_traffic_elements(source: str) -> bool:
    """Whether data of ``source`` carries traffic-element GT without being asked: ``te=auto``'s switch."""
    return source in SOURCES_WITH_TRAFFIC_ELEMENTS


def slurm_mem_gb(ranks: int | str, workers: int | str, model: Mapping[str, float]) -> int:
    """``mem_gb`` of a SLURM node running ``ranks`` training processes with ``workers`` DataLoader workers each:
    ``margin x (ranks x (rank + workers x worker + collection + cuda_context) + eval)`` GiB, rounded up, from the
    per-rank host-memory model ``model`` (``conf/launcher/submitit_slurm.yaml``'s ``slurm_memory``, measured by
    ``benchmarks/rank_memory.py``; docs/cluster.md, "Memory and CPUs per node")."""
    try:
        ranks, workers = int(ranks), int(workers)
    except (TypeError, ValueError) as err:
        raise ValueError(f"launcher=submitit_slurm sizes a node from trainer.devices and data.num_workers as numbers, "
                         f"got trainer.devices={ranks!r}, data.num_workers={workers!r}") from err
    per_rank = model["rank_gib"] + workers * model["worker_gib"] + model["collection_gib"] + model["cuda_context_gib"]
    return math.ceil(model["margin"] * (ranks * per_rank + model["eval_gib"]))


def register_resolvers() -> None:
    """Register the ``topomask_*`` resolvers (idempotent)."""
    resolvers = {
        "topomask_root": lambda: str(CONFIG_ROOT),
        "topomask_cwd": lambda: os.getcwd(),
        "topomask_dirname": _dirname,
        "topomask_ships_traffic_elements": ships_traffic_elements,
        "topomask_slurm_mem_gb": slurm_mem_gb,
        "topomask_add": lambda a, b: int(a) + int(b),
    }
    for name, fn in resolvers.items():
        if not OmegaConf.has_resolver(name):
            OmegaConf.register_new_resolver(name, fn)
