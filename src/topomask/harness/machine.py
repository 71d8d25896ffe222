"""What a record says about the machine that made it: the CPU kind, the instruction-set class that decides which
fp32 / bf16 kernels oneDNN and the BLAS run, and so the summation order of every convolution and matrix product.

Two runs of one config and seed give bitwise the same metrics on one CPU kind; across kinds the kernels sum in
another order and a chaotic training drifts (docs/measurements/cpu-kinds.md). The kinds, from the most capable:

* ``amx``: Intel AMX tiles (``amx_tile`` / ``amx_bf16``; Sapphire Rapids and later);
* ``avx512_bf16``: AVX-512 with bf16 dot products (AMD Zen 4 and later, Intel Cooper Lake);
* ``avx512``: AVX-512 without bf16 (``avx512f``);
* ``avx2``: AVX2 only;
* ``other``: none of those (older x86, or another architecture's flags), ``unknown`` where the flags cannot be
  read (not Linux).

Read from ``/proc/cpuinfo``, without importing torch.
"""

from __future__ import annotations

from pathlib import Path
from typing import Final

CPU_KINDS: Final[tuple[tuple[str, frozenset[str]], ...]] = (
    ("amx", frozenset({"amx_tile", "amx_bf16"})),
    ("avx512_bf16", frozenset({"avx512_bf16"})),
    ("avx512", frozenset({"avx512f"})),
    ("avx2", frozenset({"avx2"})),
)
"""Each kind with the ``/proc/cpuinfo`` flags any one of which makes a CPU that kind, most capable first."""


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


def cpu_kind(flags: frozenset[str] | None = None) -> str:
    """The CPU kind of ``flags`` (default: this machine's): one of :data:`CPU_KINDS`' names, ``other`` or
    ``unknown`` (module docstring)."""
    flags = cpu_flags() if flags is None else flags
    if not flags:
        return "unknown"
    return next((kind for kind, marks in CPU_KINDS if flags & marks), "other")


def peak_rss_bytes(pid: int | str = "self") -> int | None:
    """The high-water mark of process ``pid``'s resident memory in bytes (``VmHWM`` of ``/proc/<pid>/status``), or
    ``None`` where there is no such line (not Linux, or the process has exited).

    Not ``getrusage``'s ``ru_maxrss``: Linux keeps a process's peak across ``execve``, and a child forked from a
    large process starts with its parent's resident pages counted, so a job started from a 19 GB test worker
    reports at least 19 GB. ``VmHWM`` belongs to the process's own address space, new at ``execve``.
    """
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024  # kB
    return None
