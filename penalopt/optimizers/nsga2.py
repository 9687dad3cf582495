"""NSGA-II through pymoo, by its ask-and-tell interface; the base of the other pymoo optimisers.

pymoo proposes, penalopt evaluates: each ``ask()`` gives a batch of designs
(unit coordinates z ∈ [0, 1]^n), the batch goes to the penalised objective in one
call (so the journal, the workers and the replay of a resumed run work as for
every optimiser), and ``tell()`` hands the costs back, one column per objective,
all minimised. pymoo sees an unconstrained problem: the border penalty has made
every design's objectives finite and graded, infeasible ones worse in each.

Randomness: the initial population is drawn from the run's Generator (the start
point is its first member, ``include_start``), and pymoo's own Generator is
seeded from the same Generator, so the same seed asks for the same batches bit
for bit (what the replay of a resumed run checks).

pymoo is imported only when a run starts (the CLI must start fast).
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from .base import OptimizerOptions, OptimizerOutcome, Problem, register


class MOEAOptions(OptimizerOptions):
    pop_size: int = Field(40, ge=2, description="population size")
    n_offsprings: int | None = Field(None, ge=1, description="designs asked per generation (default: pop_size)")
    crossover_eta: float = Field(15.0, gt=0, description="SBX distribution index (larger: children nearer parents)")
    crossover_prob: float = Field(0.9, ge=0, le=1, description="SBX crossover probability")
    mutation_eta: float = Field(20.0, gt=0, description="polynomial mutation distribution index")
    include_start: bool = Field(True, description="the start point is the first member of the initial population")
    polish_ends: bool = Field(False, description="then a Nelder–Mead simplex on each objective alone, from the "
                              "front's best design in it (its end), on the penalised objective")
    polish_evaluations: int = Field(300, ge=1, description="budget of each end's polish, kept from max_evaluations")
    polish_step: float = Field(0.02, gt=0, le=1, description="edge of the polish simplex, as a fraction of each range")


class PymooMOEA:
    """The ask-and-tell loop shared by pymoo's multi-objective algorithms."""

    Options = MOEAOptions
    population_at_once = True
    rank_based = True  # pymoo compares costs (dominance, crowding, hypervolume): no sums of them
    multi_objective = True

    def __init__(self, options: MOEAOptions):
        self.options = options

    def algorithm(self, sampling: np.ndarray):  # pragma: no cover - each algorithm
        raise NotImplementedError

    def run(self, problem: Problem, rng: np.random.Generator) -> OptimizerOutcome:
        from pymoo.core.problem import Problem as PymooProblem
        from pymoo.core.termination import NoTermination

        o = self.options
        sampling = rng.random((o.pop_size, problem.dim))
        if o.include_start:
            sampling[0] = np.clip(problem.to_unit(problem.x0), 0.0, 1.0)
        space = PymooProblem(n_var=problem.dim, n_obj=problem.n_objectives, xl=0.0, xu=1.0)
        algorithm = self.algorithm(sampling)
        algorithm.setup(space, termination=NoTermination(), seed=int(rng.integers(2**32 - 1)), verbose=False)
        generations = 0
        reserve = o.polish_evaluations * problem.n_objectives if o.polish_ends else 0
        main = problem.termination
        if o.polish_ends and main.max_evaluations is not None:  # the polish's budget is kept aside
            problem.termination = main.model_copy(update={"max_evaluations": max(1, main.max_evaluations - reserve)})
        while True:
            pop = algorithm.ask()
            z = np.asarray(pop.get("X"), dtype=float)
            remaining = problem.remaining_evaluations()
            cut = remaining is not None and remaining < len(z)
            if cut:
                if remaining == 0:
                    break
                z = z[:remaining]
            costs = problem.evaluate(problem.from_unit(z))
            generations += 1
            if problem.end_iteration() or cut:
                break
            pop.set("F", costs)
            algorithm.tell(infills=pop)
        problem.termination = main
        if o.polish_ends and problem.stop_reason in ("max_evaluations", "max_generations", "stall"):
            problem.stop_reason = f"{problem.stop_reason}+polish:{self._polish_ends(problem, rng)}"
        return OptimizerOutcome(stop_reason=problem.stop_reason or "max_evaluations", extra={"generations": generations})

    def _polish_ends(self, problem: Problem, rng: np.random.Generator) -> str:
        """A simplex on each objective alone from its end of the front: NSGA-II's crowding keeps the
        ends, but leaves them short of the single-objective optima a local search then reaches."""
        from .base import Termination
        from .simplex import Simplex, SimplexOptions

        o = self.options
        main = problem.termination
        # the generation-based tests of the main run do not apply to the polish (as polish_best's)
        problem.termination = Termination(max_evaluations=main.max_evaluations, target=main.target,
                                          max_wall_seconds=main.max_wall_seconds, max_model_calls=main.max_model_calls)
        problem.stop_reason = None
        try:
            for j in range(problem.n_objectives):
                front = problem.front
                x0 = front.designs[int(np.argmin(front.costs[:, j]))] if len(front) else problem.x0
                view = problem.objective_view(j, x0, o.polish_evaluations)
                Simplex(SimplexOptions(initial_step=o.polish_step, restart_step=o.polish_step / 2, restarts=2)).run(view, rng)
                if problem.stop_reason is not None:
                    break
        finally:
            problem.termination = main
        return problem.stop_reason or "converged"

    def operators(self) -> dict:
        from pymoo.operators.crossover.sbx import SBX
        from pymoo.operators.mutation.pm import PM

        o = self.options
        return {"crossover": SBX(eta=o.crossover_eta, prob=o.crossover_prob), "mutation": PM(eta=o.mutation_eta)}


@register
class NSGA2(PymooMOEA):
    """NSGA-II (Deb et al. 2002): non-dominated rank, then crowding distance."""

    name = "nsga2"

    def algorithm(self, sampling: np.ndarray):
        from pymoo.algorithms.moo.nsga2 import NSGA2 as PymooNSGA2

        o = self.options
        return PymooNSGA2(pop_size=o.pop_size, n_offsprings=o.n_offsprings, sampling=sampling, **self.operators())
