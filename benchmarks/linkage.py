"""Four-bar path synthesis side by side: pylinkage (its PSO, inf where a linkage cannot be built)
against penalopt with the border penalty and with a death penalty, under penalopt's GA and one budget.

    pip install -e '.[benchmark]'           # pylinkage (not a penalopt dependency)
    nice -n 10 python benchmarks/linkage.py                    # 20 seeds (a few minutes on 2 cores)
    nice -n 10 python benchmarks/linkage.py --seeds 3 --budget 2000   # a quick look
    python benchmarks/linkage.py --markdown table.md

The problem is the one of ``configs/fourbar-path.yaml`` (its parameters, bounds, 73 crank angles,
free-timing path error on a polyline) on the targets given by ``--targets`` (default: the six
points on a straight line). The same objective formula is used on pylinkage's simulated path.
Each arm has ``--budget`` evaluations (designs proposed by the optimiser); penalopt's border
penalty also spends mechanism calls on its bisections, which the table counts apart.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from unittest import mock

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from penalopt.config import load_study  # noqa: E402
from penalopt.mechanisms.planar_pylinkage import STEPS, pylinkage_fourbar, pylinkage_path_error  # noqa: E402
from penalopt.study import build_study, run_study  # noqa: E402

CONFIG = REPO / "configs" / "fourbar-path.yaml"
DEATH_VALUE = 1e6  # the death penalty's value of an infeasible design (path errors here are < 10⁴)


def penalopt_study(targets: str, budget: int, seed: int, death: bool):
    overrides = [f"mechanism.options.targets={targets}", f"optimizer.max_evaluations={budget}", f"seed={seed}"]
    if death:  # a constant worst value for every infeasible design, as pylinkage's inf (finite, for the table)
        overrides += ["penalty.strategy=death", f"penalty.bound={DEATH_VALUE}"]
    return build_study(load_study(CONFIG, overrides), file=str(CONFIG))


def run_penalopt(targets: str, budget: int, seed: int, threshold: float, death: bool) -> dict:
    study = penalopt_study(targets, budget, seed, death)
    t0 = time.perf_counter()
    result = run_study(study, write=False)
    wall = time.perf_counter() - t0
    ev = result.evaluations
    feasible = ev["feasible"].astype(bool)
    hit = ev.index[feasible & (ev["value"] <= threshold)]
    # the best design that assembles (the optimiser's best may lie just past the border)
    best = float(ev.loc[feasible, "value"].min()) if feasible.any() else math.inf
    return {"best": best, "wall_s": wall,
            "to_threshold": int(hit[0]) + 1 if len(hit) else None, "evaluations": result.n_evaluations,
            "model_calls": result.model_calls}


# -- pylinkage ----------------------------------------------------------------------------------
def run_pylinkage(targets: np.ndarray, lower, upper, budget: int, seed: int, threshold: float,
                  particles: int = 100) -> dict:
    import pylinkage as pl
    from pylinkage.optimization import particle_swarm as pso

    count, best, hit = [0], [math.inf], [None]

    def score(_linkage, dims, _pos):
        count[0] += 1
        if count[0] > budget:
            return math.inf
        f = pylinkage_path_error(dims, targets)
        if f < best[0]:
            best[0] = f
        if hit[0] is None and f <= threshold:
            hit[0] = count[0]
        return f

    real = np.random.default_rng
    t0 = time.perf_counter()
    # pylinkage's PSO draws from an unseeded Generator: seed it for reproducible figures
    with mock.patch.object(pso.np.random, "default_rng", lambda *a, **k: real(seed)):
        pl.particle_swarm_optimization(score, pylinkage_fourbar([0, 0, 4, 0, 1, 1, 1, 3.5, 3]), center=None,
                                       dimensions=len(lower), n_particles=particles,
                                       iterations=max(1, budget // particles), bounds=(list(lower), list(upper)),
                                       order_relation=min, verbose=False)
    wall = time.perf_counter() - t0
    return {"best": best[0], "wall_s": wall, "to_threshold": hit[0], "evaluations": min(count[0], budget),
            "model_calls": min(count[0], budget)}


# -- throughput ---------------------------------------------------------------------------------
def throughput(targets: str, n: int = 2000, seed: int = 0, repeats: int = 3) -> dict[str, float]:
    """Designs per second of the path objective, medians over ``repeats``, side by side."""
    study = penalopt_study(targets, 1000, 0, death=False)
    rng = np.random.default_rng(seed)
    g = study.objective.reference
    x = np.clip(g * (1 + 0.05 * rng.standard_normal((n, g.size))), study.lower, study.upper)
    mech = study.mechanism
    mech.evaluate(x[:2])  # compile
    m = max(50, n // 10)
    target_xy = np.array([r[-2:] for r in mech.resolved_options()["targets"]])

    def rate(fn, count):
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return count / statistics.median(times)

    def one_by_one():
        for row in x[:m]:
            mech.evaluate(row[None])

    def pylinkage_each():
        for row in x[:m]:
            pylinkage_path_error(row, target_xy)

    return {"batched": rate(lambda: mech.evaluate(x), n), "penalised": rate(lambda: study.objective(x), n),
            "one": rate(one_by_one, m), "pylinkage": rate(pylinkage_each, m)}


def median(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else None


def fmt(x, digits=4):
    if x is None:
        return "–"
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    return f"{x:.{digits}g}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20, help="runs per arm (0: the throughput table only)")
    ap.add_argument("--budget", type=int, default=6000, help="evaluations per run (each arm)")
    ap.add_argument("--threshold", type=float, default=0.1, help="success: best path error at or below this")
    ap.add_argument("--targets", default="targets/line6.csv", help="relative to configs/")
    ap.add_argument("--markdown", metavar="FILE")
    args = ap.parse_args(argv)
    try:
        import pylinkage
    except ImportError:
        print("pylinkage is not installed (pip install -e '.[benchmark]'): skipping the side-by-side comparison")
        return 0
    study = penalopt_study(args.targets, args.budget, 0, death=False)
    targets = np.array([r[-2:] for r in study.mechanism.resolved_options()["targets"]])
    load0 = os.getloadavg()
    rates = throughput(args.targets)
    arms = {"pylinkage (PSO, inf)": [], "penalopt GA, border penalty": [], "penalopt GA, death penalty": []}
    for seed in range(1, args.seeds + 1):
        arms["pylinkage (PSO, inf)"].append(run_pylinkage(targets, study.lower, study.upper, args.budget, seed,
                                                          args.threshold))
        arms["penalopt GA, border penalty"].append(run_penalopt(args.targets, args.budget, seed, args.threshold, False))
        arms["penalopt GA, death penalty"].append(run_penalopt(args.targets, args.budget, seed, args.threshold, True))
        print(f"seed {seed}: " + ", ".join(f"{k.split(',')[-1].strip()} {fmt(v[-1]['best'])}" for k, v in arms.items()),
              file=sys.stderr, flush=True)
    load1 = os.getloadavg()
    death_how = f"penalty.strategy: death, bound {DEATH_VALUE:g} (a constant worst value)"
    lines = [
        f"Four-bar path synthesis, targets {args.targets}, {args.seeds} seeds, {args.budget} evaluations per run, "
        f"success = best path error ≤ {args.threshold}",
        f"pylinkage {pylinkage.__version__}, python {platform.python_version()}, {os.cpu_count()} cores, "
        f"load average {load0[0]:.1f} → {load1[0]:.1f}; death penalty: {death_how}",
    ]
    if args.seeds:
        lines += ["", "| arm | success rate | median evaluations to threshold | median best error | "
                  "median wall time [s] | median mechanism calls |", "|---|---|---|---|---|---|"]
    for name, runs in arms.items() if args.seeds else ():
        ok = [r for r in runs if r["best"] <= args.threshold]
        lines.append(f"| {name} | {len(ok)}/{len(runs)} | {fmt(median([r['to_threshold'] for r in runs]))} | "
                     f"{fmt(median([r['best'] for r in runs]))} | {fmt(median([r['wall_s'] for r in runs]), 3)} | "
                     f"{fmt(median([r['model_calls'] for r in runs]), 6)} |")
    lines += [
        "",
        "| path objective, evaluations per second (same run, medians of 3) | designs/s |",
        "|---|---|",
        f"| penalopt, one batch of 2000 designs (compiled continuation) | {rates['batched']:.0f} |",
        f"| penalopt, penalised objective on the same batch (bisections included) | {rates['penalised']:.0f} |",
        f"| penalopt, one design per call | {rates['one']:.0f} |",
        f"| pylinkage, one linkage at a time (build + step over 73 angles) | {rates['pylinkage']:.0f} |",
        f"| ratio batched / pylinkage | {rates['batched'] / rates['pylinkage']:.1f}× |",
    ]
    text = "\n".join(lines)
    print(text)
    if args.markdown:
        Path(args.markdown).write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
