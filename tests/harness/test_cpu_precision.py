"""The CPU recipe's precision is the config's, the same on every machine (fp32), and can be pinned; the CPU kind a
record names comes from the ``/proc/cpuinfo`` flags (:func:`topomask.harness.machine.cpu_kind`)."""

from __future__ import annotations

from pathlib import Path

import pytest

from topomask.harness.machine import cpu_flags, cpu_kind
from topomask.harness.sweeps import compose_cell, composer

AMX = "processor\t: 0\nflags\t\t: fpu sse2 avx2 avx512f avx512_bf16 amx_bf16 amx_tile\n"
ZEN4 = "processor\t: 0\nflags\t\t: fpu sse2 avx2 avx512f avx512_bf16\n"
SKYLAKE_X = "processor\t: 0\nflags\t\t: fpu sse2 avx2 fma avx512f avx512bw\n"
AVX2 = "processor\t: 0\nflags\t\t: fpu sse2 avx avx2 fma\n"
ARM = "processor\t: 0\nFeatures\t: fp asimd\nflags\t\t: fp asimd sve\n"


@pytest.mark.parametrize(("cpuinfo", "expected"), [(AMX, "amx"), (ZEN4, "avx512_bf16"), (SKYLAKE_X, "avx512"),
                                                   (AVX2, "avx2"), (ARM, "other"), ("", "unknown")])
def test_cpu_kind_from_the_cpu_flags(tmp_path: Path, cpuinfo: str, expected: str) -> None:
    path = tmp_path / "cpuinfo"
    path.write_text(cpuinfo)
    assert cpu_kind(cpu_flags(path)) == expected


def test_no_cpuinfo_means_an_unknown_kind(tmp_path: Path) -> None:
    assert cpu_flags(tmp_path / "missing") == frozenset()
    assert cpu_kind(frozenset()) == "unknown"


def test_the_cpu_recipe_trains_in_fp32_on_every_machine_and_can_be_pinned() -> None:
    with composer():
        default = compose_cell([]).cfg
        pinned = compose_cell(["trainer.precision=bf16-mixed"]).cfg
    assert default.trainer.precision == "32-true"
    assert pinned.trainer.precision == "bf16-mixed"
