"""The CPU recipe's precision follows the CPU: bf16-mixed with bf16 matrix units, fp32 without
(:func:`topomask.harness.resolvers.cpu_precision`; bf16 autocast is ~20x slower than fp32 on an AVX2 CPU)."""

from __future__ import annotations

from pathlib import Path

import pytest

from topomask.harness.resolvers import cpu_flags, cpu_precision
from topomask.harness.sweeps import compose_cell, composer

AMX = "processor\t: 0\nflags\t\t: fpu sse2 avx2 avx512f avx512_bf16 amx_bf16 amx_tile\n"
AVX2 = "processor\t: 0\nflags\t\t: fpu sse2 avx avx2 fma\n"


@pytest.mark.parametrize(("cpuinfo", "expected"), [(AMX, "bf16-mixed"), (AVX2, "32-true"),
                                                   ("flags : avx512_bf16\n", "bf16-mixed"), ("", "32-true")])
def test_precision_from_the_cpu_flags(tmp_path: Path, cpuinfo: str, expected: str) -> None:
    path = tmp_path / "cpuinfo"
    path.write_text(cpuinfo)
    assert cpu_precision(cpu_flags(path)) == expected


def test_no_cpuinfo_means_fp32(tmp_path: Path) -> None:
    assert cpu_flags(tmp_path / "missing") == frozenset()
    assert cpu_precision(frozenset()) == "32-true"


def test_the_cpu_recipe_resolves_to_this_machines_precision_and_can_be_pinned() -> None:
    with composer():
        default = compose_cell([]).cfg
        pinned = compose_cell(["trainer.precision=bf16-mixed"]).cfg
    assert default.trainer.precision == cpu_precision()
    assert pinned.trainer.precision == "bf16-mixed"
