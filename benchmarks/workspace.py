"""The Hunt platform on the workspace protocol (the generic engine) beside hunt.py's own kernel.

configs/hunt.yaml twice in one run: as shipped (mechanism `hunt`, hunt_kernel.py) and with
`mechanism.name=hunt-workspace` (its physics as the engine's scalar functions, its GDI from the
protocol's dexterity machinery; tests/test_hunt_workspace.py holds the two equal). Penalised
evaluations per second at batch 1 (the simplex's trial point), 10 (a CMA-ES generation) and 200
(a GA population), designs on segments from G into the box so that both feasible and infeasible
ones are there, the repeats interleaved so that both see the same load; medians and the median
of the per-round ratios.
"""

from __future__ import annotations

import statistics

import numpy as np

from benchmarks.common import CONFIGS
from benchmarks.engine import interleaved_rates

SECTION = "14 workspace"


def _objective(overrides: list[str]):
    from penalopt.config import load_study
    from penalopt.study import build_study

    path = CONFIGS / "hunt.yaml"
    return build_study(load_study(path, overrides), file=str(path))


def bench_workspace(rep, quick: bool) -> None:
    shipped = _objective([])
    generic = _objective(["mechanism.name=hunt-workspace", "mechanism.options={}"])  # its default workspace is hunt.yaml's
    rng = np.random.default_rng(11)
    lo, hi = shipped.lower, shipped.upper
    g = shipped.objective.reference
    x = g + rng.uniform(0, 1, (200, 1)) * (lo + (hi - lo) * rng.uniform(size=(200, lo.size)) - g)
    feasible = shipped.objective(x).feasible.mean()
    repeats = 3 if quick else 5
    fns = {"generic": generic.objective, "hunt": shipped.objective}
    for n in (1, 10, 200):
        rates, ratios = interleaved_rates(fns, x[:n], repeats)
        slower = statistics.median(ratios)  # the engine's time over the kernel's, round by round
        rep.add(SECTION, f"penalised evaluations/s, batch of {n}: hunt-workspace (engine) | hunt (its kernel)",
                f"{rates['generic']:,.1f} | {rates['hunt']:,.1f} /s", target="within 1.5×",
                status="met" if slower <= 1.5 else "not met",
                note=f"the engine takes {slower:.1f}× the kernel's time (median of {repeats} interleaved rounds, "
                     f"range {min(ratios):.1f}–{max(ratios):.1f}×); {feasible:.0%} of the 200 designs feasible; "
                     "both with hunt.py's closed-form margin and probe")
