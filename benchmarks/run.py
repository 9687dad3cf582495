"""penalopt benchmark suite: one command, one table of figures measured side by side.

    python benchmarks/run.py                 # the full suite (tens of minutes on 2 cores)
    python benchmarks/run.py --quick         # reduced budgets, about a minute or two
    python benchmarks/run.py --only throughput,scaling --markdown table.md

Sections (``--only`` takes a comma-separated list of these names):

    throughput  Hunt GDI designs/s and poses/s for batches of 1, 20, 200 beside the plain
                per-pose loop of benchmarks/baseline.py, and the numpy reference path
    ga          the paper-size Hunt GA (population 200, 400 generations) end to end through
                run_study in a subprocess: wall time and peak memory
    scaling     fitted exponent k of time ∝ size^k, in poses (grid 3..9) and population
    ejector     ejector penalised evaluations per second, one at a time and batched
    peers       pymoo GA overhead per generation; evaluations to reach GDI 58.5 %, our ES
                beside pycma's CMA-ES (pip install pymoo cma)
    sweep       penalopt.sweep with 2 local workers over 1 on 8 short studies
    protocol    the generic loop-closure protocol (what a plug-in costs) beside the compiled
                ejector kernel, batched and one at a time; the slider-crank example plug-in
    yardstick   the library beside a vectorised numpy baseline (benchmarks/yardsticks.py), per thread
    cma         our ES beside pycma's CMA-ES (default λ and 200), same bound handling, several seeds
    mainjob     `penalopt run configs/hunt.yaml` end to end: wall, time to 58.5 %, final GDI
    costmodel   per-pose stage times, operation counts, the measured peak, "x % of the limit"
                (benchmarks/cost_model.py)
    border      the paper GA, 60 generations in one process: the border search on model calls alone
                beside the cheap-margin search (model and margin-only calls per infeasible design,
                wall time; benchmarks/cost_model.py)
    startup     how fast the command line answers: `penalopt --help`, shell completion, a study
                file refused by its schema (`penalopt validate`), importing the CLI; fresh
                interpreters, medians of 5
    engine      the compiled engine beside the numpy protocol on the slider-crank stroke example:
                penalised evaluations/s at batch 10 and 200, model calls per infeasible design with a
                boolean check and with a margin, compile time and a second run from the cache
                (benchmarks/engine.py)
    workspace   the Hunt platform on the workspace protocol (the generic engine) beside hunt.py's
                own kernel: penalised evaluations/s at batch 1, 10 and 200 (benchmarks/workspace.py)
    parallel    the parallel robots' studies (configs/rpr3.yaml, …) on the compiled engine: evaluations/s
                of the study run end to end, and penalised evaluations/s of a batch of 200 designs
                near G (border searches included), medians of repeats

Every figure is a median over repeats where repeats are made. The machine facts and
the load average are printed with the table, because the figures depend on both.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
CONFIGS = ROOT / "configs"
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks import baseline  # noqa: E402
from benchmarks.common import (CONFIGS, ROOT, Report, designs_near, fit_exponent, fmt_rate, hunt_study,  # noqa: E402,F401
                               load_text, machine_facts, median_time, run_child, verdict, warm_cache)
from benchmarks.engine import bench_engine  # noqa: E402
from benchmarks.workspace import bench_workspace  # noqa: E402
from benchmarks.protocol import bench_protocol  # noqa: E402

SECTIONS = ("throughput", "ga", "mainjob", "costmodel", "scaling", "ejector", "peers", "sweep", "protocol",
            "yardstick", "cma", "border", "startup", "engine", "workspace", "parallel")
TARGET_GDI = 58.5


# -- 1. throughput -----------------------------------------------------------------------
def bench_throughput(rep: Report, quick: bool) -> None:
    import numba

    from penalopt.mechanisms.base import AssemblySettings
    from penalopt.mechanisms.hunt import HuntPlatform

    sec = "1 throughput"
    study = hunt_study()
    x = designs_near(study, 200, 0.03, seed=20240501)
    lib = HuntPlatform("gdi", AssemblySettings())
    ref = HuntPlatform("gdi", AssemblySettings(), {"kernel": "numpy"})
    n_poses = lib.workspace.n_poses
    lib.evaluate(x[:1])
    lib.evaluate(x[:4])  # compile / load both parallel layouts before timing
    rep.facts.append(("numba threading layer", f"{numba.threading_layer()}, {numba.get_num_threads()} threads"))

    # the baseline: a few designs one after the other, extrapolated per design; half of them are
    # timed before the library and half after, so that both see the same (shared, noisy) machine
    n_base = 2 if quick else 6
    options = dict(lib.options)
    pose_list = baseline.poses(float(options["cube_side_mm"]), int(options["grid"]), tuple(options["orientations_deg"]))
    base_times, base_cpu, base_values = [], [], []

    def time_baseline(rows):
        for row in rows:
            c0, t0 = time.process_time(), time.perf_counter()
            value, _ok = baseline.gdi_one(row, pose_list, lib.eps["det"])
            base_times.append(time.perf_counter() - t0)
            base_cpu.append(time.process_time() - c0)
            base_values.append(value)

    time_baseline(x[: n_base // 2])
    reps = {1: 7 if quick else 15, 20: 3 if quick else 7, 200: 2 if quick else 7}
    lib_timings = {n: median_time(lambda n=n: lib.evaluate(x[:n]), r) for n, r in reps.items()}
    time_baseline(x[n_base // 2: n_base])
    base_per_design = statistics.median(base_times)
    base_cpu_per_design = statistics.median(base_cpu)
    base_rate = 1.0 / base_per_design
    lib_values = lib.evaluate(x[:n_base]).raw_value
    both = np.isfinite(lib_values) & np.isfinite(base_values)
    diff = float(np.max(np.abs(lib_values[both] - np.asarray(base_values)[both]))) if both.any() else float("nan")
    rep.add(sec, f"baseline loop ({n_poses} poses/design)", f"{fmt_rate(base_rate)} designs/s, {fmt_rate(base_rate * n_poses)} poses/s",
            note=f"median of {n_base} designs (timed before and after the library), {base_per_design * 1e3:.0f} ms wall "
                 f"({base_cpu_per_design * 1e3:.0f} ms CPU) each, extrapolated per design to any batch")
    rep.add(sec, "baseline vs library, max |ΔGDI|", f"{diff:.1e} %", "≤ 1e-9 %", verdict(bool(diff <= 1e-9)),
            note=f"{int(both.sum())} designs")

    for n, r in reps.items():
        t, cpu, best = lib_timings[n]
        rate = n / t
        ratio = rate / base_rate
        cpu_ratio = base_cpu_per_design / (cpu / n)
        target, ok = ("≥ 20× baseline", bool(ratio >= 20)) if n == 200 else ("", None)
        rep.add(sec, f"library, batch of {n}", f"{fmt_rate(rate)} designs/s, {fmt_rate(rate * n_poses)} poses/s",
                note=f"{ratio:.1f}× baseline in wall time, {cpu_ratio:.1f}× in CPU time (all threads); "
                      f"median of {r}, {t * 1e3:.1f} ms per call (fastest {best * 1e3:.1f} ms: {n / best / base_rate:.1f}×)")
        if target:
            rep.add(sec, "batched (200) / baseline", f"{ratio:.1f}×", target, verdict(ok))
    # the same with one numba thread, in a fresh interpreter (NUMBA_NUM_THREADS is read at import)
    reps1 = 2 if quick else 5
    out, _wall, _rss, _tail = run_child(["throughput", str(CONFIGS / "hunt.yaml"), "0.03", "20240501", str(reps1)],
                                        env={"NUMBA_NUM_THREADS": "1"})
    if "error" not in out:
        for n in (1, 200):
            rate = out[f"rate_{n}"]
            rep.add(sec, f"library, batch of {n}, NUMBA_NUM_THREADS=1", f"{fmt_rate(rate)} designs/s, "
                    f"{fmt_rate(rate * n_poses)} poses/s", note=f"{rate / base_rate:.1f}× baseline; subprocess, {out['layer']} layer")
    reps_np = {1: 2, 20: 1} if quick else {1: 3, 20: 3, 200: 1}
    for n, r in reps_np.items():
        t, _, _ = median_time(lambda n=n: ref.evaluate(x[:n]), r, warmup=1 if n < 200 else 0)
        rate = n / t
        rep.add(sec, f"numpy reference path, batch of {n}", f"{fmt_rate(rate)} designs/s, {fmt_rate(rate * n_poses)} poses/s",
                note=f"{rate / base_rate:.1f}× baseline; median of {r}")


# -- 2. paper-size GA --------------------------------------------------------------------
def bench_ga(rep: Report, quick: bool) -> None:
    sec = "2 paper GA"
    gens_full = 400
    gens = 10 if quick else gens_full
    folder = Path(tempfile.mkdtemp(prefix="penalopt-bench-ga-"))
    try:
        overrides = ["optimizer.population=200", f"optimizer.max_generations={gens}", "optimizer.stall_generations=null",
                     "optimizer.max_evaluations=null"]
        warm_cache(CONFIGS / "hunt-ga.yaml", ["optimizer.max_generations=3"])
        out, wall, rss_children, tail = run_child(["study", str(CONFIGS / "hunt-ga.yaml"), str(folder), *overrides])
        if "error" in out:
            rep.add(sec, "paper-size GA", "failed", "≤ 40 s", "not met", note=out["error"][-300:])
            return
        journal_mb = sum(f.stat().st_size for f in folder.iterdir() if f.is_file()) / 1e6
        from benchmarks.cost_model import calls_per_infeasible

        calls_bad = calls_per_infeasible(folder)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    run_s = out["run_study_wall_s"]
    startup = wall - run_s
    if quick:
        scale = gens_full / gens
        est = startup + run_s * scale
        rep.add(sec, f"wall, 200 × {gens_full} generations", f"≈ {est:.0f} s (extrapolated)", "≤ 40 s", verdict(est <= 40),
                note=f"QUICK: ran {gens} generations ({out['n_evaluations']} designs, {out['model_calls']} model calls) "
                     f"in {run_s:.1f} s + {startup:.1f} s start-up, ×{scale:.0f}; the infeasible share (bisection cost) "
                     "changes over a run, so this is a rough figure")
    else:
        rep.add(sec, f"wall, 200 × {gens_full} generations", f"{wall:.1f} s", "≤ 40 s", verdict(wall <= 40),
                note=f"run_study {run_s:.1f} s + {startup:.1f} s interpreter/imports/setup; {out['n_evaluations']} designs, "
                     f"{out['model_calls']} model calls ({out['model_calls'] / run_s:.0f}/s), best GDI {out['best_value']:.2f} %")
    rep.add(sec, "best GDI", f"{out['best_value']:.2f} %", "" if quick else "≥ 58.0 %",
            "" if quick else verdict(out["best_value"] >= 58.0),
            note=f"model calls per infeasible design {calls_bad[0]:.2f} ({calls_bad[1]} infeasible evaluations)")
    # VmHWM, the child's own address space's peak: ru_maxrss (self or children) carries the size of
    # the process that forked the child over execve, i.e. this benchmark's own ~360 MB once the
    # throughput section has run (see _child._vm_hwm_kb)
    hwm_kb = out.get("vmhwm_kb")
    peak_mb = (hwm_kb if hwm_kb else rss_children) / 1024.0
    rep.add(sec, "peak memory (VmHWM of the child)" if hwm_kb else "peak memory (ru_maxrss of the child)",
            f"{peak_mb:.0f} MB", "≤ 250 MB", verdict(peak_mb <= 250),
            note=f"ru_maxrss as the child reports it {out['maxrss_self_kb'] / 1024:.0f} MB, which Linux carries over "
                 f"execve from the process that forked it (this benchmark: "
                 f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB); "
                 + (f"measured on {gens} generations; " if quick else "")
                 + f"journal on disk {journal_mb:.0f} MB")


# -- 3. scaling --------------------------------------------------------------------------
def bench_scaling(rep: Report, quick: bool) -> None:
    sec = "3 scaling"
    batch = 20 if quick else 50
    reps = 1 if quick else 3
    grids = (3, 5, 7, 9)
    sizes, times, cpus = [], [], []
    for grid in grids:
        study = hunt_study([f"mechanism.options.grid={grid}"])
        x = designs_near(study, batch, 0.03, seed=7)
        t, cpu, _ = median_time(lambda: study.mechanism.evaluate(x), reps)
        sizes.append(study.mechanism.workspace.n_poses)
        times.append(t)
        cpus.append(cpu)
    k = fit_exponent(sizes, times)
    rep.add(sec, "exponent in poses (grid 3, 5, 7, 9)", f"k = {k:.2f}", "≤ 1.1", verdict(k <= 1.1),
            note=f"HuntPlatform.evaluate, {batch} designs near G; poses {sizes}: "
                 + ", ".join(f"{t:.3g}" for t in times) + f" s wall; k from CPU time {fit_exponent(sizes, cpus):.2f}")
    study = hunt_study()
    pops = (20, 50, 100, 200, 400)
    x = designs_near(study, max(pops), 0.03, seed=11)
    study.objective(x[:2])
    measured = [median_time(lambda n=n: study.objective(x[:n]), reps, warmup=0) for n in pops]
    times, cpus = [m[0] for m in measured], [m[1] for m in measured]
    k = fit_exponent(pops, times)
    feasible = study.mechanism.evaluate(x).feasible
    rep.add(sec, "exponent in population (20 … 400)", f"k = {k:.2f}", "≤ 1.1", verdict(k <= 1.1),
            note=f"penalised objective (bisections included, {1 - feasible.mean():.0%} of the designs infeasible), "
                 "1125 poses, nested samples near G: " + ", ".join(f"{t:.3g}" for t in times)
                 + f" s wall, i.e. {times[0] / pops[0] * 1e3:.1f} → {times[-1] / pops[-1] * 1e3:.1f} ms per design; "
                 f"k from CPU time {fit_exponent(pops, cpus):.2f}")


# -- 4. ejector --------------------------------------------------------------------------
def bench_ejector(rep: Report, quick: bool) -> None:
    sec = "4 ejector"
    study = hunt_study(config="ejector-torque.yaml")
    rng = np.random.default_rng(3)
    n_batch = 1000
    x = study.x0 + 0.05 * (study.upper - study.lower) * rng.standard_normal((n_batch, study.x0.size))
    x = np.clip(x, study.lower, study.upper)
    objective = study.objective
    objective(x[:2])
    n_single = 50 if quick else 200

    def singles():
        for row in x[:n_single]:
            objective(row[None, :])

    t1, _, _ = median_time(singles, 2 if quick else 3)
    t2, _, _ = median_time(lambda: objective(x), 3 if quick else 7)
    b = objective(x)
    rep.add(sec, "penalised evaluations/s, one design per call", f"{fmt_rate(n_single / t1)} /s",
            note=f"{n_single} calls, {t1 / n_single * 1e6:.0f} µs each")
    rep.add(sec, f"penalised evaluations/s, batch of {n_batch}", f"{fmt_rate(n_batch / t2)} /s",
            note=f"{(n_batch / t2) / (n_single / t1):.1f}× one-at-a-time; {b.feasible.mean():.0%} feasible, "
                 f"{b.model_calls.mean():.2f} model calls per design")


# -- 5. peers ----------------------------------------------------------------------------
def bench_peers(rep: Report, quick: bool) -> None:
    sec = "5 peers"
    from penalopt.optimizers.base import Problem, Termination
    from penalopt.optimizers.genetic import Genetic, GeneticOptions

    study = hunt_study(config="hunt-ga.yaml")
    lower, upper = study.lower, study.upper
    span = upper - lower
    gens = 20 if quick else 200
    reps = 2 if quick else 3

    def trivial(designs):
        z = (np.asarray(designs) - lower) / span
        return np.sum((z - 0.5) ** 2, axis=1)

    def ours():
        problem = Problem(trivial, lower, upper, study.x0, Termination(max_generations=gens))
        Genetic(GeneticOptions(population=200, bits=32)).run(problem, np.random.default_rng(1))

    t_ours, _, _ = median_time(ours, reps, warmup=1)
    per_ours = t_ours / gens
    rep.add(sec, "our GA, overhead per generation", f"{per_ours * 1e3:.2f} ms",
            note=f"population 200, binary 32 bits × 10 = 320-bit chromosomes, trivial cost, {gens} generations, median of {reps}")
    try:
        import pymoo  # noqa: F401
    except ImportError:
        rep.add(sec, "pymoo GA, overhead per generation", "skipped", note="pip install pymoo")
    else:
        for label, per, info in _pymoo_overheads(lower.size, gens, reps):
            rep.add(sec, f"pymoo GA ({label}), overhead per generation", f"{per * 1e3:.2f} ms",
                    note=f"{info}; ours is {per / per_ours:.2f}× faster" if per >= per_ours else
                    f"{info}; ours is {per_ours / per:.2f}× slower")
    cap = 1000 if quick else 60000
    _es_to_target(rep, sec, cap)
    try:
        import cma  # noqa: F401
    except ImportError:
        rep.add(sec, f"CMA-ES, evaluations to GDI {TARGET_GDI} %", "skipped", note="pip install cma")
    else:
        _cma_to_target(rep, sec, cap)


def _pymoo_overheads(n_var: int, gens: int, reps: int):
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.core.problem import Problem as PymooProblem
    from pymoo.operators.crossover.pntx import TwoPointCrossover
    from pymoo.operators.mutation.bitflip import BitflipMutation
    from pymoo.operators.sampling.rnd import BinaryRandomSampling
    from pymoo.optimize import minimize

    bits = 32

    class Real(PymooProblem):
        def __init__(self):
            super().__init__(n_var=n_var, n_obj=1, xl=0.0, xu=1.0, elementwise=False)

        def _evaluate(self, x, out, *args, **kwargs):
            out["F"] = np.sum((x - 0.5) ** 2, axis=1)

    weights = 2.0 ** np.arange(bits - 1, -1, -1) / (2.0**bits - 1)

    class Binary(PymooProblem):
        def __init__(self):
            super().__init__(n_var=n_var * bits, n_obj=1, xl=0, xu=1, vtype=bool, elementwise=False)

        def _evaluate(self, x, out, *args, **kwargs):
            z = (np.asarray(x, float).reshape(len(x), n_var, bits) * weights).sum(axis=-1)
            out["F"] = np.sum((z - 0.5) ** 2, axis=1)

    runs = [
        ("real-coded, defaults", Real, lambda: GA(pop_size=200),
         "SBX + polynomial mutation, duplicate elimination on (pymoo's defaults)"),
        ("binary 320 bits", Binary,
         lambda: GA(pop_size=200, sampling=BinaryRandomSampling(), crossover=TwoPointCrossover(),
                    mutation=BitflipMutation(prob=1.0, prob_var=0.01), eliminate_duplicates=True),
         "two-point crossover, bit-flip 0.01, duplicate elimination on"),
        ("binary 320 bits, no dedup", Binary,
         lambda: GA(pop_size=200, sampling=BinaryRandomSampling(), crossover=TwoPointCrossover(),
                    mutation=BitflipMutation(prob=1.0, prob_var=0.01), eliminate_duplicates=False),
         "as above without duplicate elimination (closest to ours)"),
    ]
    out = []
    for label, cls, make, info in runs:
        def go(cls=cls, make=make):
            minimize(cls(), make(), ("n_gen", gens), seed=1, verbose=False)

        t, _, _ = median_time(go, reps, warmup=1)
        out.append((label, t / gens, f"pop 200, {info}, {gens} generations"))
    return out


def _es_to_target(rep: Report, sec: str, cap: int) -> None:
    from penalopt.study import run_study

    study = hunt_study(["optimizer.target=58.5", f"optimizer.max_evaluations={cap}", "optimizer.stall_generations=null",
                        "optimizer.max_generations=null"], config="hunt-es.yaml")
    folder = Path(tempfile.mkdtemp(prefix="penalopt-bench-es-"))
    try:
        t0 = time.perf_counter()
        result = run_study(study, folder, force=True)
        wall = time.perf_counter() - t0
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    reached = result.stop_reason == "target" and result.best_value >= TARGET_GDI
    s = result.summary
    measured = f"{result.n_evaluations} evaluations" if reached else f"not reached in {result.n_evaluations}"
    rep.add(sec, f"our ES (μ=20, λ=200), evaluations to GDI {TARGET_GDI} %", measured,
            note=f"from G, seed 1, cap {cap}; best {result.best_value:.3f} %; {s.get('model_calls')} model calls; "
                 f"{wall:.0f} s; first design ≥ target at evaluation {s.get('evaluations_to_best')}" if reached else
            f"from G, seed 1, cap {cap}; best {result.best_value:.3f} %; {s.get('model_calls')} model calls; {wall:.0f} s")


def _cma_to_target(rep: Report, sec: str, cap: int) -> None:
    from benchmarks.yardsticks import _to_target_cma

    reached, best, calls, wall, popsize = _to_target_cma(hunt_study(config="hunt-es.yaml"), 1, cap, None, bounds=True)
    measured = f"{reached} evaluations" if reached else f"not reached in {cap}"
    rep.add(sec, f"CMA-ES (pycma, popsize {popsize}), evaluations to GDI {TARGET_GDI} %", measured,
            note=f"from G, σ0 = 0.1 of each range, bounds by pycma's BoundTransform (so it never pays the penalty our "
                 f"ES pays: section 9 compares them with the same bound handling), cap {cap}; best {best:.3f} %; "
                 f"{calls} model calls; {wall:.0f} s")


# -- 6. sweep ----------------------------------------------------------------------------
SWEEP_YAML = """\
name: bench
base: {base}
output: {output}
executor: local
workers: {workers}
set: {set}
axes:
  seed: [1, 2, 3, 4, 5, 6, 7, 8]
"""


def _sweep_once(base: Path, workers: int, settings: dict, env: dict[str, str] | None = None) -> tuple[dict, float]:
    tmp = Path(tempfile.mkdtemp(prefix="penalopt-bench-sweep-"))
    try:
        path = tmp / "sweep.yaml"
        path.write_text(SWEEP_YAML.format(base=base, output=tmp / "out", workers=workers, set=json.dumps(settings)))
        out, wall, _rss, _tail = run_child(["sweep", str(path)], env=env)
        return out, wall
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _sweep_pair(rep: Report, sec: str, label: str, base: Path, settings: dict, target: bool,
                base_env: dict[str, str] | None = None) -> None:
    results = {}
    env = None
    for workers in (1, 2):
        out, wall = _sweep_once(base, workers, settings, base_env)
        omp_fork = "error" in out and "fork() called from a process already using GNU OpenMP" in out.get("stderr", "")
        if omp_fork:
            env = {"NUMBA_THREADING_LAYER": "workqueue"}
        if "error" in out:
            rep.add(sec, f"{label}, {workers} worker(s)", "FAILED", "≥ 1.7×" if target else "",
                    "not met" if target else "",
                    note=("worker killed: 'Terminating: fork() called from a process already using GNU OpenMP' — "
                          if omp_fork else "") + out["error"].splitlines()[-1][-160:])
            if env is None:
                return
            out, wall = _sweep_once(base, workers, settings, {**(base_env or {}), **env})
            if "error" in out:
                return
            rep.add(sec, f"{label}, {workers} worker(s), NUMBA_THREADING_LAYER=workqueue", f"{out['run_sweep_wall_s']:.1f} s",
                    note="rerun with the workaround, see observations")
        results[workers] = out
    w1, w2 = results[1]["run_sweep_wall_s"], results[2]["run_sweep_wall_s"]
    speedup = w1 / w2
    s1, s2 = sum(results[1]["point_wall_s"]), sum(results[2]["point_wall_s"])
    workaround = " (with NUMBA_THREADING_LAYER=workqueue)" if env else ""
    if base_env:
        workaround += " (" + ", ".join(f"{k}={v}" for k, v in base_env.items()) + " in the environment)"
    rep.add(sec, f"{label}: speed-up 2 workers / 1{workaround}", f"{speedup:.2f}×", "≥ 1.7×" if target else "",
            verdict(speedup >= 1.7) if target else "",
            note=f"run_sweep wall {w1:.1f} s → {w2:.1f} s; Σ run_study of the 8 points {s1:.1f} s → {s2:.1f} s "
                 f"(median {statistics.median(results[1]['point_wall_s']):.2f} → "
                 f"{statistics.median(results[2]['point_wall_s']):.2f} s); the rest is the pool's start-up "
                 f"(spawned interpreters importing penalopt) ≈ {w1 - s1:.1f} s / {w2 - s2 / 2:.1f} s")


def bench_sweep(rep: Report, quick: bool) -> None:
    sec = "6 sweep"
    gens = 20 if quick else 60  # ~1 s (quick) or ~2-3 s per point; shorter points measure the pool's start-up
    _sweep_pair(rep, sec, f"ejector-torque ES (λ 200, {gens} generations)", CONFIGS / "ejector-torque-es.yaml",
                {"optimizer.max_generations": gens, "optimizer.stall_generations": None}, target=True)
    if quick:
        return
    hunt = {"optimizer.parents": 5, "optimizer.offspring": 20, "optimizer.max_generations": 6,
            "optimizer.stall_generations": None}
    _sweep_pair(rep, sec, "Hunt ES (μ 5, λ 20, 6 generations)", CONFIGS / "hunt-es.yaml", hunt, target=False)
    # the same with one numba thread per point in both runs: the process-level speed-up alone
    # (without it, one worker's point may use every core through numba's threads)
    _sweep_pair(rep, sec, "Hunt ES (μ 5, λ 20, 6 generations)", CONFIGS / "hunt-es.yaml", hunt, target=False,
                base_env={"NUMBA_NUM_THREADS": "1"})


# -- 13. start-up of the command line -------------------------------------------------------
STARTUP_TARGET_S = 0.3
HEAVY = ("scipy", "pandas", "numba", "cma", "matplotlib", "dask")


def _startup_wall(cmd: list[str], env: dict[str, str] | None = None, repeats: int = 5) -> tuple[float, float, float, str]:
    """(median wall, fastest wall, median CPU) seconds of a fresh process running ``cmd``, after one
    unclocked run (which also writes the bytecode caches); its stdout."""
    env = {k: v for k, v in {**os.environ, **(env or {})}.items() if k != "PYTHONDONTWRITEBYTECODE"}
    walls, cpus, out = [], [], ""
    for i in range(repeats + 1):
        r0, t0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120, cwd=ROOT)
        wall, r1 = time.perf_counter() - t0, resource.getrusage(resource.RUSAGE_CHILDREN)
        if i:
            walls.append(wall)
            cpus.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
        out = done.stdout
    return statistics.median(walls), min(walls), statistics.median(cpus), out


def bench_startup(rep: Report, quick: bool) -> None:
    sec = "13 startup"
    script = Path(sys.executable).parent / "penalopt"
    cli = [str(script)] if script.is_file() else [sys.executable, "-m", "penalopt_cli.app"]
    floor, _, cpu, _ = _startup_wall([sys.executable, "-c", "pass"])
    rep.add(sec, "interpreter alone (python -c pass)", f"{floor:.3f} s",
            note=f"median of 5, CPU {cpu:.3f} s: the floor under every row below")
    probe = ("import sys, penalopt_cli.app; "
             f"print(','.join(m for m in {HEAVY!r} if m in sys.modules) or 'none')")
    t, fast, cpu, heavy = _startup_wall([sys.executable, "-c", probe])
    rep.add(sec, "import penalopt_cli.app", f"{t:.3f} s",
            note=f"fastest {fast:.3f} s, CPU {cpu:.3f} s; heavy libraries loaded: {heavy.strip()}")
    with tempfile.TemporaryDirectory() as tmp:
        import yaml

        data = yaml.safe_load((CONFIGS / "ejector-torque.yaml").read_text(encoding="utf-8"))
        data["penalty"]["extension"] = "linaer"  # refused by the schema, before a mechanism is built
        bad = Path(tmp) / "study.yaml"
        bad.write_text(yaml.safe_dump(data), encoding="utf-8")
        cases = [
            ("penalopt --help", cli + ["--help"], None),
            ("shell completion (penalopt init <Tab>)", cli,
             {"_PENALOPT_COMPLETE": "complete_bash", "COMP_WORDS": "penalopt init ", "COMP_CWORD": "2"}),
            ("penalopt validate, a schema error", cli + ["validate", str(bad)], None),
        ]
        for label, cmd, env in cases:
            t, fast, cpu, _ = _startup_wall(cmd, env)
            rep.add(sec, label, f"{t:.3f} s", f"≤ {STARTUP_TARGET_S} s", verdict(t <= STARTUP_TARGET_S),
                    note=f"median of 5 fresh processes, fastest {fast:.3f} s; CPU (user + system) {cpu:.3f} s")


# -- 14. parallel robots ------------------------------------------------------------------
PARALLEL_STUDIES = ("rpr3.yaml", "delta.yaml", "gough-stewart.yaml")  # the workspace-protocol robots' studies (docs/parallel.md)


def bench_parallel(rep: Report, quick: bool) -> None:
    """Each parallel robot's study on the compiled engine: the run's evaluations/s, and a batch's."""
    from penalopt.study import run_study

    sec = "14 parallel"
    repeats = 3 if quick else 5
    for config in PARALLEL_STUDIES:
        name = Path(config).stem
        warm_cache(CONFIGS / config, ["optimizer.max_evaluations=20"])  # the kernel compiled or loaded once
        budget = ["optimizer.max_evaluations=300"] if quick else []
        rates, calls = [], []
        for _ in range(repeats):
            res = run_study(hunt_study(budget, config=config), write=False)
            rates.append(res.n_evaluations / res.wall_time_s)
            calls.append(res.model_calls / res.wall_time_s)
        n = res.n_evaluations
        rep.add(sec, f"{name}: evaluations/s, `penalopt run configs/{config}`", f"{fmt_rate(statistics.median(rates))} /s",
                note=f"median of {repeats} runs of {n} evaluations (range {fmt_rate(min(rates))}–{fmt_rate(max(rates))}); "
                     f"{fmt_rate(statistics.median(calls))} model calls/s, border searches included")
        study = hunt_study(config=config)
        x = designs_near(study, 200, 0.15, seed=4)
        study.objective(x[:2])
        t, _, _ = median_time(lambda: study.objective(x), repeats)
        b = study.objective(x)
        rep.add(sec, f"{name}: penalised evaluations/s, batch of 200 near G", f"{fmt_rate(200 / t)} /s",
                note=f"median of {repeats}; {b.feasible.mean():.0%} feasible, {b.model_calls.mean():.2f} model calls "
                     f"per design, {study.mechanism.u.shape[0]} poses each")


from benchmarks.cost_model import bench_border, bench_costmodel, bench_mainjob  # noqa: E402

BENCHES = {"throughput": bench_throughput, "ga": bench_ga, "mainjob": bench_mainjob, "costmodel": bench_costmodel,
           "scaling": bench_scaling, "ejector": bench_ejector, "peers": bench_peers, "sweep": bench_sweep,
           "protocol": bench_protocol, "border": bench_border, "startup": bench_startup,
           "engine": bench_engine, "workspace": bench_workspace, "parallel": bench_parallel}


def _register_yardsticks() -> None:
    from benchmarks import yardsticks

    BENCHES.update(yardstick=yardsticks.bench_yardstick, cma=yardsticks.bench_cma)


_register_yardsticks()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="reduced budgets (about a minute or two); some figures extrapolated")
    parser.add_argument("--only", default=",".join(SECTIONS), help=f"comma-separated sections: {', '.join(SECTIONS)}")
    parser.add_argument("--markdown", metavar="FILE", help="also write the table as markdown to FILE")
    args = parser.parse_args(argv)
    only = [s.strip() for s in args.only.split(",") if s.strip()]
    unknown = [s for s in only if s not in BENCHES]
    if unknown:
        parser.error(f"unknown section(s) {unknown}; choose from {', '.join(SECTIONS)}")
    rep = Report()
    rep.facts = machine_facts(args.quick)
    t_all = time.perf_counter()
    for name in SECTIONS:
        if name not in only:
            continue
        load0 = load_text()
        print(f"== {name} (load {load0})", flush=True)
        t0 = time.perf_counter()
        try:
            BENCHES[name](rep, args.quick)
        except Exception as exc:  # a failing section is a figure too: say so and go on
            rep.add(name, "section failed", f"{type(exc).__name__}", note=str(exc)[:300])
        rep.facts.append((f"load before {name}", f"{load0} (section took {time.perf_counter() - t0:.0f} s)"))
    rep.facts.append(("load average at end", load_text()))
    rep.facts.append(("benchmark wall time", f"{time.perf_counter() - t_all:.0f} s"))
    print()
    print(rep.text())
    if args.markdown:
        Path(args.markdown).write_text(rep.markdown(), encoding="utf-8")
        print(f"\nmarkdown table written to {args.markdown}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
