"""Constraint strategies head to head on one study, at one budget of model calls.

The study (default configs/rpr3.yaml: the planar 3-RPR robot's GDI over a required workspace;
any single-objective study file) is run with each strategy and each optimiser over the same seeds:

* ``border``: the method's border penalty (f(B') ± s·d past the border point B' on [G, X]);
* ``death``: every infeasible design the worst value (a cost of +inf; both optimisers rank);
* ``static``, ``deb``: the graded violation of strategies.py (they need ``penalty.bound``);
* ``banded``: fixed bands by what failed, as robsynth-structdimsynth scores its robots
  (strategies.Banded: 1e8–1e9 a leg that cannot close, 1e7–1e8 a singular pose, 1e6–1e7 a
  failed check, graded by the violation inside the band).

Every run gets the same budget of *model calls* (mechanism evaluations: one per design, plus the
border search's for the border penalty; the study's ``optimizer.max_model_calls``), the same
optimiser settings (CMA-ES: σ0, λ and its IPOP restarts; the GA: population, bits, operators)
and starts from G. A run stops after the generation whose model calls reach the budget, and only
the evaluations within the budget count: the journal records the model calls of every
evaluation, and the optimiser saw nothing of later ones when it chose the earlier ones, so this
is the run an optimiser stopped exactly at the budget would have made. CMA-ES
gets the same IPOP restarts under every strategy (``--restarts``, enough that no run ends before
its budget), so a strategy whose first generation is flat restarts instead of stopping. The
measure: the best feasible value found within the budget, and the wall time each run took.

    python benchmarks/equal_cost.py [--config FILE] [--set KEY=VALUE …] [--seeds 10] [--budget 1000]
        [--checkpoints 250,500] [--optimizers cma,ga] [--strategies border,death,banded]
        [--restarts 4] [--sigma0 0.2] [--popsize 8] [--jobs 2] [--markdown FILE]
"""

from __future__ import annotations

import argparse
import contextlib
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


def one_run(config: Path, optimizer: str, strategy: str, seed: int, budget: int, checkpoints: list[int],
            extra: list[str] = (), settings: dict | None = None) -> dict:
    """The best feasible value within ``budget`` model calls (and within each smaller checkpoint);
    ``settings`` override the optimiser's shared settings (OPTIMIZERS)."""
    from penalopt.config import load_study
    from penalopt.study import build_study, run_study

    # the library's own budget of model calls (Termination.max_model_calls) ends the run after the
    # generation that reaches it; evaluations past the budget are not counted below
    settings = {**OPTIMIZERS[optimizer], **(settings or {}), "max_model_calls": budget}
    overrides = [*extra, f"seed={seed}", f"penalty.strategy={strategy}", f"optimizer={json.dumps(settings)}"]
    study = build_study(load_study(config, overrides), file=str(config))
    t0 = time.perf_counter()
    result = run_study(study, write=False)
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
            "spent": int(calls[-1]) if calls.size else 0, "stop_reason": result.summary["stop_reason"],
            "feasible_share": float((feasible & within).sum() / max(within.sum(), 1)),
            "wall": wall, "g": float(result.summary["reference"]["value"]),
            "objective": study.mechanism.objective.name, "unit": study.mechanism.objective.unit}


def _quartiles(xs: list[float]) -> tuple[float, float]:
    if len(xs) < 2:
        return xs[0], xs[0]
    q = statistics.quantiles(xs, n=4, method="inclusive")
    return q[0], q[2]


def _median(xs) -> str:
    xs = [x for x in xs if math.isfinite(x)]
    return _g(statistics.median(xs)) if xs else "–"


def _g(x: float) -> str:
    return f"{x:.4g}" if abs(x) < 1e4 else f"{x:.3e}"


def table(rows: dict, budget: int, checkpoints: list[int], objective: str, unit: str) -> str:
    lines = [f"| optimiser | strategy | median best {objective} [{unit}] | IQR | min | max | runs with no feasible design "
             f"| evaluations within {budget} model calls: median | feasible share: median | wall per run: median [s] |"
             + "".join(f" median at {n} calls |" for n in checkpoints),
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|" + "---:|" * len(checkpoints)]
    for (opt, strat), runs in rows.items():
        best = [r["best"] for r in runs if math.isfinite(r["best"])]
        none = len(runs) - len(best)
        if best:
            q1, q3 = _quartiles(best)
            cells = [_g(statistics.median(best)), _g(q3 - q1), _g(min(best)), _g(max(best))]
        else:
            cells = ["–"] * 4
        lines.append(f"| {opt} | {strat} | " + " | ".join(cells) + f" | {none}/{len(runs)} | "
                     f"{statistics.median(r['evaluations'] for r in runs):.0f} | "
                     f"{statistics.median(r['feasible_share'] for r in runs):.0%} | "
                     f"{statistics.median(r['wall'] for r in runs):.2f} |"
                     + "".join(f" {_median(r['at'][n] for r in runs)} |" for n in checkpoints))
    return "\n".join(lines) + "\n"


def _run(args: tuple) -> dict:  # one run in a worker process
    return one_run(*args)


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
    parser.add_argument("--restarts", type=int, help="CMA-ES IPOP restarts (default 4), the same for every strategy")
    parser.add_argument("--sigma0", type=float, help="CMA-ES initial step, fraction of each range (default 0.2)")
    parser.add_argument("--popsize", type=int, help="CMA-ES λ (default 8; 0: pycma's 4 + ⌊3 ln n⌋)")
    parser.add_argument("--jobs", type=int, default=1, help="runs side by side in worker processes (results do not depend on it)")
    parser.add_argument("--markdown", type=Path, help="also write the table to this file")
    args = parser.parse_args(argv)
    optimizers = [o for o in args.optimizers.split(",") if o]
    strategies = [s for s in args.strategies.split(",") if s]
    checkpoints = sorted(int(n) for n in args.checkpoints.split(",") if n and int(n) < args.budget)
    bad = [o for o in optimizers if o not in OPTIMIZERS]
    if bad:
        parser.error(f"--optimizers: {bad} unknown; choose from {', '.join(OPTIMIZERS)}")
    cma = {k: v for k, v in (("restarts", args.restarts), ("sigma0", args.sigma0), ("popsize", args.popsize))
           if v is not None}
    if cma.get("popsize") == 0:
        cma["popsize"] = None
    t_all, load0 = time.perf_counter(), load_text()
    jobs = [(opt, strat, seed) for opt in optimizers for strat in strategies for seed in range(1, args.seeds + 1)]
    work = [(args.config, opt, strat, seed, args.budget, checkpoints, args.set, cma if opt == "cma" else None)
            for opt, strat, seed in jobs]
    rows: dict = {}
    results = []
    with contextlib.ExitStack() as stack:
        if args.jobs > 1:
            from concurrent.futures import ProcessPoolExecutor

            runs = stack.enter_context(ProcessPoolExecutor(max_workers=args.jobs)).map(_run, work)
        else:
            runs = map(_run, work)
        for (opt, strat, seed), r in zip(jobs, runs):  # in order, each printed as it comes
            results.append(r)
            rows.setdefault((opt, strat), []).append(r)
            print(f"{opt:4s} {strat:7s} seed {seed:2d}: best {r['best']:.6g}  evaluations {r['evaluations']:5d}  "
                  f"feasible {r['feasible_share']:4.0%}  {r['wall']:.1f} s", flush=True)
    wall = time.perf_counter() - t_all
    first = results[0]
    text = table(rows, args.budget, checkpoints, first["objective"], first["unit"])
    settings = ", ".join(f"{k} {v}" for k, v in cma.items())
    text += (f"\n{args.config.name}{''.join(f' --set {o}' for o in args.set)}: {args.seeds} seeds, {args.budget} model calls "
             f"per run{f', CMA-ES {settings}' if settings else ''}, f(G) = {first['g']:.6g} {first['unit']}; "
             f"{wall:.0f} s in all with {args.jobs} job(s) (load {load0} at the start, {load_text()} at the end)\n")
    print("\n" + text)
    if args.markdown:
        args.markdown.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
