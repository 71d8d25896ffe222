"""OmegaConf resolvers used by ``conf/`` and the project folders the harness composes from.

``${topomask_root:}`` is the project folder holding ``conf/`` and ``sweeps/`` (the harness is
used from an editable / source install, as the configs live next to the package, not inside it).
``${topomask_cwd:}`` is the folder the command was started in (runs, caches and reports go there).
``${topomask_dirname:<override_dirname>}`` turns Hydra's override-derived job name into a folder
name: ``default`` when a job has no overrides, a hash tail when the name would be too long.
``${topomask_cpu_precision:}`` is the CPU recipe's training precision for this machine's CPU
(:func:`cpu_precision`).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Final

from omegaconf import OmegaConf

PROJECT_ROOT: Final[Path] = Path(__file__).resolve().parents[3]
CONF_DIR: Final[Path] = PROJECT_ROOT / "conf"
SWEEPS_DIR: Final[Path] = PROJECT_ROOT / "sweeps"
PRIMARY_CONFIG: Final[str] = "run"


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


CPU_BF16_FLAGS: Final[frozenset[str]] = frozenset({"amx_bf16", "avx512_bf16"})
"""``/proc/cpuinfo`` flags of native bf16 matrix units (Intel AMX, AVX512-BF16)."""


def cpu_flags(cpuinfo: Path = Path("/proc/cpuinfo")) -> frozenset[str]:
    """The CPU feature flags of ``cpuinfo`` (its first ``flags`` line); empty where there is none (not Linux)."""
    try:
        text = cpuinfo.read_text()
    except OSError:
        return frozenset()
    for line in text.splitlines():
        if line.startswith("flags"):
            return frozenset(line.split(":", 1)[1].split())
    return frozenset()


def cpu_precision(flags: frozenset[str] | None = None) -> str:
    """``bf16-mixed`` on a CPU with native bf16 matrix units (:data:`CPU_BF16_FLAGS`), else ``32-true``.

    Measured with ``python benchmarks/train_step.py --precision fp32 bf16`` (docs/model.md, "CPU recipe"): with
    AMX a CPU-recipe step is 0.71x as long in bf16 as in fp32; on an AVX2 AMD EPYC without bf16 units the tiny
    BDA step takes 8.0x as long in bf16 (13.85 s vs 1.73 s). Read from ``/proc/cpuinfo`` (no torch import)."""
    flags = cpu_flags() if flags is None else flags
    return "bf16-mixed" if flags & CPU_BF16_FLAGS else "32-true"


SOURCES_WITH_TRAFFIC_ELEMENTS: Final[frozenset[str]] = frozenset({"openlane_v2"})
"""``data.source`` values whose GT ships traffic elements by itself (OpenLane-V2 Subset A). Argoverse 2 logs have
none; the synthetic world places them only when asked (``te=on``)."""


def ships_traffic_elements(source: str) -> bool:
    """Whether data of ``source`` carries traffic-element GT without being asked: ``te=auto``'s switch."""
    return source in SOURCES_WITH_TRAFFIC_ELEMENTS


def register_resolvers() -> None:
    """Register the ``topomask_*`` resolvers (idempotent)."""
    resolvers = {
        "topomask_root": lambda: str(PROJECT_ROOT),
        "topomask_cwd": lambda: os.getcwd(),
        "topomask_dirname": _dirname,
        "topomask_cpu_precision": lambda: cpu_precision(),
        "topomask_ships_traffic_elements": ships_traffic_elements,
    }
    for name, fn in resolvers.items():
        if not OmegaConf.has_resolver(name):
            OmegaConf.register_new_resolver(name, fn)
