"""The compiled engine beside the numpy protocol, on the same mechanism in one run.

examples/slider_stroke is one offset slider-crank (3 parameters, a full crank turn of 72
angles, v = (φ, s), the largest stroke at a least transmission angle) written twice: on the
numpy loop-closure protocol with a boolean check (study.yaml) and as compiled scalar
functions with a margin check (study-engine.yaml). Measured here: penalised evaluations per
second of both at batch 10 (a CMA-ES generation) and 200, the repeats interleaved (numpy,
engine, numpy, …) so that both see the same load, medians and the median of the per-round
ratios; model calls per infeasible design with the boolean check, with the margin, and with the
engine's margin hidden (the same kernel, bisection only); and the kernel's compile time in a
fresh interpreter with an empty cache, then in a second one that loads it from that cache.
The ``fourbar`` case: the shipped four-bar path study (configs/fourbar-path.yaml) on the engine
beside its numpy reference path (``mechanism.options.kernel: numpy``), the same way.

The ejector case (``bench_ejector_engine``): configs/ejector-torque.yaml on the engine (the shipped
``kernel: compiled``) beside its numpy reference (``kernel: numpy``), penalised evaluations/s at batch
10 and 200, designs over the box and near the torque optimum. ``python benchmarks/engine.py
--ejector-against COMMIT`` adds the ejector of an earlier commit (its own numba continuation, loaded
from git) beside the engine, with and without the engine's margin.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
FOLDER = ROOT / "examples" / "slider_stroke"
EJECTOR = ROOT / "configs" / "ejector-torque.yaml"
SECTION = "13 engine"

_CHILD = """
import json, sys, time
t0 = time.perf_counter()
import numpy as np
from penalopt.mechanisms import MECHANISMS, AssemblySettings
cls = MECHANISMS.resolve("SliderStrokeEngine", file=sys.argv[1])
m = cls("stroke", AssemblySettings())
x = np.array([[30.0, 150.0, 10.0]] * m.parallel_from)
t1 = time.perf_counter()
m.evaluate(x)  # the parallel kernel
t2 = time.perf_counter()
m.evaluate(x[:1])  # the serial one (a single design)
t3 = time.perf_counter()
k = m.kernel()
hits = sum(k.run_parallel.stats.cache_hits.values()) + sum(k.run_serial.stats.cache_hits.values())
print(json.dumps({"import": t1 - t0, "parallel": t2 - t1, "serial": t3 - t2, "hits": hits}))
"""


def _study(name: str | Path, overrides: list[str] | None = None):
    from penalopt.config import load_study
    from penalopt.study import build_study

    path = FOLDER / name
    return build_study(load_study(path, overrides or []), file=str(path))


def _rate(n: float) -> str:
    return f"{n:,.0f}" if n >= 100 else f"{n:.1f}"


def compile_times() -> tuple[dict, dict]:
    """(first, second): a fresh interpreter's import, parallel and serial first-call times and
    cache hits, with empty caches, then again with the caches the first one filled."""
    with tempfile.TemporaryDirectory(prefix="penalopt-engine-bench-") as tmp:
        env = dict(os.environ, PENALOPT_ENGINE_CACHE=str(Path(tmp) / "engine"), NUMBA_CACHE_DIR=str(Path(tmp) / "numba"))
        out = []
        for _ in range(2):
            done = subprocess.run([sys.executable, "-c", _CHILD, str(FOLDER / "slider_stroke.py")], env=env, cwd=ROOT,
                                  capture_output=True, text=True, check=True)
            out.append(json.loads(done.stdout.strip().splitlines()[-1]))
    return out[0], out[1]


def interleaved_rates(fns: dict, x: np.ndarray, repeats: int) -> tuple[dict, list[float]]:
    """Median evaluations/s of each callable on x, repeats taken in turn after a warm-up, and the
    per-round ratios of the second callable's rate to the first's."""
    for fn in fns.values():
        fn(x)
    times = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn(x)
            times[k].append(time.perf_counter() - t0)
    a, b = list(fns)
    ratios = [ta / tb for ta, tb in zip(times[a], times[b])]
    return {k: len(x) / statistics.median(v) for k, v in times.items()}, ratios


class _HiddenMargin:
    """The engine's mechanism with its margin withheld: the border search bisects."""

    def __init__(self, mech):
        self._mech = mech

    def __getattr__(self, name):
        return getattr(self._mech, name)

    def evaluate(self, designs, need_value=True):
        res = self._mech.evaluate(designs, need_value)
        res.margin[:] = np.nan
        return res


def bench_fourbar(rep, quick: bool) -> None:
    """The planar four-bar on the engine beside the protocol's numpy path, penalised evaluations/s."""
    from penalopt.config import load_study
    from penalopt.study import build_study

    cfg = ROOT / "configs" / "fourbar-path.yaml"
    studies = {k: build_study(load_study(cfg, [f"mechanism.options.kernel={k}"]), file=str(cfg)) for k in ("numpy", "compiled")}
    o = studies["compiled"].objective
    rng = np.random.default_rng(7)
    # around G (5 % of each range as spread, clipped to the box): feasible designs and border searches
    near = np.clip(o.reference + 0.05 * (o.upper - o.lower) * rng.standard_normal((200, o.lower.size)), o.lower, o.upper)
    repeats = 3 if quick else 5
    fns = {"numpy": studies["numpy"].objective, "engine": o}
    feasible = o(near).feasible.mean()
    for n in (10, 200):
        rates, ratios = interleaved_rates(fns, near[:n], repeats)
        rep.add(SECTION, f"fourbar: penalised evaluations/s, batch of {n}: numpy path | engine",
                f"{_rate(rates['numpy'])} | {_rate(rates['engine'])} /s",
                note=f"engine {statistics.median(ratios):.0f}× the numpy path (median of {repeats} interleaved rounds); "
                     f"{feasible:.0%} of the 200 feasible; configs/fourbar-path.yaml, 73 crank angles")


def _ejector_at(commit: str, objective: str, settings, options):
    """The ejector of penalopt/mechanisms/ejector.py at a git commit, built like the current one."""
    text = subprocess.run(["git", "show", f"{commit}:penalopt/mechanisms/ejector.py"], cwd=ROOT, capture_output=True,
                          text=True, check=True).stdout
    text = text.replace("from .base import", "from penalopt.mechanisms.base import").replace(
        "from .loop import", "from penalopt.mechanisms.loop import")
    folder = Path(tempfile.mkdtemp(prefix="penalopt-ejector-"))
    path = folder / f"ejector_{commit[:12]}.py"
    path.write_text(text, encoding="utf-8")
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module  # pydantic resolves the options' annotations through it
    spec.loader.exec_module(module)
    return module.PlanarEjector(objective, settings, options)


def bench_ejector_engine(rep, quick: bool, against: str | None = None) -> None:
    """The ejector on the engine beside its numpy reference (and, with ``against``, beside the
    ejector of that commit), penalised evaluations/s, repeats interleaved."""
    from penalopt.penalty import PenalisedObjective

    engine = _study(EJECTOR)
    reference = _study(EJECTOR, ["mechanism.options.kernel=numpy"])
    o = engine.objective
    rng = np.random.default_rng(7)
    lo, hi = o.lower, o.upper
    box = lo + (hi - lo) * rng.uniform(size=(200, lo.size))
    # around Table I's torque optimum (x, z, l) = (−1.47, 7.16, 9.54) cm, on the |J_v| border: 3 % of each range
    near = np.clip(np.array([-1.47, 7.16, 9.54]) + 0.03 * (hi - lo) * rng.standard_normal((200, lo.size)), lo, hi)
    repeats = 3 if quick else 7
    fns = {"numpy": reference.objective, "engine": o}
    if against:
        m = o.mechanism
        old = _ejector_at(against, m.objective.name, m.settings, m.options)
        fns = {f"kernel of {against[:7]}": PenalisedObjective(old, lo, hi, o.settings), "engine": o,
               "engine, margin hidden": PenalisedObjective(_HiddenMargin(m), lo, hi, o.settings)}
    for label, xs in (("designs over the box", box), ("designs near the torque optimum", near)):
        feasible = o(xs).feasible.mean()
        for n in (10, 200):
            for other in [k for k in fns if k != "engine"]:
                rates, ratios = interleaved_rates({other: fns[other], "engine": fns["engine"]}, xs[:n], repeats)
                ratio = statistics.median(ratios)
                target = ("≥ 1/1.5 of the old kernel", ratio >= 1 / 1.5) if other.startswith("kernel of") else (None, None)
                rep.add(SECTION, f"ejector, penalised evaluations/s, batch of {n}, {label}: {other} | engine",
                        f"{_rate(rates[other])} | {_rate(rates['engine'])} /s", target=target[0] or "",
                        status="" if target[1] is None else ("met" if target[1] else "not met"),
                        note=f"engine {ratio:.2f}× (median of {repeats} interleaved rounds, range "
                             f"{min(ratios):.2f}–{max(ratios):.2f}×); {feasible:.0%} of the 200 feasible")
    ea, eb = reference.objective(box), o(box)
    bad = ~ea.feasible
    rep.add(SECTION, "ejector, model calls per infeasible design: numpy reference (bisection) | engine (margin)",
            f"{ea.model_calls[bad].mean():.1f} | {eb.model_calls[bad].mean():.1f}",
            note=f"{bad.sum()} infeasible of {len(box)}; same verdicts and reasons: "
                 f"{np.array_equal(ea.feasible, eb.feasible) and np.array_equal(ea.reason, eb.reason)}; "
                 f"largest value difference {np.nanmax(np.abs(ea.value - eb.value)):.1e}")


def bench_engine(rep, quick: bool) -> None:
    bench_fourbar(rep, quick)
    numpy_study, engine_study = _study("study.yaml"), _study("study-engine.yaml")
    first, second = compile_times()
    rep.add(SECTION, "engine kernel compile time (fresh cache)", f"{first['parallel'] + first['serial']:.1f} s",
            note=f"parallel kernel {first['parallel']:.1f} s + serial {first['serial']:.1f} s, in a fresh interpreter "
                 f"with empty caches; cache hits {first['hits']}")
    rep.add(SECTION, "engine kernel load time (second run, from the cache)", f"{second['parallel'] + second['serial']:.2f} s",
            target="starts from the cache", status="met" if second["hits"] == 2 else "not met",
            note=f"cache hits {second['hits']} of 2; import of penalopt and the plug-in {second['import']:.1f} s")
    rng = np.random.default_rng(7)
    lo, hi = numpy_study.lower, numpy_study.upper
    x = lo + (hi - lo) * rng.uniform(size=(200, lo.size))  # the whole box: feasible and not
    # where an optimiser spends its time: around a border design (r, l, e) = (60, 130.5, 40), the
    # stroke's optimum's neighbourhood, 3 % of each range as spread, clipped to the box
    near = np.clip(np.array([60.0, 130.5, 40.0]) + 0.03 * (hi - lo) * rng.standard_normal((200, lo.size)), lo, hi)
    repeats = 3 if quick else 5
    fns = {"numpy": numpy_study.objective, "engine": engine_study.objective}
    for label, xs in (("designs over the box", x), ("designs near the border", near)):
        feasible = numpy_study.objective(xs).feasible.mean()
        for n in (10, 200):
            rates, ratios = interleaved_rates(fns, xs[:n], repeats)
            ratio = statistics.median(ratios)
            rep.add(SECTION, f"penalised evaluations/s, batch of {n}, {label}: numpy protocol | engine",
                    f"{_rate(rates['numpy'])} | {_rate(rates['engine'])} /s", target="≥ 100×",
                    status="met" if ratio >= 100 else "not met",
                    note=f"engine {ratio:.0f}× (median of {repeats} interleaved rounds, range "
                         f"{min(ratios):.0f}–{max(ratios):.0f}×); {feasible:.0%} of the 200 feasible")
    budget = 100 if quick else 300
    walls, best = {}, {}
    from penalopt.study import run_study

    for key, name in (("numpy", "study.yaml"), ("engine", "study-engine.yaml")):
        study = _study(name, [f"optimizer.max_evaluations={budget}"])
        t0 = time.perf_counter()
        res = run_study(study, write=False)
        walls[key], best[key] = time.perf_counter() - t0, (res.n_evaluations, res.best_value)
    ratio = (best["engine"][0] / walls["engine"]) / (best["numpy"][0] / walls["numpy"])
    rep.add(SECTION, f"CMA-ES, the study's first {budget} evaluations: numpy protocol | engine",
            f"{_rate(best['numpy'][0] / walls['numpy'])} | {_rate(best['engine'][0] / walls['engine'])} /s",
            target="≥ 100×", status="met" if ratio >= 100 else "not met",
            note=f"engine {ratio:.0f}×, wall {walls['numpy']:.1f} s | {walls['engine']:.2f} s (run_study, no run folder); "
                 f"best stroke {best['numpy'][1]:.4f} | {best['engine'][1]:.4f} mm")
    ea, eb = numpy_study.objective(x), engine_study.objective(x)
    from penalopt.penalty import PenalisedObjective

    o = engine_study.objective
    hidden = PenalisedObjective(_HiddenMargin(o.mechanism), o.lower, o.upper, o.settings)
    ec = hidden(x)
    bad = ~ea.feasible
    same = np.array_equal(ea.feasible, eb.feasible) and np.array_equal(ea.reason, eb.reason)
    calls = [float(e.model_calls[bad].mean()) for e in (ea, eb, ec)]
    rep.add(SECTION, "model calls per infeasible design: boolean check | margin", f"{calls[0]:.1f} | {calls[1]:.1f}",
            target="≤ 5 with the margin", status="met" if calls[1] <= 5 else "not met",
            note=f"{bad.sum()} infeasible of {len(x)}; the engine with its margin hidden (bisection) {calls[2]:.1f}; "
                 f"median with the margin {np.median(eb.model_calls[bad]):.0f}; same verdicts and reasons: {same}; "
                 f"largest value difference {np.nanmax(np.abs(ea.value - eb.value)):.1e}")
    every = _study("study-engine.yaml", ["penalty.border_values=every_step"])
    ed = every.objective(x)
    identical = np.array_equal(ed.border, eb.border, equal_nan=True) and np.array_equal(ed.value, eb.value, equal_nan=True)
    rates, ratios = interleaved_rates({"at_border": engine_study.objective, "every_step": every.objective}, x, repeats)
    rep.add(SECTION, "model calls per infeasible design: margin, border_values at_border | every_step",
            f"{calls[1]:.1f} | {ed.model_calls[bad].mean():.1f}", target="≤ 5 with the margin",
            status="met" if ed.model_calls[bad].mean() <= 5 else "not met",
            note=f"every step asks the value, so B' needs no call of its own; border and value the same to the bit: "
                 f"{identical}; penalised evaluations/s over the box, batch 200: {_rate(rates['at_border'])} | "
                 f"{_rate(rates['every_step'])} (every_step at {statistics.median(ratios):.2f}× the rate, median of {repeats})")
    bench_ejector_engine(rep, quick)


if __name__ == "__main__":  # the ejector case alone, optionally beside an earlier commit's ejector
    sys.path.insert(0, str(ROOT))
    from benchmarks.common import Report

    ap = argparse.ArgumentParser(description="the ejector on the engine beside its numpy reference")
    ap.add_argument("--ejector-against", metavar="COMMIT", help="also beside the ejector of this git commit")
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    report = Report()
    bench_ejector_engine(report, args.quick, args.ejector_against)
    print(report.text())
