"""Cost model of one Hunt pose and the main job: how far the measured times are from the limit.

Section ``costmodel`` of benchmarks/run.py:

- per pose and thread, the measured time of each stage of the compiled kernel: the closure
  (closed form alone, then Newton–Raphson continued from the parent pose, the six legs in
  lockstep), and the value (inverse Jacobian rows, normalisation by LC, M Mᵀ, the extreme
  eigenvalues: Householder tridiagonalisation and Laguerre's method from both ends), the
  eigenvalues also alone, on 20 000 matrices of the same kind;
- the floating-point operations each stage needs (counted from the kernel's code, below);
- the machine's measured peak for this kind of arithmetic: scalar (not vectorised) multiply-adds
  in independent chains, per thread (an upper bound: the kernel also needs square roots and
  divisions, which cost several multiply-adds each);
- limit = operations / (peak × threads); "x % of the limit" = limit time / measured time.

Section ``mainjob``: `penalopt run configs/hunt.yaml` (20 000 simplex evaluations) in a fresh
interpreter: wall time, time to 58.5 %, final GDI, model calls per infeasible design, and its
"x % of the limit". The paper-size GA's "x % of the limit" is printed in the ``ga`` section when
both run (run.py hands the GA's figures here).
"""

from __future__ import annotations

import dataclasses
import math
import statistics
import time

import numpy as np

# Operations per pose, counted from hunt_kernel.py (a multiply-add counts 2, sqrt/division 1 each,
# cos/sin ~ 20 each as libm polynomials): per leg, r = R p 15, d 6, (du, dw) 10, |d|² 5, k 4,
# ρ 4, (cos a, sin a, k/ρ) 3, cos²γ 4, the closed-form (cos x, sin x) 4, (cos φ, sin φ) 6,
# s = d − c 12, |s| and |cos γ| 8: ≈ 80 × 6 legs.
OPS_CLOSED_FORM = 6 * 80
# Newton–Raphson: per update and leg the residual 4, the step 3, cos and sin of it 40, the
# rotation of (cos x, sin x) 6: ≈ 53; the six legs are updated in lockstep (one round updates
# every unfinished leg, so the six chains overlap); the median pose of the default workspace
# takes 3.5 updates per leg after the continuation (measured: nr_iterations / poses near G).
OPS_NEWTON_PER_UPDATE = 6 * 53
# the value: rows [s/LC, r × s]/t 6 × 17, M Mᵀ 21 × 11; the extreme eigenvalues: Householder
# tridiagonalisation of a 6×6 ≈ 4n³/3 = 288, scaling and the split test ≈ 40, then Laguerre's
# method from both ends: per step and end the recurrences for p, p′, p″ 5 × 13 + 3 and the
# correction 17 (one square root, two divisions) ≈ 85, four steps per end at the median pose
# (the root-free QL fallback, for split or clustered spectra, is rare: not counted)
OPS_ROWS = 6 * 17 + 21 * 11
LAGUERRE_STEPS_PER_END = 4
OPS_EIG = 288 + 40 + 2 * LAGUERRE_STEPS_PER_END * 85

def _peak_kernel():
    from numba import njit

    @njit(cache=True, nogil=True)
    def chains(n, a):  # 8 independent scalar multiply-add chains: enough to fill the FMA pipelines
        x0, x1, x2, x3, x4, x5, x6, x7 = a, a + 0.1, a + 0.2, a + 0.3, a + 0.4, a + 0.5, a + 0.6, a + 0.7
        for _ in range(n):
            x0 = x0 * 0.999 + 0.001
            x1 = x1 * 0.999 + 0.001
            x2 = x2 * 0.999 + 0.001
            x3 = x3 * 0.999 + 0.001
            x4 = x4 * 0.999 + 0.001
            x5 = x5 * 0.999 + 0.001
            x6 = x6 * 0.999 + 0.001
            x7 = x7 * 0.999 + 0.001
        return x0 + x1 + x2 + x3 + x4 + x5 + x6 + x7

    return chains


def measured_peak(repeats: int = 5) -> tuple[float, str]:
    """Operations per second of one thread on scalar arithmetic of the kernel's kind."""
    chains = _peak_kernel()
    n = 2_000_000
    chains(10, 1.0)
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        chains(n, 1.0)
        walls.append(time.perf_counter() - t0)
    ops = n * 16  # eight multiply-adds
    rate = ops / statistics.median(walls)
    return rate, (f"8 independent scalar multiply-add chains (no SIMD: the kernel's arithmetic is scalar), "
                  f"median of {repeats}; the kernel's square roots, divisions and libm calls cost more than 2 each")


def stage_times(repeats: int = 5) -> dict[str, float]:
    """Seconds per pose and thread of each stage (NUMBA_NUM_THREADS is honoured by the caller)."""
    from penalopt.mechanisms.base import AssemblySettings
    from penalopt.mechanisms.hunt import HuntPlatform
    from penalopt.mechanisms.hunt_kernel import _sym_eig_extremes

    g = np.array([300.0, 200, 200, 100, 100, 50, 10, 10, 10, 0.01])
    rng = np.random.default_rng(20240501)
    x = g * (1.0 + 0.03 * rng.standard_normal((64, g.size)))
    newton = HuntPlatform("gdi", AssemblySettings(eps={"det": 1e-3}))
    closed = HuntPlatform("gdi", AssemblySettings(eps={"det": 1e-3}), {"solver": "closed_form"})
    poses = newton.workspace.n_poses
    x = x[newton.evaluate(x).feasible]  # feasible designs: every pose is solved

    def per_pose(fn) -> float:
        fn()
        walls = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            walls.append(time.perf_counter() - t0)
        return statistics.median(walls) / (len(x) * poses)

    t_cf = per_pose(lambda: closed.evaluate(x, need_value=False))
    t_nr = per_pose(lambda: newton.evaluate(x, need_value=False))
    t_full = per_pose(lambda: newton.evaluate(x, need_value=True))
    updates = float(np.median(newton.evaluate(x, need_value=False).nr_iterations)) / poses

    from numba import njit

    @njit(cache=True)
    def eig_many(mats):
        z = np.empty((6, 6))
        d = np.empty(6)
        e = np.empty(6)
        acc = 0.0
        for k in range(mats.shape[0]):
            z[:, :] = mats[k]
            lo, hi = _sym_eig_extremes(z, d, e)
            acc += lo / hi
        return acc

    a = rng.standard_normal((20000, 6, 6))
    mats = np.einsum("kij,klj->kil", a, a) + 0.5 * np.eye(6)
    eig_many(mats[:10])
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        eig_many(mats)
        walls.append(time.perf_counter() - t0)
    t_eig = statistics.median(walls) / len(mats)
    return {"closed_form": t_cf, "newton": t_nr, "value": t_full - t_nr, "eig": t_eig, "updates_per_pose": updates,
            "n_designs": len(x), "poses": poses}


def ops_per_pose(updates_per_pose: float) -> dict[str, float]:
    closure = OPS_CLOSED_FORM + updates_per_pose * OPS_NEWTON_PER_UPDATE
    return {"closure": closure, "rows": OPS_ROWS, "eig": OPS_EIG, "value": OPS_ROWS + OPS_EIG,
            "pose": closure + OPS_ROWS + OPS_EIG}


def _interpret(rep, sec, label, wall_s, work_ops, peak, threads, how):
    limit = work_ops / (peak * threads)
    rep.add(sec, f"{label}: % of the limit", f"{100.0 * limit / wall_s:.0f} %",
            note=f"limit {limit:.1f} s = {work_ops:.3g} operations / ({peak / 1e9:.2f} G/s × {threads} threads); "
                 f"measured {wall_s:.1f} s; {how}")


def bench_costmodel(rep, quick: bool) -> None:
    import numba

    sec = "11 cost model"
    peak, how = measured_peak(3 if quick else 7)
    st = stage_times(2 if quick else 5)
    ops = ops_per_pose(st["updates_per_pose"])
    threads = numba.get_num_threads()
    rep.add(sec, "peak, scalar arithmetic of the kernel's kind", f"{peak / 1e9:.2f} G op/s per thread", note=how)
    # (label, seconds per pose, operations, threads the time was measured with): the first three are
    # wall time per pose of a batch on all threads, so they compare with the peak of all threads
    rows = [
        ("closure, closed form", st["closed_form"], OPS_CLOSED_FORM, threads),
        (f"closure, Newton–Raphson, legs in lockstep ({st['updates_per_pose']:.1f} updates per pose)", st["newton"],
         ops["closure"], threads),
        ("value: Jacobian rows, LC, M Mᵀ, extreme eigenvalues", st["value"], ops["value"], threads),
        ("of which the extreme eigenvalues: Householder + Laguerre (20 000 matrices alone, one thread)", st["eig"],
         OPS_EIG, 1),
    ]
    for label, t, n_ops, n_threads in rows:
        where = (f"wall per pose and design of a batch of {st['n_designs']} on {n_threads} thread(s)" if n_threads > 1
                 else "one thread")
        rep.add(sec, f"per pose: {label}", f"{t * 1e6:.3f} µs",
                note=f"{n_ops:.0f} operations: {n_ops / t / 1e9:.2f} G op/s, {100 * n_ops / t / (peak * n_threads):.0f} % "
                     f"of the peak of {n_threads} thread(s); {where}")
    pose_ops = ops["pose"]
    rep.add(sec, "operations per pose (closure + value)", f"{pose_ops:.0f}",
            note="counted from the kernel's code (benchmarks/cost_model.py)")
    # the paper-size GA, when the ga section ran before: its irreducible work is one value per design
    for row in rep.rows:
        if row.section == "2 paper GA" and row.figure.startswith("wall, 200 × 400") and "extrapolated" not in row.measured:
            wall = float(row.measured.split()[0].lstrip("≈"))
            _interpret(rep, sec, "paper-size GA", wall, 80000 * st["poses"] * pose_ops, peak, 2,
                       "irreducible work: 80 000 values of 1125 poses, no border search")
    if _MAINJOB:
        _interpret(rep, sec, "main job (hunt.yaml)", _MAINJOB["wall_s"], _MAINJOB["value_calls"] * st["poses"] * pose_ops,
                   peak, 2, f"irreducible work: {_MAINJOB['value_calls']} values of 1125 poses (one per evaluation "
                   "and one per border point)")


_MAINJOB: dict[str, float] = {}


def bench_mainjob(rep, quick: bool) -> None:
    """`penalopt run configs/hunt.yaml` (20 000 simplex evaluations) end to end in a fresh interpreter."""
    import shutil
    import tempfile
    from pathlib import Path

    import pandas as pd

    from benchmarks.common import CONFIGS, run_child, verdict, warm_cache

    sec = "10 main job"
    evals = 2000 if quick else 20000
    warm_cache(CONFIGS / "hunt.yaml", ["optimizer.max_evaluations=300"])
    folder = Path(tempfile.mkdtemp(prefix="penalopt-bench-main-"))
    try:
        out, wall, _rss, _tail = run_child(["study", str(CONFIGS / "hunt.yaml"), str(folder),
                                            f"optimizer.max_evaluations={evals}"])
        if "error" in out:
            rep.add(sec, "main job", "failed", note=out["error"][-300:])
            return
        history = pd.read_csv(folder / "history.csv")
        n_evals = sum(1 for _ in open(folder / "evaluations.csv", encoding="utf-8")) - 1
        calls, n_bad = calls_per_infeasible(folder)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    run_s = out["run_study_wall_s"]
    reached = history[history["best_value"] >= 58.5]
    t_target = float(reached["wall_s"].iloc[0]) if len(reached) else math.nan
    scale = 20000 / evals
    tag = f" (QUICK: {evals} evaluations × {scale:.0f})" if quick else ""
    rep.add(sec, "wall, 20 000 evaluations" + tag, f"{run_s * scale:.1f} s", "≤ 30 s", verdict(run_s * scale <= 30),
            note=f"run_study {run_s:.1f} s + {wall - run_s:.1f} s interpreter/imports; {out['model_calls']} model calls")
    rep.add(sec, "wall to GDI ≥ 58.5 %", f"{t_target:.1f} s" if math.isfinite(t_target) else "not reached",
            "≤ 10 s", verdict(math.isfinite(t_target) and t_target <= 10))
    best = out["best_value"]
    rep.add(sec, "final GDI", f"{best:.4f} %", "58.7153 % ± 0.01 %" if not quick else "",
            verdict(abs(best - 58.7153) <= 0.01) if not quick else "")
    rep.add(sec, "model calls per infeasible design", f"{calls:.2f}", note=f"{n_bad} infeasible evaluations")
    _MAINJOB.update(wall_s=run_s * scale, value_calls=int(round((n_evals + n_bad) * scale)))


def ga_border_run(generations: int, cheap: bool) -> dict:
    """The paper GA (configs/hunt-ga.yaml, 200 designs) for ``generations`` generations in this
    process, with the border search on the mechanism's cheap margin (``cheap``) or on model calls
    alone (the mechanism's ``margin`` hidden: the search as it was before the cheap margin).
    Returns wall time, model and margin-only calls per infeasible design, best GDI."""
    from penalopt.api import study_from
    from penalopt.study import check_reference, run_study

    from benchmarks.common import CONFIGS

    study = study_from(CONFIGS / "hunt-ga.yaml", overrides=[
        "optimizer.population=200", f"optimizer.max_generations={generations}", "optimizer.stall_generations=null",
        "optimizer.max_evaluations=null"])
    mech = study.mechanism
    margin_rows = [0, 0]  # rows asked of all poses, rows asked of one pose
    if cheap:
        inner = mech.margin

        def counted(designs, at=None):
            margin_rows[at is not None] += len(designs)
            return inner(designs, at=at)

        mech.margin = counted
    else:  # the capability switched off on this instance: the search no longer asks the margin
        mech.capabilities = dataclasses.replace(mech.capabilities, margin=False, margin_at=False)
    check_reference(study)
    t0 = time.perf_counter()
    result = run_study(study, None, write=False)
    wall = time.perf_counter() - t0
    ev = result.evaluations
    bad = ev[~ev["feasible"].astype(bool)]
    calls = bad["model_calls"].to_numpy()
    return {"wall_s": wall, "calls": float(calls.mean()), "p10": float(np.percentile(calls, 10)),
            "p90": float(np.percentile(calls, 90)), "n_bad": len(bad), "n": len(ev),
            "model_calls": int(ev["model_calls"].sum()), "margin_per_bad": margin_rows[0] / max(1, len(bad)),
            "pose_margin_per_bad": margin_rows[1] / max(1, len(bad)),
            "best": float(result.best_value)}


def bench_border(rep, quick: bool) -> None:
    """The border search on the paper GA, model calls alone beside the cheap-margin search, one run."""
    from benchmarks.common import verdict

    sec = "12 border search"
    gens = 8 if quick else 60
    repeats = 1 if quick else 3
    ga_border_run(1, True)  # compile and load the kernels outside the timings
    variants = (("model calls alone", False), ("cheap margin, verified", True))
    runs: dict[str, dict] = {}
    walls: dict[str, list[float]] = {label: [] for label, _ in variants}
    for k in range(repeats):  # alternated, A B B A …, so that a change of load hits both
        for label, cheap in (variants if k % 2 == 0 else variants[::-1]):
            runs[label] = ga_border_run(gens, cheap)  # the same calls every time (same seed)
            walls[label].append(runs[label]["wall_s"])
    for label, _ in variants:
        r = runs[label]
        rep.add(sec, f"GA {gens} generations, {label}: model calls per infeasible design",
                f"{r['calls']:.2f}", note=f"10th–90th percentile {r['p10']:.0f}–{r['p90']:.0f}; {r['n_bad']} of "
                f"{r['n']} designs infeasible; margin passes over all poses per infeasible design {r['margin_per_bad']:.1f} "
                f"(and {r['pose_margin_per_bad']:.1f} of one pose)")
        rep.add(sec, f"GA {gens} generations, {label}: wall", f"{statistics.median(walls[label]):.1f} s",
                note=f"median of {repeats} ({', '.join(f'{w:.1f}' for w in walls[label])}); {r['model_calls']} model "
                     f"calls, best GDI {r['best']:.4f} %")
    before, after = runs["model calls alone"], runs["cheap margin, verified"]
    ratio = statistics.median(walls["cheap margin, verified"]) / statistics.median(walls["model calls alone"])
    rep.add(sec, "GA wall, cheap margin / model calls alone", f"{ratio:.2f}×", "< 1", verdict(ratio < 1),
            note=f"model calls per infeasible design {before['calls']:.2f} → {after['calls']:.2f}")


def calls_per_infeasible(folder) -> tuple[float, int]:
    """Mean model calls per infeasible evaluation of a run folder's journal, and how many there were."""
    import pandas as pd

    journal = pd.read_csv(folder / "evaluations.csv", usecols=["feasible", "model_calls"])
    bad = journal[~journal["feasible"].astype(bool)]
    return (float(bad["model_calls"].mean()) if len(bad) else math.nan), len(bad)
