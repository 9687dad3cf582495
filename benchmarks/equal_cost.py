"""Constraint strategies head to head on a parallel-robot study, at one budget of model calls.

The study (default configs/rpr3.yaml: the planar 3-RPR robot's GDI over a required workspace)
is run with each strategy and each optimiser over the same seeds:

* ``border``: the method's border penalty (f(B') − s·d past the border point B' on [G, X]);
* ``death``: every infeasible design −inf (a cost of +inf; both optimisers rank);
* ``banded``: fixed bands by what failed, as robsynth-structdimsynth scores its robots
  (strategies.Banded: 1e8–1e9 a leg that cannot close, 1e7–1e8 a singular pose, 1e6–1e7 a
  failed check, graded by the violation inside the band).

Every run gets the same budget of *model calls* (mechanism evaluations: one per design, plus the
border search's for the border penalty), the same optimiser settings (CMA-ES: σ0, λ and its
IPOP restarts; the GA: population, bits, operators) and starts from G. A run is stopped at the
first batch after its model calls reach the budget, and only the evaluations within the budget
count: the journal records the model calls of every evaluation, and the optimisers see nothing
of later ones, so this is the run an optimiser stopped at the budget would have made. The
measure: the best feasible GDI found within the budget.

    python benchmarks/parallel_head_to_head.py [--config FILE] [--set KEY=VALUE …] [--seeds 10] [--budget 1000]
        [--checkpoints 250,500] [--optimizers cma,ga] [--strategies border,death,banded] [--markdown FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
if str(HERE.parent) not in sys.path:
    sys.path.insert(0, str(HERE.parent))

from benchmarks.common import CONFIGS, load_text  # noqa: E402

CONFIG = CONFIGS / "rpr3.yaml"
# the optimiser settings every strategy shares (the budget, not max_evaluations, ends a run)
OPTIMIZERS = {
    "cma": {"name": "cma", "sigma0": 0.2, "popsize": 8, "restarts": 4, "restart_strategy": "ipop",
            "restart_from": "start"},
    "ga": {"name": "ga", "population": 40, "bits": 32, "p_mutation": 0.01},
}
STRATEGIES = ("border", "death", "banded")


class ModelCallBudget:
    """The study's penalised objective, refusing further batches once ``budget`` model calls are spent.

    The refusal is a KeyboardInterrupt, which the run takes as a stop request: the journal keeps
    every batch evaluated, and run_study raises it again with the result attached."""

    def __init__(self, objective, budget: int):
        self._objective, self.budget, self.spent = objective, budget, 0

    def __call__(self, designs):
        if self.spent >= self.budget:
            raise KeyboardInterrupt("model-call budget spent")
        batch = self._objective(designs)
        self.spent += int(batch.model_calls.sum())
        return batch

    def __getattr__(self, name):  # everything else (G, assess, reference_value, …) is the objective's
        return getattr(self._objective, name)

    @property
    def exhausted(self) -> bool:
        return self.spent >= self.budget


def one_run(config: Path, optimizer: str, strategy: str, seed: int, budget: int, checkpoints: list[int],
            extra: list[str] = ()) -> dict:
    """The best feasible value within ``budget`` model calls (and within each smaller checkpoint)."""
    from penalopt.config import load_study
    from penalopt.study import build_study, run_study

    settings = {**OPTIMIZERS[optimizer], "max_evaluations": budget}  # at most one model call per evaluation
    overrides = [*extra, f"seed={seed}", f"penalty.strategy={strategy}", f"optimizer={json.dumps(settings)}"]
    study = build_study(load_study(config, overrides), file=str(config))
    meter = study.objective = ModelCallBudget(study.objective, budget)
    t0 = time.perf_counter()
    try:
        result = run_study(study, write=False)
    except KeyboardInterrupt as stop:
        if not (meter.exhausted and stop.args):  # a real Ctrl-C
            raise
        result = stop.args[0]
    wall = time.perf_counter() - t0
    ev = result.evaluations
    calls = np.cumsum(ev["model_calls"].to_numpy(np.int64))
    feasible = ev["feasible"].to_numpy(bool)
    sense = 1.0 if study.mechanism.objective.sense == "max" else -1.0
    signed = np.where(feasible, sense * ev["value"].to_numpy(float), -np.inf)

    def best_within(n: int) -> float:
        got = signed[calls <= n]
        return float(sense * got.max()) if got.size and np.isfinite(got.max()) else math.nan

    within = calls <= budget
    return {"best": best_within(budget), "at": {n: best_within(n) for n in checkpoints},
            "evaluations": int(within.sum()), "model_calls": int(calls[within][-1]) if within.any() else 0,
            "spent": meter.spent, "feasible_share": float((feasible & within).sum() / max(within.sum(), 1)),
            "wall": wall, "g": float(result.summary["reference"]["value"])}


def _quartiles(xs: list[float]) -> tuple[float, float]:
    if len(xs) < 2:
        return xs[0], xs[0]
    q = statistics.quantiles(xs, n=4, method="inclusive")
    return q[0], q[2]


def _median(xs) -> str:
    xs = [x for x in xs if math.isfinite(x)]
    return f"{statistics.median(xs):.3f}" if xs else "–"


def table(rows: dict, budget: int, checkpoints: list[int], unit: str) -> str:
    lines = [f"| optimiser | strategy | median best GDI [{unit}] | IQR | min | max | runs with no feasible design "
             f"| evaluations within {budget} model calls: median | feasible share: median |"
             + "".join(f" median at {n} calls |" for n in checkpoints),
             "|---|---|---:|---:|---:|---:|---:|---:|---:|" + "---:|" * len(checkpoints)]
    for (opt, strat), runs in rows.items():
        best = [r["best"] for r in runs if math.isfinite(r["best"])]
        none = len(runs) - len(best)
        if best:
            q1, q3 = _quartiles(best)
            cells = [f"{statistics.median(best):.3f}", f"{q3 - q1:.3f}", f"{min(best):.3f}", f"{max(best):.3f}"]
        else:
            cells = ["–"] * 4
        lines.append(f"| {opt} | {strat} | " + " | ".join(cells) + f" | {none}/{len(runs)} | "
                     f"{statistics.median(r['evaluations'] for r in runs):.0f} | "
                     f"{statistics.median(r['feasible_share'] for r in runs):.0%} |"
                     + "".join(f" {_median(r['at'][n] for r in runs)} |" for n in checkpoints))
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=CONFIG, help="a single-objective study file")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--budget", type=int, default=1000, help="model calls per run")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a field of the study, as penalopt run --set (repeatable)")
    parser.add_argument("--checkpoints", default="250,500", help="smaller budgets also tabulated (medians), from the same runs")
    parser.add_argument("--optimizers", default=",".join(OPTIMIZERS))
    parser.add_argument("--strategies", default=",".join(STRATEGIES))
    parser.add_argument("--markdown", type=Path, help="also write the table to this file")
    args = parser.parse_args(argv)
    optimizers = [o for o in args.optimizers.split(",") if o]
    strategies = [s for s in args.strategies.split(",") if s]
    checkpoints = sorted(int(n) for n in args.checkpoints.split(",") if n and int(n) < args.budget)
    bad = [o for o in optimizers if o not in OPTIMIZERS]
    if bad:
        parser.error(f"--optimizers: {bad} unknown; choose from {', '.join(OPTIMIZERS)}")
    t_all, load0 = time.perf_counter(), load_text()
    rows: dict = {}
    g = math.nan
    for opt in optimizers:
        for strat in strategies:
            runs = rows[(opt, strat)] = []
            for seed in range(1, args.seeds + 1):
                r = one_run(args.config, opt, strat, seed, args.budget, checkpoints, args.set)
                runs.append(r)
                g = r["g"]
                print(f"{opt:4s} {strat:7s} seed {seed:2d}: best {r['best']:.4f}  evaluations {r['evaluations']:5d}  "
                      f"feasible {r['feasible_share']:4.0%}  {r['wall']:.1f} s", flush=True)
    wall = time.perf_counter() - t_all
    text = table(rows, args.budget, checkpoints, "%")
    text += (f"\n{args.config.name}{''.join(f' --set {o}' for o in args.set)}: {args.seeds} seeds, {args.budget} model calls per run, f(G) = {g:.3f} %; "
             f"{wall:.0f} s in all (load {load0} at the start, {load_text()} at the end)\n")
    print("\n" + text)
    if args.markdown:
        args.markdown.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
