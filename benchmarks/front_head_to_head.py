"""NSGA-II on a multi-objective study two ways, the same seeds, budget, population and operators.

* ``border``: penalopt's NSGA-II on the border penalty (the study as written, default
  configs/ejector-front.yaml, the ends' polish off): every design has graded objectives,
  infeasible ones extended past B'.
* ``pymoo-cv``: pymoo's NSGA-II with its own constraint handling: the same feasibility tests
  as one inequality constraint, the violation v(X) of penalopt's static and Deb strategies
  (strategies.violation: box excess in bound ranges, (ε − c)/ε for a conditioning shortfall,
  1 where the loops do not close or another test fails), and a death value (1e6 per cost)
  where no objective exists; pymoo ranks feasible designs first, infeasible ones by v.

Both start from the same initial population (drawn from the seed as penalopt's NSGA-II does,
the start point first) and give pymoo the same seed. The measure: the hypervolume of the
feasible non-dominated designs among all evaluations, from the study's hypervolume_reference.

    python benchmarks/front_head_to_head.py [--config FILE] [--seeds 10] [--budget 4000]
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import numpy as np

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "ejector-front.yaml"
DEATH = 1e6


def _study(seed: int, config: Path = CONFIG):
    from penalopt.config import load_study
    from penalopt.study import build_study

    return build_study(load_study(config, [f"seed={seed}", "optimizer.polish_ends=false"]), file=str(config))


def border(seed: int, budget: int, config: Path = CONFIG) -> float:
    from penalopt.study import run_study

    study = _study(seed, config)
    study.termination = study.termination.model_copy(update={"max_evaluations": budget})
    return float(run_study(study, write=False).summary["front"]["hypervolume"])


def pymoo_cv(seed: int, budget: int, config: Path = CONFIG) -> float:
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.problem import Problem
    from pymoo.core.termination import NoTermination
    from pymoo.operators.crossover.sbx import SBX
    from pymoo.operators.mutation.pm import PM

    from penalopt.pareto import hypervolume, non_dominated
    from penalopt.strategies import violation

    study = _study(seed, config)
    objective, o = study.objective, study.optimizer_options
    n, m = study.lower.size, objective.senses.size
    lower, upper = study.lower, study.upper
    eps = study.mechanism.eps_in_force()
    seen: list[np.ndarray] = []

    class Constrained(Problem):
        def __init__(self):
            super().__init__(n_var=n, n_obj=m, n_ieq_constr=1, xl=0.0, xu=1.0)

        def _evaluate(self, z, out, *args, **kwargs):
            x = lower + z * (upper - lower)
            objective.mechanism.forget()
            res = objective.assess(x)
            values = objective.mechanism.values_of(x)[0]
            cost = np.where(res.feasible[:, None], values * objective.senses, DEATH)
            out["F"] = cost
            out["G"] = violation(x, res.feasible, res.conditioning, lower, upper, eps)[:, None]
            seen.append(np.where(res.feasible[:, None], cost, np.inf))

    rng = np.random.default_rng(seed)  # as penalopt's NSGA-II draws its start
    sampling = rng.random((o.pop_size, n))
    sampling[0] = (study.x0 - lower) / (upper - lower)
    algorithm = NSGA2(pop_size=o.pop_size, sampling=sampling, crossover=SBX(eta=o.crossover_eta, prob=o.crossover_prob),
                      mutation=PM(eta=o.mutation_eta))
    problem = Constrained()
    algorithm.setup(problem, termination=NoTermination(), seed=int(rng.integers(2**32 - 1)), verbose=False)
    used = 0
    while used < budget:
        pop = algorithm.ask()
        pop = pop[: budget - used]
        algorithm.evaluator.eval(problem, pop, algorithm=algorithm)
        used += len(pop)
        algorithm.tell(infills=pop)
    costs = np.vstack(seen)[:budget]
    costs = costs[np.isfinite(costs).all(axis=1)]
    ref = objective.senses * study.multi.reference_values()
    return hypervolume(costs[non_dominated(costs)], ref)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=CONFIG, help="a multi-objective study file")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--budget", type=int, default=4000)
    args = parser.parse_args()
    rows = {"border": [], "pymoo-cv": []}
    for seed in range(1, args.seeds + 1):
        rows["border"].append(border(seed, args.budget, args.config))
        rows["pymoo-cv"].append(pymoo_cv(seed, args.budget, args.config))
        print(f"seed {seed:2d}: border {rows['border'][-1]:.5f}  pymoo-cv {rows['pymoo-cv'][-1]:.5f}", flush=True)
    print(f"\n| {args.config.stem}: NSGA-II, {args.budget} evaluations, {args.seeds} seeds | median HV | min | max | IQR |")
    print("|---|---|---|---|---|")
    for name, hv in rows.items():
        q = statistics.quantiles(hv, n=4) if len(hv) > 1 else [hv[0]] * 3
        print(f"| {name} | {statistics.median(hv):.5f} | {min(hv):.5f} | {max(hv):.5f} | {q[2] - q[0]:.5f} |")


if __name__ == "__main__":
    main()
