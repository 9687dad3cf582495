"""Differential evolution (scipy.optimize.differential_evolution), vectorised.

scipy runs in unit coordinates z ∈ [0, 1]^n with ``vectorized=True`` and
``updating="deferred"``: every generation's trial population (popsize·n
designs) goes to the penalised objective in one call, the initial population
too. DE keeps its samples inside the bounds, so only the mechanism's own
infeasibility reaches the penalty. The start point replaces the first member
of the initial population (``include_start``). scipy draws from the run's
Generator (its ``rng`` argument).

Each generation is closed in scipy's callback with ``problem.end_iteration()``;
scipy's own convergence test (``tol``, ``atol`` on the spread of the
population's costs) can end the run too. The selection is a pairwise
comparison of costs, so DE takes +inf and Deb's feasibility order. scipy's
L-BFGS-B polish is off (it would evaluate outside the batch protocol); a
Nelder–Mead polish within the budget is offered as for the GA and the ES.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, field_validator
from scipy.optimize import differential_evolution

from .base import BUDGET_STOPS, OptimizerOutcome, PolishOptions, Problem, register
from .polish import polish_best


class DEOptions(PolishOptions):
    popsize: int = Field(15, ge=1, description="scipy's popsize: the population is popsize × n designs")
    strategy: Literal["best1bin", "best1exp", "rand1bin", "rand1exp", "rand2bin", "rand2exp", "randtobest1bin",
                      "randtobest1exp", "currenttobest1bin", "currenttobest1exp", "best2bin", "best2exp"] = Field(
        "best1bin", description="scipy's mutation/crossover scheme")
    mutation: float | list[float] = Field(default_factory=lambda: [0.5, 1.0],
                                          description="F, or [min, max] for dithering (scipy: 0 ≤ min ≤ max < 2)")
    recombination: float = Field(0.7, ge=0, le=1, description="CR, crossover probability")
    init: Literal["latinhypercube", "sobol", "halton", "random"] = Field("latinhypercube",
                                                                         description="initial population")
    include_start: bool = Field(True, description="the start point is the first member of the initial population")
    tol: float = Field(0.01, ge=0, description="scipy's relative convergence tolerance on the costs' spread")
    atol: float = Field(0.0, ge=0, description="scipy's absolute convergence tolerance")

    @field_validator("mutation")
    @classmethod
    def _mutation(cls, v):
        pair = [v, v] if isinstance(v, float) else v
        if len(pair) != 2 or not 0 <= pair[0] <= pair[1] < 2:
            raise ValueError("mutation must be a number F in [0, 2) or a pair [min, max] with 0 ≤ min ≤ max < 2")
        return v


class _Stop(Exception):
    pass


@register
class DifferentialEvolution:
    name = "de"
    Options = DEOptions
    population_at_once = True
    rank_based = True  # pairwise comparisons of costs only
    self_terminating = True  # scipy's convergence test

    def __init__(self, options: DEOptions):
        self.options = options

    def run(self, problem: Problem, rng: np.random.Generator) -> OptimizerOutcome:
        o = self.options
        generations = 0

        def fun(zt: np.ndarray) -> np.ndarray:
            z = np.atleast_2d(zt.T)  # scipy hands (n, S)
            remaining = problem.remaining_evaluations()
            if remaining is not None and remaining < len(z):
                if remaining:
                    problem.evaluate(problem.from_unit(z[:remaining]))
                    problem.end_iteration()
                raise _Stop
            return problem.evaluate(problem.from_unit(z))

        def callback(intermediate_result=None):
            nonlocal generations
            generations += 1
            if problem.end_iteration():
                raise StopIteration

        x0 = problem.to_unit(problem.x0) if o.include_start else None
        message = ""
        try:
            res = differential_evolution(
                fun, [(0.0, 1.0)] * problem.dim, strategy=o.strategy, maxiter=10**9, popsize=o.popsize, tol=o.tol,
                atol=o.atol, mutation=o.mutation if isinstance(o.mutation, float) else tuple(o.mutation), recombination=o.recombination, rng=rng, callback=callback,
                polish=False, init=o.init, updating="deferred", vectorized=True, x0=x0)
            message = str(res.message)
        except _Stop:
            pass
        if problem.stop_reason is None:
            problem.stop_reason = "converged"  # scipy's own test: the population's costs agree within tol
        if o.polish and problem.stop_reason not in BUDGET_STOPS:
            problem.stop_reason = f"{problem.stop_reason}+polish:{polish_best(problem, o, rng)}"
        return OptimizerOutcome(stop_reason=problem.stop_reason, extra={"generations": generations, "scipy": message})
