"""What decides the last bits of a run on this machine, and the CPU guard's settings.

numpy dispatches its float64 transcendental loops (sin, exp, log, …) by CPU feature level (AVX-512
builds use other polynomials than the baseline ones), and numba compiles for the host CPU. Two
machines with the same library versions can therefore give runs that differ in the last bits,
and trajectories of stochastic optimisers that drift apart from there. ``profile()`` names what
sets those bits; the opt-in digests are valid only on the profile they were pinned on.

The CPU guard (``.ci/run``) runs the default suite a second time with numpy restricted to its
baseline code and numba compiling for a generic x86-64 CPU, so that a value pinned to the
developer's CPU fails before it lands. numpy only warns (a hidden ImportWarning) about feature
names it does not know, so ``check_guard()`` verifies that the restriction took effect.
"""

from __future__ import annotations

import os
import sys


def _umath():
    try:
        from numpy._core import _multiarray_umath as m  # numpy >= 2
    except ImportError:  # pragma: no cover - numpy 1.26
        from numpy.core import _multiarray_umath as m
    return m


def dispatched_features() -> list[str]:
    """numpy's optional (dispatched) feature levels that this process actually uses."""
    m = _umath()
    return [f for f in m.__cpu_dispatch__ if m.__cpu_features__.get(f, False)]


def numba_cpu() -> str:
    from numba.core import config

    if config.CPU_NAME:
        return str(config.CPU_NAME)
    import llvmlite.binding as llvm

    return llvm.get_host_cpu_name()


def profile() -> dict[str, object]:
    import numba
    import numpy
    import scipy

    return {"python": f"{sys.version_info.major}.{sys.version_info.minor}", "numpy": numpy.__version__,
            "scipy": scipy.__version__, "numba": numba.__version__, "numpy_dispatch": dispatched_features(),
            "numba_cpu": numba_cpu()}


def guard_environment() -> dict[str, str]:
    """The variables that restrict numpy to its baseline loops and numba to a generic CPU."""
    return {"NPY_DISABLE_CPU_FEATURES": " ".join(_umath().__cpu_dispatch__), "NUMBA_CPU_NAME": "generic",
            "PENALOPT_CPU_GUARD": "1"}


def check_guard() -> str | None:
    """None when the guard is off or took effect; else what is still wide."""
    if os.environ.get("PENALOPT_CPU_GUARD") != "1":
        return None
    wide = dispatched_features()
    if wide:
        return f"numpy still dispatches {wide} (NPY_DISABLE_CPU_FEATURES={os.environ.get('NPY_DISABLE_CPU_FEATURES')!r})"
    if numba_cpu() != "generic":
        return f"numba compiles for {numba_cpu()!r}, not 'generic'"
    return None


if __name__ == "__main__":  # `python tests/machine.py --env`: shell assignments for the guard
    if sys.argv[1:] != ["--env"]:
        raise SystemExit("usage: python tests/machine.py --env")
    print(" ".join(f"{k}='{v}'" for k, v in guard_environment().items()))
