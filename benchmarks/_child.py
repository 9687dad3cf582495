"""Subprocess entry of the benchmark (a fresh interpreter, so that its peak memory and
its threads are its own). Prints one JSON line on stdout.

    python benchmarks/_child.py study CONFIG FOLDER [OVERRIDE ...]
    python benchmarks/_child.py sweep SWEEP.yaml
    python benchmarks/_child.py throughput CONFIG SPREAD SEED REPEATS   (Hunt evaluate, batches 1 and 200)
"""

from __future__ import annotations

import json
import resource
import sys
import time

T_START = time.perf_counter()


def _study(config: str, folder: str, overrides: list[str]) -> dict:
    from penalopt.config import load_study
    from penalopt.study import build_study, run_study

    study = build_study(load_study(config, overrides), file=config)
    t_ready = time.perf_counter()
    result = run_study(study, folder, force=True)
    t_end = time.perf_counter()
    s = result.summary
    return {
        "setup_s": t_ready - T_START,
        "run_study_wall_s": result.wall_time_s,
        "total_s": t_end - T_START,
        "n_evaluations": result.n_evaluations,
        "model_calls": s.get("model_calls"),
        "iterations": s.get("n_iterations"),
        "best_value": result.best_value,
        "stop_reason": result.stop_reason,
        "status": result.status,
    }


def _sweep(path: str) -> dict:
    import pandas as pd

    from penalopt.sweep import load_sweep, run_sweep

    sweep = load_sweep(path)
    t0 = time.perf_counter()
    index, ran, skipped = run_sweep(sweep)
    wall = time.perf_counter() - t0
    table = pd.read_csv(index)
    return {
        "run_sweep_wall_s": wall,
        "ran": ran,
        "skipped": skipped,
        "points": len(sweep.points),
        "point_wall_s": [float(v) for v in table["wall_time_s"].tolist()],
        "status": table["status"].tolist(),
    }


def _throughput(config: str, spread: float, seed: int, repeats: int) -> dict:
    import statistics

    import numba
    import numpy as np

    from penalopt.config import load_study
    from penalopt.mechanisms.base import AssemblySettings
    from penalopt.mechanisms.hunt import HuntPlatform
    from penalopt.study import build_study

    study = build_study(load_study(config), file=config)
    g = study.objective.reference
    rng = np.random.default_rng(seed)
    x = np.clip(g * (1.0 + spread * rng.standard_normal((200, g.size))), study.lower, study.upper)
    x[0] = g
    lib = HuntPlatform("gdi", AssemblySettings())
    lib.evaluate(x[:1])
    lib.evaluate(x[:4])
    out = {"threads": numba.get_num_threads(), "layer": numba.threading_layer()}
    for n, r in ((1, 5 * repeats), (200, repeats)):
        walls = []
        for _ in range(r):
            t0 = time.perf_counter()
            lib.evaluate(x[:n])
            walls.append(time.perf_counter() - t0)
        out[f"rate_{n}"] = n / statistics.median(walls)
    return out


def _vm_hwm_kb() -> int | None:
    """This process's own peak resident set (VmHWM, Linux), or None.

    Not ru_maxrss: Linux carries ru_maxrss over fork and execve, so a child started from a
    large parent (the benchmark's own process, ~360 MB after the throughput section) reports
    the parent's size as its own peak. VmHWM belongs to the address space, which execve replaces.
    """
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def main(argv: list[str]) -> None:
    kind = argv[0]
    if kind == "study":
        out = _study(argv[1], argv[2], argv[3:])
    elif kind == "sweep":
        out = _sweep(argv[1])
    elif kind == "throughput":
        out = _throughput(argv[1], float(argv[2]), int(argv[3]), int(argv[4]))
    else:
        raise SystemExit(f"unknown child task {kind!r}")
    out["maxrss_self_kb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    out["vmhwm_kb"] = _vm_hwm_kb()
    out["maxrss_children_kb"] = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    print(json.dumps(out))


if __name__ == "__main__":
    main(sys.argv[1:])
