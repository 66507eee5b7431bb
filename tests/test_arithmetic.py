"""The pins that give every x86-64 CPU with AVX2 NumPy's and OpenBLAS's same kernels (harness.arithmetic)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from harness import arithmetic

AVX2 = frozenset({"avx2", "fma", "sse4_2"})


def test_an_avx2_cpu_gets_the_pins_where_the_user_set_none():
    environ: dict[str, str] = {"OPENBLAS_CORETYPE": "Zen"}
    state = arithmetic.pin(environ, AVX2 | {"avx512f"}, "x86_64", False)
    assert state["pinned"]
    assert environ["OPENBLAS_CORETYPE"] == "Zen"  # the user's own setting stays
    assert environ["NPY_DISABLE_CPU_FEATURES"] == arithmetic.PINS["NPY_DISABLE_CPU_FEATURES"]
    assert state["settings"] == {"OPENBLAS_CORETYPE": "Zen",
                                 "NPY_DISABLE_CPU_FEATURES": arithmetic.PINS["NPY_DISABLE_CPU_FEATURES"]}


@pytest.mark.parametrize(("flags", "machine", "environ", "why"), [
    (frozenset({"sse4_2"}), "x86_64", {}, "not an x86-64 CPU with AVX2 and FMA"),
    (AVX2, "aarch64", {}, "not an x86-64 CPU with AVX2 and FMA"),
    (AVX2, "x86_64", {arithmetic.NATIVE: "1"}, f"{arithmetic.NATIVE}=1"),
])
def test_other_cpus_and_the_opt_out_keep_the_libraries_own_kernels(flags, machine, environ, why):
    state = arithmetic.pin(environ, flags, machine, False)
    assert state == {"pinned": False, "why": why}
    assert not set(arithmetic.PINS) & set(environ)


def test_numpy_loaded_first_leaves_the_pins_off_for_the_workers_too():
    """Its kernels are already chosen: spawned workers that pinned would compute other rows than it."""
    environ: dict[str, str] = {}
    state = arithmetic.pin(environ, AVX2, "x86_64", True)
    assert not state["pinned"] and state["why"] == "numpy was imported before harness"
    assert environ == {arithmetic.NATIVE: "1"}
    assert not arithmetic.pin(environ, AVX2, "x86_64", False)["pinned"]


def test_a_worker_that_loaded_numpy_with_its_parents_pins_is_pinned():
    environ = dict(arithmetic.PINS)
    assert arithmetic.pin(environ, AVX2, "x86_64", True) == {"pinned": True, "settings": arithmetic.PINS}
    assert arithmetic.NATIVE not in environ


def test_the_flags_are_read_from_cpuinfo(tmp_path: Path):
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text("processor\t: 0\nmodel name\t: AMD EPYC\nflags\t\t: fpu sse4_2 avx2 fma\n")
    assert arithmetic.cpu_flags(cpuinfo) == {"fpu", "sse4_2", "avx2", "fma"}
    assert arithmetic.cpu_flags(tmp_path / "absent") == frozenset()


@pytest.mark.skipif(not arithmetic.cpu_flags() >= arithmetic.NEEDED_FLAGS, reason="needs an x86-64 CPU with AVX2")
@pytest.mark.parametrize("first", ["harness", "own_checkout, numpy, harness"])
def test_importing_harness_or_a_bench_scripts_own_checkout_first_pins_before_numpy_loads(first: str):
    environ = {key: value for key, value in os.environ.items()
               if key not in {*arithmetic.PINS, arithmetic.NATIVE}}
    bench = Path(__file__).resolve().parents[1] / "bench"
    code = (f"import sys; sys.path.insert(0, {str(bench)!r}); import {first}, os; from harness import arithmetic; "
            "print(arithmetic.describe()['pinned'], os.environ['OPENBLAS_CORETYPE'], 'numpy' in sys.modules)")
    shown = subprocess.run([sys.executable, "-c", code], env=environ, capture_output=True, text=True, check=True)
    assert shown.stdout.split() == ["True", "Haswell", "True"]
