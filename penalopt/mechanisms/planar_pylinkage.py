"""The four-bar of configs/fourbar-path.yaml simulated by pylinkage (an optional package, the
'benchmark' extra): an independent check of the planar linkage's path, used by
benchmarks/linkage.py and tests/test_planar.py."""

from __future__ import annotations

import math

import numpy as np

from .planar import path_error_free

STEPS = 73  # crank angles 0, 5, …, 360 degrees, as in the study


def pylinkage_fourbar(x):
    """The study's four-bar (x0, y0, r1, θ0, r2, rcx, rcy, r3, r4) as pylinkage components (P a
    FixedDyad on the coupler A → B)."""
    import pylinkage as pl

    x0, y0, r1, th0, r2, rcx, rcy, r3, r4 = x
    t0 = math.radians(th0)
    dt = 2 * math.pi / (STEPS - 1)
    o2 = pl.Ground(x0, y0, name="O2")
    o4 = pl.Ground(x0 + r1 * math.cos(t0), y0 + r1 * math.sin(t0), name="O4")
    # step() moves the crank before it yields: start one step back so the first pose is at θ = 0
    crank = pl.Crank(anchor=o2, radius=r2, angular_velocity=dt, initial_angle=t0 - dt, name="A")
    b = pl.RRRDyad(crank.output, o4, distance1=r3, distance2=r4, name="B")
    p = pl.FixedDyad(crank.output, b, distance=math.hypot(rcx, rcy), angle=math.atan2(rcy, rcx), name="P")
    return pl.Linkage([o2, o4, crank, b, p])


def pylinkage_path_error(x, targets: np.ndarray) -> float:
    """pylinkage's way: simulate one linkage; inf where it cannot be built at some angle."""
    import pylinkage as pl

    try:
        linkage = pylinkage_fourbar(x)
        path = np.array([pos[-1] for pos in linkage.step(iterations=STEPS)], dtype=float)
    except (pl.UnbuildableError, ValueError, ZeroDivisionError):
        return math.inf
    if not np.isfinite(path).all():
        return math.inf
    return float(path_error_free(path[None], targets)[0])
