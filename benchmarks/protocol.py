"""What a plug-in costs: the generic loop-closure protocol beside the compiled ejector kernel.

The ejector of configs/ejector-torque.yaml runs twice in one process, on the same designs:
``kernel: compiled`` (its numba continuation) and ``kernel: numpy`` (penalopt's generic
Newton–Raphson and continuation, the path every LoopMechanism plug-in takes). Both are timed
as penalised evaluations (bisections included), batched and one design per call, with the
repeats of the two interleaved so that both see the same load. The slider-crank of
examples/slider_crank (two dependent coordinates, loaded from its file as a user's would be)
is timed the same way, for a plug-in with more than one loop equation.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "ejector-torque.yaml"
EXAMPLE = ROOT / "examples" / "slider_crank" / "study.yaml"


def _study(path: Path, overrides: list[str]):
    from penalopt.config import load_study
    from penalopt.study import build_study

    return build_study(load_study(path, overrides), file=str(path))


def _designs(study, n: int, seed: int) -> np.ndarray:
    """n designs around the start point: 5 % of each range as spread, clipped to the box."""
    rng = np.random.default_rng(seed)
    x = study.x0 + 0.05 * (study.upper - study.lower) * rng.standard_normal((n, study.x0.size))
    return np.clip(x, study.lower, study.upper)


def interleaved(fns: dict[str, callable], repeats: int) -> dict[str, float]:
    """Median wall time of each callable, the repeats taken in turn (a, b, a, b, …) after a warm-up."""
    for fn in fns.values():
        fn()
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


def rates(objectives: dict[str, object], x: np.ndarray, n_single: int, repeats: int) -> dict[str, tuple[float, float]]:
    """{name: (batched evaluations/s, one-at-a-time evaluations/s)}."""
    batched = interleaved({k: (lambda f=f: f(x)) for k, f in objectives.items()}, repeats)

    def singles(f):
        for row in x[:n_single]:
            f(row[None, :])

    single = interleaved({k: (lambda f=f: singles(f)) for k, f in objectives.items()}, max(1, repeats // 2))
    return {k: (len(x) / batched[k], n_single / single[k]) for k in objectives}


def bench_protocol(rep, quick: bool) -> None:
    from benchmarks.common import fmt_rate

    sec = "7 protocol"
    n_batch, n_single, repeats = 200, (10 if quick else 40), (3 if quick else 7)
    compiled = _study(CONFIG, ["mechanism.options.kernel=compiled"])
    generic = _study(CONFIG, ["mechanism.options.kernel=numpy"])
    x = _designs(compiled, n_batch, seed=3)
    a, b = compiled.objective(x), generic.objective(x)
    same = np.array_equal(a.value, b.value) and np.array_equal(a.reason, b.reason)
    r = rates({"compiled": compiled.objective, "numpy": generic.objective}, x, n_single, repeats)
    note = (f"{compiled.mechanism.u.shape[0]} configurations, {a.feasible.mean():.0%} of the designs feasible, "
            f"{a.model_calls.mean():.1f} model calls per design; values identical: {same}")
    for label, i, what in (("batch of 200", 0, f"batch of {n_batch}"), ("one design per call", 1, f"{n_single} calls")):
        rep.add(sec, f"ejector, compiled kernel, {label}", f"{fmt_rate(r['compiled'][i])} /s", note=what)
        rep.add(sec, f"ejector, generic protocol (kernel: numpy), {label}", f"{fmt_rate(r['numpy'][i])} /s",
                note=f"{r['compiled'][i] / r['numpy'][i]:.1f}× slower than compiled; " + (note if i == 0 else what))
    plugin = _study(EXAMPLE, [])
    xs = _designs(plugin, n_batch, seed=4)
    rs = rates({"plugin": plugin.objective}, xs, n_single, repeats)["plugin"]
    bs = plugin.objective(xs)
    rep.add(sec, "slider-crank plug-in (2 loop equations), batch of 200", f"{fmt_rate(rs[0])} /s",
            note=f"{plugin.mechanism.u.shape[0]} configurations, {bs.feasible.mean():.0%} feasible, "
                 f"{bs.model_calls.mean():.1f} model calls per design, J_u numerical")
    rep.add(sec, "slider-crank plug-in, one design per call", f"{fmt_rate(rs[1])} /s",
            note=f"{rs[0] / rs[1]:.1f}× less than batched")
