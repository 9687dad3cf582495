"""What the benchmark sections share: the report table, formatting, child processes, the studies they time.

Every section module (run.py's own sections, cost_model.py, protocol.py, yardsticks.py, engine.py)
imports from here, and run.py only from them, so the benchmarks form no import circle.
"""

from __future__ import annotations

import json
import math
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
CONFIGS = ROOT / "configs"
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


# -- table -------------------------------------------------------------------------------
@dataclass
class Row:
    section: str
    figure: str
    measured: str
    target: str = ""
    status: str = ""  # "met", "not met", or "" where there is no target
    note: str = ""


@dataclass
class Report:
    rows: list[Row] = field(default_factory=list)
    facts: list[tuple[str, str]] = field(default_factory=list)

    def add(self, *args, **kwargs) -> Row:
        row = Row(*args, **kwargs)
        self.rows.append(row)
        print(f"  [{row.section}] {row.figure}: {row.measured}"
              + (f"  (target {row.target}: {row.status})" if row.target else "")
              + (f"  — {row.note}" if row.note else ""), flush=True)
        return row

    def text(self) -> str:
        head = ("section", "figure", "measured", "target", "met?", "note")
        data = [(r.section, r.figure, r.measured, r.target, r.status, r.note) for r in self.rows]
        widths = [max(len(head[i]), *(len(d[i]) for d in data)) if data else len(head[i]) for i in range(5)]
        lines = ["Machine"] + [f"  {k:<22} {v}" for k, v in self.facts] + [""]
        fmt = "  ".join(f"{{:<{w}}}" for w in widths) + "  {}"
        lines.append(fmt.format(*head))
        lines.append("  ".join("-" * w for w in widths) + "  " + "-" * 4)
        lines += [fmt.format(*d) for d in data]
        return "\n".join(lines)

    def markdown(self) -> str:
        lines = ["| machine | |", "|---|---|"] + [f"| {k} | {_md(v)} |" for k, v in self.facts] + [""]
        lines += ["| section | figure | measured | target | met? | note |", "|---|---|---|---|---|---|"]
        lines += [f"| {r.section} | {_md(r.figure)} | {_md(r.measured)} | {_md(r.target)} | {r.status} | {_md(r.note)} |"
                  for r in self.rows]
        return "\n".join(lines) + "\n"


def _md(text: str) -> str:
    return text.replace("|", "\\|")


def verdict(ok: bool | None) -> str:
    return "" if ok is None else ("met" if ok else "not met")


def load_text() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f} / {five:.2f} / {fifteen:.2f}"


def fmt_rate(x: float) -> str:
    if not math.isfinite(x):
        return "n/a"
    if x >= 1e6:
        return f"{x / 1e6:.2f} M"
    if x >= 1e4:
        return f"{x / 1e3:.1f} k"
    if x >= 100:
        return f"{x:.0f}"
    return f"{x:.3g}"


# -- timing helpers ----------------------------------------------------------------------
def median_time(fn: Callable[[], object], repeats: int, warmup: int = 1) -> tuple[float, float, float]:
    """(median wall s, median CPU s of this process and all its threads, fastest wall s) over ``repeats`` calls."""
    for _ in range(warmup):
        fn()
    walls, cpus = [], []
    for _ in range(max(1, repeats)):
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return statistics.median(walls), statistics.median(cpus), min(walls)


def fit_exponent(sizes, times) -> float:
    """k of log t = a + k log size (least squares)."""
    k, _a = np.polyfit(np.log(np.asarray(sizes, float)), np.log(np.asarray(times, float)), 1)
    return float(k)


def designs_near(study, n: int, spread: float, seed: int) -> np.ndarray:
    """n designs around G: each coordinate of G times (1 + spread·N(0, 1)), clipped to the bounds."""
    rng = np.random.default_rng(seed)
    g = study.objective.reference
    x = g * (1.0 + spread * rng.standard_normal((n, g.size)))
    x[0] = g
    return np.clip(x, study.lower, study.upper)


def hunt_study(overrides: list[str] | None = None, config: str = "hunt.yaml"):
    from penalopt.config import load_study
    from penalopt.study import build_study

    return build_study(load_study(CONFIGS / config, overrides or []), file=str(CONFIGS / config))


def run_child(args: list[str], env: dict[str, str] | None = None, timeout: float | None = None) -> tuple[dict, float, int, str]:
    """Run benchmarks/_child.py; (its JSON, wall s, ru_maxrss of the children in kB, stderr tail)."""
    cmd = [sys.executable, str(HERE / "_child.py"), *args]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, **(env or {})}, timeout=timeout)
    wall = time.perf_counter() - t0
    rss_children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    tail = "\n".join(proc.stderr.strip().splitlines()[-3:])
    if proc.returncode != 0:
        return {"error": tail or f"exit code {proc.returncode}", "returncode": proc.returncode,
                "stderr": proc.stderr}, wall, rss_children, tail
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    return out, wall, rss_children, tail


_WARM: set[str] = set()


def warm_cache(config: Path, overrides: list[str]) -> None:
    """Run a short study of ``config`` once in a child, so that numba's on-disk cache holds every
    kernel the timed run will use: after a change to a kernel's source, the first run compiles
    it (~30 s), and that is the install's cost, not the run's (the README says so)."""
    if str(config) in _WARM:
        return
    folder = Path(tempfile.mkdtemp(prefix="penalopt-bench-warm-"))
    try:
        run_child(["study", str(config), str(folder), *overrides])
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    _WARM.add(str(config))


# -- machine facts -----------------------------------------------------------------------
def machine_facts(quick: bool) -> list[tuple[str, str]]:
    import numba

    model = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        usable = os.cpu_count() or 0
    try:
        import penalopt

        pversion = penalopt.__version__
    except Exception:  # pragma: no cover
        pversion = "?"
    try:
        commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, timeout=10).stdout.strip() or "?"
    except Exception:
        commit = "?"
    return [
        ("date", time.strftime("%Y-%m-%d %H:%M:%S %Z")),
        ("mode", "quick (reduced budgets, some figures extrapolated)" if quick else "full"),
        ("CPU", model),
        ("cores", f"{os.cpu_count()} logical, {usable} usable by this process"),
        ("python", platform.python_version()),
        ("numpy / numba", f"{np.__version__} / {numba.__version__}"),
        ("NUMBA_NUM_THREADS", f"env {os.environ.get('NUMBA_NUM_THREADS', 'unset')}; numba uses {numba.config.NUMBA_NUM_THREADS}"),
        ("penalopt", f"{pversion} (git {commit})"),
        ("load average at start", load_text() + " (1 / 5 / 15 min)"),
    ]
