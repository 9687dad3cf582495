"""Honest yardsticks: what a competent numpy user would write, and a like-for-like CMA-ES comparison.

Two sections of ``benchmarks/run.py``:

yardstick
    The Hunt GDI of one design, vectorised with numpy the way a careful user writes it from
    docs/hunt.md: the closed-form closure of all poses and all six legs at once and one batched
    SVD of the (poses, 6, 6) Jacobians (``gdi_vectorised``; it imports nothing from penalopt).
    It is timed side by side with the per-pose loop of baseline.py and with the library
    (batch of 200, with all its threads and with one), in rounds that interleave all of them,
    and every ratio is given in wall time and per thread (CPU time of the process, all threads
    summed), as the median and the range over the rounds. The speed target (≥ 20×) is judged
    per thread against the vectorised baseline, and "met" only if every round meets it.

cma
    Evaluations to GDI 58.5 % from G for our ES (μ 20, λ 200) and pycma's CMA-ES (its default
    population and λ = 200), with the same bound handling for all: no bound handling inside the
    optimiser, designs outside the box go through the penalised objective like any other
    infeasible design. The same harness calls ``study.objective`` for both, several seeds each.
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np

from benchmarks import baseline

TARGET_SPEEDUP = 20.0


# -- the vectorised numpy baseline ----------------------------------------------------------
def pose_arrays(pose_list) -> tuple[np.ndarray, np.ndarray]:
    """(offsets (P, 3), rotations (P, 3, 3)) from baseline.poses()."""
    offsets = np.array([o for o, _ in pose_list], dtype=float)
    rots = np.array([r for _, r in pose_list], dtype=float)
    return offsets, rots


def leg_arrays(design) -> tuple[np.ndarray, ...]:
    """Pivot A, axis e, crank-plane û, ŵ and platform joint p of the six legs, each (6, 3)."""
    legs = baseline.legs(design)  # six legs: cheap, once per design
    return tuple(np.array([leg[i] for leg in legs], dtype=float) for i in range(5))


def gdi_vectorised(design, offsets: np.ndarray, rots: np.ndarray, eps_det: float = 1e-3) -> tuple[float, bool]:
    """(GDI in %, feasible) of one design: every pose and leg at once, one batched SVD."""
    zc, li, ls, lc = float(design[0]), float(design[1]), float(design[2]), float(design[9])
    a, e, u, w, p = leg_arrays(design)
    rv = np.einsum("kab,lb->kla", rots, p)  # (P, 6, 3) platform joints rotated
    pt = rv + offsets[:, None, :]
    pt[..., 2] += zc
    d = pt - a
    du = np.einsum("kla,la->kl", d, u)
    dw = np.einsum("kla,la->kl", d, w)
    kk = (np.einsum("kla,kla->kl", d, d) + li * li - ls * ls) / (2.0 * li)
    rho = np.hypot(du, dw)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = kk / rho
    if not np.all(np.abs(ratio) <= 1.0):
        return math.nan, False
    phi = np.arctan2(dw, du) + np.arccos(ratio)  # knee-out closure
    c = li * (np.cos(phi)[..., None] * u + np.sin(phi)[..., None] * w)
    s = d - c
    ec = np.cross(e, c)
    tr = np.einsum("kla,kla->kl", s, ec)
    det = np.prod(np.abs(tr) / (np.linalg.norm(s, axis=-1) * np.linalg.norm(ec, axis=-1)), axis=1)
    m = np.concatenate([s / (tr[..., None] * lc), np.cross(rv, s) / tr[..., None]], axis=-1)  # (P, 6, 6)
    sv = np.linalg.svd(m, compute_uv=False)
    return 100.0 * float(np.mean(sv[:, -1] / sv[:, 0])), bool(np.all(det >= eps_det))


def gdi(designs, cube_side_mm=60.0, grid=5, orientations_deg=(-15.0, 0.0, 15.0), eps_det=1e-3):
    """GDI (%) and feasibility of each row, one design after the other (each one vectorised)."""
    offsets, rots = pose_arrays(baseline.poses(cube_side_mm, grid, orientations_deg))
    designs = np.atleast_2d(np.asarray(designs, dtype=float))
    out = np.empty(len(designs))
    ok = np.empty(len(designs), dtype=bool)
    for n, x in enumerate(designs):
        out[n], ok[n] = gdi_vectorised(x, offsets, rots, eps_det)
    return out, ok


# -- timing ---------------------------------------------------------------------------------
def _per_design(fn, rows) -> tuple[float, float]:
    """(wall s, CPU s) per design of fn over rows, one call per row."""
    c0, t0 = time.process_time(), time.perf_counter()
    for row in rows:
        fn(row)
    n = len(rows)
    return (time.perf_counter() - t0) / n, (time.process_time() - c0) / n


def _spread(values) -> str:
    return f"{statistics.median(values):.1f}× (range {min(values):.1f}–{max(values):.1f}× over {len(values)} rounds)"


def bench_yardstick(rep, quick: bool) -> None:
    import numba

    from benchmarks.common import designs_near, fmt_rate, hunt_study, verdict
    from penalopt.mechanisms.base import AssemblySettings
    from penalopt.mechanisms.hunt import HuntPlatform

    sec = "8 yardstick"
    study = hunt_study()
    x = designs_near(study, 200, 0.03, seed=20240501)
    lib = HuntPlatform("gdi", AssemblySettings())
    options = dict(lib.options)
    pose_list = baseline.poses(float(options["cube_side_mm"]), int(options["grid"]), tuple(options["orientations_deg"]))
    offsets, rots = pose_arrays(pose_list)
    n_poses = len(pose_list)
    eps = lib.eps["det"]

    # the two baselines and the library agree before anything is timed
    check = x[:6]
    vec = np.array([gdi_vectorised(r, offsets, rots, eps)[0] for r in check])
    loop = np.array([baseline.gdi_one(r, pose_list, eps)[0] for r in check])
    libv = lib.evaluate(check).raw_value
    both = np.isfinite(vec) & np.isfinite(loop) & np.isfinite(libv)
    diff = max(float(np.max(np.abs(vec[both] - loop[both]))), float(np.max(np.abs(vec[both] - libv[both]))))
    rep.add(sec, "vectorised numpy vs loop and library, max |ΔGDI|", f"{diff:.1e} %", "≤ 1e-9 %",
            verdict(bool(diff <= 1e-9)), note=f"{int(both.sum())} designs near G")

    rounds = 3 if quick else 7
    n_loop = 2 if quick else 3
    n_vec = 10 if quick else 30
    threads = numba.get_num_threads()
    lib.evaluate(x[:4])  # compiled kernels loaded
    rec = {k: [] for k in ("loop", "vec", "lib", "lib1")}
    for r in range(rounds):
        # interleaved, so that every figure sees the same (shared, noisy) machine
        rec["loop"].append(_per_design(lambda row: baseline.gdi_one(row, pose_list, eps), x[r * n_loop:(r + 1) * n_loop]))
        rec["vec"].append(_per_design(lambda row: gdi_vectorised(row, offsets, rots, eps), x[:n_vec]))
        c0, t0 = time.process_time(), time.perf_counter()
        lib.evaluate(x)
        rec["lib"].append(((time.perf_counter() - t0) / len(x), (time.process_time() - c0) / len(x)))
        numba.set_num_threads(1)
        try:
            c0, t0 = time.process_time(), time.perf_counter()
            lib.evaluate(x)
            rec["lib1"].append(((time.perf_counter() - t0) / len(x), (time.process_time() - c0) / len(x)))
        finally:
            numba.set_num_threads(threads)

    def med(key, i):
        return statistics.median(v[i] for v in rec[key])

    labels = {"loop": "per-pose loop (baseline.py)", "vec": "vectorised numpy, one design per call",
              "lib": f"library, batch of 200, {threads} threads", "lib1": "library, batch of 200, 1 thread"}
    for key, label in labels.items():
        wall, cpu = med(key, 0), med(key, 1)
        rep.add(sec, label, f"{fmt_rate(1 / wall)} designs/s, {fmt_rate(n_poses / wall)} poses/s",
                note=f"{wall * 1e3:.2f} ms wall, {cpu * 1e3:.2f} ms CPU per design (median of {rounds} rounds)")
    ratios = {
        "vectorised / loop, wall": [lo[0] / v[0] for lo, v in zip(rec["loop"], rec["vec"])],
        "library (200, all threads) / loop, wall": [lo[0] / b[0] for lo, b in zip(rec["loop"], rec["lib"])],
        "library (200, all threads) / vectorised, wall": [v[0] / b[0] for v, b in zip(rec["vec"], rec["lib"])],
        "library (200) / vectorised, per thread (CPU time)": [v[1] / b[1] for v, b in zip(rec["vec"], rec["lib"])],
        "library (200, 1 thread) / vectorised, wall": [v[0] / b[0] for v, b in zip(rec["vec"], rec["lib1"])],
    }
    for label, values in ratios.items():
        judged = label == "library (200) / vectorised, per thread (CPU time)"
        rep.add(sec, label, _spread(values), f"≥ {TARGET_SPEEDUP:.0f}× in every round" if judged else "",
                verdict(min(values) >= TARGET_SPEEDUP) if judged else "",
                note="the speed target, judged per thread against the competent baseline" if judged else "")


# -- CMA-ES against our ES, same bound handling -----------------------------------------------
TARGET_GDI = 58.5


def _to_target_es(study, seed: int, cap: int) -> tuple[int | None, float, int, float]:
    from penalopt.optimizers.base import Problem, Termination
    from penalopt.optimizers.evolution import Evolution

    calls = {"n": 0}

    def cost(designs):
        batch = study.objective(designs)
        calls["n"] += int(batch.model_calls.sum())
        return batch.cost

    # the Hunt objective is maximised: cost = −GDI, the target −58.5 in cost
    p = Problem(cost, study.lower, study.upper, study.objective.reference,
                Termination(max_evaluations=cap, target=-TARGET_GDI), sense=1.0)
    t0 = time.perf_counter()
    Evolution(study.optimizer_options).run(p, np.random.default_rng(seed))
    wall = time.perf_counter() - t0
    best = -p.best_cost
    return (p.n_evaluations if best >= TARGET_GDI else None), best, calls["n"], wall


def _to_target_cma(study, seed: int, cap: int, popsize: int | None,
                   bounds: bool = False) -> tuple[int | None, float, int, float, int]:
    """CMA-ES from G in unit coordinates; ``bounds`` lets pycma keep to the box itself (its BoundTransform)."""
    import cma

    lower, upper = study.lower, study.upper
    z0 = (study.objective.reference - lower) / (upper - lower)
    opts = {"seed": seed, "verbose": -9, "maxfevals": cap, "ftarget": -TARGET_GDI}
    if popsize:
        opts["popsize"] = popsize
    if bounds:
        opts["bounds"] = [0.0, 1.0]
    es = cma.CMAEvolutionStrategy(z0.tolist(), 0.1, opts)  # without bounds the penalty handles the box
    evals, calls, best = 0, 0, -math.inf
    t0 = time.perf_counter()
    while not es.stop():
        z = np.asarray(es.ask())
        batch = study.objective(lower + z * (upper - lower))
        es.tell(z, batch.cost.tolist())
        evals += len(z)
        calls += int(batch.model_calls.sum())
        best = max(best, float(np.max(batch.value)))
        if best >= TARGET_GDI:
            break
    return (evals if best >= TARGET_GDI else None), best, calls, time.perf_counter() - t0, es.popsize


def bench_cma(rep, quick: bool) -> None:
    from benchmarks.common import hunt_study

    sec = "9 cma vs es"
    try:
        import cma  # noqa: F401
    except ImportError:
        rep.add(sec, "CMA-ES", "skipped", note="pip install cma")
        return
    study = hunt_study(config="hunt-es.yaml")
    seeds = (1, 2) if quick else (1, 2, 3)
    cap = 1000 if quick else 40000
    runs = {
        "our ES (μ 20, λ 200, σ0 0.1)": lambda s: _to_target_es(study, s, cap) + (200,),
        "CMA-ES, default population": lambda s: _to_target_cma(study, s, cap, None),
        "CMA-ES, λ = 200": lambda s: _to_target_cma(study, s, cap, 200),
    }
    for label, go in runs.items():
        reached, bests, calls, walls, lam = [], [], [], [], 0
        for s in seeds:
            n, best, c, wall, lam = go(s)
            reached.append(n)
            bests.append(best)
            calls.append(c)
            walls.append(wall)
        hit = [n for n in reached if n is not None]
        measured = (f"median {statistics.median(hit):.0f} evaluations ({len(hit)}/{len(seeds)} seeds reached)"
                    if hit else f"not reached in {cap} ({len(seeds)} seeds)")
        rep.add(sec, f"{label}, evaluations to GDI {TARGET_GDI} %", measured,
                note=f"λ {lam}; per seed {', '.join(str(n) if n else 'not reached' for n in reached)}; best "
                     f"{', '.join(f'{b:.2f}' for b in bests)} %; model calls {', '.join(str(c) for c in calls)}; "
                     f"{sum(walls):.0f} s; seeds {list(seeds)}, from G, σ0 0.1 of each range, no bound handling in "
                     f"the optimiser (the penalised box for all), cap {cap}")
