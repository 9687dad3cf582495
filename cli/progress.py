"""Progress of a run or a sweep on stderr.

On a terminal: one line redrawn in place (rich) with the evaluations done out of
the budget, the best value and its feasibility (and, when the best lies past the
border, the best feasible value), evaluations per second, elapsed
time and the time left. Elsewhere (a pipe, a file, CI): the same facts as plain
lines at a steady rate. The numbers (rate, estimate of the time left) are worked
out here from what the library reports; the library itself prints nothing.
"""

from __future__ import annotations

import math
import sys
import time
from collections import deque
from dataclasses import dataclass
from enum import Enum
from typing import Annotated, Any, Callable, Sequence, TextIO

import typer

from penalopt.formatting import fmt_seconds as fmt_duration  # 12.3 s, 1:05, 1:02:03; — when unknown


class ProgressMode(str, Enum):
    auto = "auto"
    live = "live"
    plain = "plain"
    off = "off"


QuietOpt = Annotated[bool, typer.Option("--quiet", "-q", help="no progress: print only the final summary")]
JsonOpt = Annotated[bool, typer.Option("--json", help="print the final summary as one JSON object on stdout (as summary.json)")]
ProgressOpt = Annotated[ProgressMode, typer.Option(
    "--progress", help="auto: a live line on a terminal, plain lines elsewhere; or force live, plain or off")]
EveryOpt = Annotated[float, typer.Option(
    "--progress-every", min=0.0, envvar="PENALOPT_PROGRESS_EVERY", help="seconds between plain progress lines")]


RATE_WINDOW_S = 10.0  # the rate is measured over the last ten seconds of fresh work
LIVE_REFRESH_HZ = 4.0


def fmt_value(x: float) -> str:
    return f"{x:.6g}" if math.isfinite(x) else "—"


@dataclass(frozen=True)
class Budget:
    """The stopping tests that bound a run, from its Termination; any may end it first."""

    max_evaluations: int | None = None
    max_generations: int | None = None
    max_wall_seconds: float | None = None
    may_stop_early: bool = True  # a convergence, stall or target test can end the run before the budget

    @classmethod
    def of(cls, termination: Any, self_terminating: bool = False) -> "Budget":
        early = self_terminating or termination.target is not None or termination.stall_generations is not None
        return cls(termination.max_evaluations, termination.max_generations, termination.max_wall_seconds, early)

    @property
    def known(self) -> bool:
        return any(v is not None for v in (self.max_evaluations, self.max_generations, self.max_wall_seconds))


class RunMeter:
    """Rate of fresh evaluations and time left, from successive progress records.

    Iterations answered from the journal of a resumed run are not counted in the
    rate (they cost nothing); the time left is the smallest over the budgets known.
    """

    def __init__(self, budget: Budget, clock: Callable[[], float] = time.monotonic):
        self.budget = budget
        self._clock = clock
        self._samples: deque[tuple[float, int]] = deque()
        self._gen_samples: deque[tuple[float, int]] = deque()
        self.last = None

    def update(self, p) -> None:
        self.last = p
        if p.replayed:
            return
        now = self._clock()
        for dq, count in ((self._samples, p.evaluations), (self._gen_samples, p.iteration)):
            dq.append((now, count))
            while len(dq) > 2 and now - dq[0][0] > RATE_WINDOW_S:
                dq.popleft()

    @staticmethod
    def _rate(dq) -> float | None:
        if len(dq) < 2:
            return None
        (t0, n0), (t1, n1) = dq[0], dq[-1]
        return (n1 - n0) / (t1 - t0) if t1 > t0 else None

    def evaluations_per_s(self) -> float | None:
        return self._rate(self._samples)

    def fraction(self) -> float | None:
        """Share of the budget used (the largest over the budgets known), or None."""
        p, b = self.last, self.budget
        if p is None or not b.known:
            return None
        parts = []
        if b.max_evaluations:
            parts.append(p.evaluations / b.max_evaluations)
        if b.max_generations:
            parts.append(p.iteration / b.max_generations)
        if b.max_wall_seconds:
            parts.append(p.wall_s / b.max_wall_seconds)
        return min(1.0, max(parts)) if parts else None

    def seconds_left(self) -> float | None:
        p, b = self.last, self.budget
        if p is None:
            return None
        left = []
        rate = self.evaluations_per_s()
        if b.max_evaluations and rate:
            left.append(max(0, b.max_evaluations - p.evaluations) / rate)
        gen_rate = self._rate(self._gen_samples)
        if b.max_generations and gen_rate:
            left.append(max(0, b.max_generations - p.iteration) / gen_rate)
        if b.max_wall_seconds:
            left.append(max(0.0, b.max_wall_seconds - p.wall_s))
        return min(left) if left else None

    def fields(self, unit: str, *, finished: str = "") -> dict[str, str]:
        """The facts of one progress line, as text (no time left once ``finished``: 'done', 'interrupted', …)."""
        p, b = self.last, self.budget
        rate = self.evaluations_per_s()
        left = None if finished else self.seconds_left()
        frac = self.fraction()
        evals = f"{p.evaluations}/{b.max_evaluations}" if b.max_evaluations else f"{p.evaluations}"
        gens = f"{p.iteration}/{b.max_generations}" if b.max_generations else f"{p.iteration}"
        return {
            "percent": f"{100 * frac:3.0f}%" if frac is not None else "",
            "iteration": gens,
            "evaluations": evals,
            "best": f"{fmt_value(p.best_value)} {unit}".strip(),
            "feasible": "feasible" if p.best_feasible else "INFEASIBLE",
            "best_feasible": _best_feasible_text(p, unit),
            "rate": f"{rate:.0f}/s" if rate is not None else "?/s",
            "elapsed": fmt_duration(p.wall_s),
            "left": ("≤ " if b.may_stop_early else "") + fmt_duration(left) if left is not None else "",
            "replaying": "replaying journal" if p.replayed and not finished else "",
            "done": finished,
        }


def _best_feasible_text(p, unit: str) -> str:
    """Nothing when the best is feasible; else the best feasible value so far, or that there is none."""
    if p.best_feasible:
        return ""
    if math.isnan(p.best_feasible_value):
        return "no feasible design"
    return f"best feasible {fmt_value(p.best_feasible_value)} {unit}".strip()


def plain_line(f: dict[str, str]) -> str:
    head = f"[{f['percent']}] " if f["percent"] else ""
    tail = f"  left {f['left']}" if f["left"] else ""
    note = f"  ({f['replaying']})" if f["replaying"] else ""
    note += f"  {f['done']}" if f["done"] else ""
    feasible = f"{f['feasible']}; {f['best_feasible']}" if f["best_feasible"] else f["feasible"]
    return (f"  {head}evals {f['evaluations']}  iter {f['iteration']}  best {f['best']} ({feasible})"
            f"  {f['rate']}  elapsed {f['elapsed']}{tail}{note}")


def stderr_is_terminal() -> bool:
    from rich.console import Console

    console = Console(file=sys.stderr)
    return console.is_terminal and not console.is_dumb_terminal


class RunDisplay:
    """The progress callback of one run: ``mode`` is 'live', 'plain' or 'off'.

    Used as a context manager around the run so that the live line is closed
    (left on screen in its last state) before the summary is printed.
    """

    def __init__(self, budget: Budget, unit: str, *, mode: str, every_s: float = 1.0, stream: TextIO | None = None,
                 label: str = ""):
        self.meter = RunMeter(budget)
        self.unit = unit
        self.mode = mode
        self.every_s = every_s
        self.stream = stream or sys.stderr
        self.label = label
        self._last_print = -math.inf
        self._live = None
        self.finished = ""

    def __call__(self, p) -> None:
        if self.mode == "off":
            return
        self.meter.update(p)
        if self.mode == "plain":
            now = time.monotonic()
            if now - self._last_print >= self.every_s:
                self._last_print = now
                self._print()

    def _print(self) -> None:
        if self.meter.last is not None:
            print(plain_line(self.meter.fields(self.unit, finished=self.finished)), file=self.stream, flush=True)

    # -- the live line ---------------------------------------------------------------
    def __rich__(self):
        from rich.progress_bar import ProgressBar
        from rich.table import Table

        grid = Table.grid(padding=(0, 1))
        if self.meter.last is None:
            grid.add_row(f"{self.label} starting…")
            return grid
        f = self.meter.fields(self.unit, finished=self.finished)
        frac = self.meter.fraction()
        bar = ProgressBar(total=1.0, completed=frac or 0.0, width=24, pulse=frac is None,
                          animation_time=time.monotonic())
        feas = f"[green]{f['feasible']}[/]" if f["feasible"] == "feasible" else f"[bold red]{f['feasible']}[/]"
        if f["best_feasible"]:
            feas += f"; {f['best_feasible']}"
        text = (f"{f['percent']} evals {f['evaluations']} · best [bold]{f['best']}[/] ({feas}) · {f['rate']}"
                f" · {f['elapsed']}" + (f" · left {f['left']}" if f["left"] else "")
                + (f" · {f['replaying']}" if f["replaying"] else "") + (f" · {f['done']}" if f["done"] else ""))
        grid.add_row(bar, text)
        return grid

    def __enter__(self) -> "RunDisplay":
        if self.mode == "live":
            from rich.console import Console
            from rich.live import Live

            self._live = Live(self, console=Console(file=self.stream), refresh_per_second=LIVE_REFRESH_HZ,
                              transient=False, redirect_stdout=False, redirect_stderr=False)
            self._live.start()
        return self

    def __exit__(self, exc_type, *exc) -> bool:
        if exc_type is None:
            self.finished = "done"
        else:
            self.finished = "interrupted" if issubclass(exc_type, KeyboardInterrupt) else "stopped"
        if self._live is not None:
            self._live.refresh()
            self._live.stop()
            self._live = None
        elif self.mode == "plain":
            self._print()  # the last state, whatever the rate
        return False


def choose_mode(quiet: bool, progress: str) -> str:
    """'off' with --quiet; otherwise 'live' on a terminal and 'plain' elsewhere, unless forced."""
    if quiet or progress == "off":
        return "off"
    if progress == "auto":
        return "live" if stderr_is_terminal() else "plain"
    return progress


# -- sweeps ------------------------------------------------------------------------------
def point_fraction(state) -> float | None:
    parts = [n / m for n, m in ((state.evaluations, state.max_evaluations), (state.iteration, state.max_generations)) if m]
    return min(1.0, max(parts)) if parts else None


def point_line(state) -> str:
    evals = f"{state.evaluations}/{state.max_evaluations}" if state.max_evaluations else f"{state.evaluations}"
    iters = f"{state.iteration}/{state.max_generations}" if state.max_generations else f"{state.iteration}"
    best = fmt_value(state.best_value) if state.best_value is not None else "—"
    frac = point_fraction(state)
    head = f"[{100 * frac:3.0f}%] " if frac is not None else ""
    return f"  {state.key}: {head}evals {evals}  iter {iters}  best {best}  {fmt_duration(state.wall_s)}"


def count_line(states: Sequence) -> str:
    done = sum(s.state == "done" for s in states)
    running = sum(s.state == "running" for s in states)
    return f"points {done}/{len(states)} done, {running} running, {len(states) - done - running} waiting"


class SweepDisplay:
    """Sweep progress: one line per running point and the count of points done."""

    def __init__(self, status: Callable[[], Sequence], *, mode: str, every_s: float = 1.0, stream: TextIO | None = None):
        self.status = status
        self.mode = mode
        self.every_s = every_s
        self.stream = stream or sys.stderr
        self._states: Sequence = ()
        self._last_print = -math.inf
        self._live = None

    def poll(self) -> None:
        if self.mode == "off":
            return
        self._states = self.status()
        if self.mode == "plain":
            now = time.monotonic()
            if now - self._last_print >= self.every_s:
                self._last_print = now
                self._print()
        elif self._live is not None:
            self._live.refresh()

    def say(self, message: str) -> None:
        if self.mode == "off":
            return
        if self._live is not None:
            self._live.console.print(f"  {message}", highlight=False)
        else:
            print(f"  {message}", file=self.stream, flush=True)

    def _print(self) -> None:
        lines = [point_line(s) for s in self._states if s.state == "running"] + [count_line(self._states)]
        print("\n".join(lines), file=self.stream, flush=True)

    def __rich__(self):
        from rich.progress_bar import ProgressBar
        from rich.table import Table

        grid = Table.grid(padding=(0, 1))
        for s in self._states:
            if s.state != "running":
                continue
            frac = point_fraction(s)
            grid.add_row(ProgressBar(total=1.0, completed=frac or 0.0, width=16, pulse=frac is None,
                                     animation_time=time.monotonic()), point_line(s).strip())
        done = sum(s.state == "done" for s in self._states)
        grid.add_row(ProgressBar(total=max(len(self._states), 1), completed=done, width=16), count_line(self._states))
        return grid

    def __enter__(self) -> "SweepDisplay":
        self._states = self.status()
        if self.mode == "live":
            from rich.console import Console
            from rich.live import Live

            self._live = Live(self, console=Console(file=self.stream), refresh_per_second=LIVE_REFRESH_HZ,
                              transient=False, redirect_stdout=False, redirect_stderr=False)
            self._live.start()
        return self

    def __exit__(self, *exc) -> bool:
        if self.mode == "off":
            return False
        self._states = self.status()
        if self._live is not None:
            self._live.refresh()
            self._live.stop()
            self._live = None
        else:
            self._print()
        return False
