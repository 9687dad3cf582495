"""A local finish for population methods: a Nelder–Mead simplex from the best design found.

Kept apart from ``base`` so that the simplex (which builds on ``base``) and the
population methods (which call the polish) import it without a circle.
"""

from __future__ import annotations

import numpy as np

from .base import PolishOptions, Problem, Termination
from .simplex import Simplex, SimplexOptions


def polish_best(problem: Problem, options: PolishOptions, rng: np.random.Generator) -> str:
    """Run a simplex from the best design so far, on the same problem (same journal, same history).

    The generation-based tests of the main run (max_generations, stall) do not apply to the
    polish; the evaluation budget, the target and the wall time still do. Returns the
    polish's stop reason.
    """
    main = problem.termination
    budget = problem.n_evaluations + options.polish_evaluations
    if main.max_evaluations is not None:
        budget = min(budget, main.max_evaluations)
    if problem.best_x is None or budget <= problem.n_evaluations:
        return problem.stop_reason or "max_evaluations"
    problem.termination = Termination(max_evaluations=budget, target=main.target,
                                      max_wall_seconds=main.max_wall_seconds, max_model_calls=main.max_model_calls)
    problem.stop_reason = None
    problem.x0 = problem.best_x.copy()
    try:
        Simplex(SimplexOptions(initial_step=options.polish_step, restart_step=options.polish_step / 2,
                               restarts=2)).run(problem, rng)
    finally:
        problem.termination = main
    return problem.stop_reason or "converged"
