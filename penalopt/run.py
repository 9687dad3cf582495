"""One optimisation run, in small steps: the evaluation chain, the loop, the summary.

The chain an optimiser's cost function goes through for every batch::

    stop check → replay (answer from the journal on a resume) or evaluate (locally or on a pool)
               → journal → stop check (the batch is recorded: a safe point to stop)

``execute`` runs the optimiser on that chain and always leaves the journal closed
and the outcome known, whatever ended the run (its end, Ctrl-C, a full disk, a bug);
``build_summary`` turns the journal and the outcome into summary.json's record.
Nothing here knows a mechanism or an optimiser by name.
"""

from __future__ import annotations

import functools
import math
import platform
import signal
import sys
import threading
import time
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import __version__
from .optimizers.base import IterationRecord, OptimizerOutcome, Problem
from .journal import Journal

@dataclass(frozen=True)
class RunProgress:
    """Where a run stands at the end of an iteration, for a progress display."""

    iteration: int
    evaluations: int
    best_value: float  # in the objective's own sense and unit
    best_feasible: bool
    wall_s: float  # including the time spent before a resume
    replayed: bool  # answered from the journal of a resumed run (no new work)
    best_feasible_value: float = math.nan  # the best feasible design's value so far; NaN while there is none


ProgressFn = Callable[[RunProgress], None]


class StopRequest:
    """Turns Ctrl-C (SIGINT) and SIGTERM into a KeyboardInterrupt raised at a safe point.

    A signal arriving inside a compiled kernel must not surface there (numba turns it
    into a SystemError); the handler only records it, and the run stops after the batch
    in progress has been journaled. A second Ctrl-C stops at once.
    """

    def __init__(self):
        self.requested = False
        self._old: dict[int, Any] = {}

    def _handler(self, signum, frame):
        if self.requested and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.requested = True

    def check(self) -> None:
        if self.requested:
            raise KeyboardInterrupt

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()
        return False


class MovingReference:
    """penalty.reference_update: best_feasible (footnote 6): G follows the best feasible design.

    Between iterations, G moves to the best feasible design evaluated so far (the
    journal's ``best_feasible``) if it is strictly better than the G in force. The
    move depends on the journaled records alone, so a replay moves G at the same
    points; the journal writes each G (references.csv) and the G in force with
    every evaluation.
    """

    def __init__(self, targets: list, journal: Journal, sense: float, reference: np.ndarray, f_g: float):
        self.targets, self.journal, self.sense = targets, journal, sense
        self.cost = sense * f_g  # of the G in force
        journal.write_reference(0, 0, reference, f_g)

    def update(self, iteration: int, evaluations: int) -> None:
        best, cost = self.journal.best_feasible, self.journal.best_feasible_cost
        if best is None or not cost < self.cost:
            return
        design, value = np.array(list(best["design"].values())), self.sense * cost
        self.cost = cost
        for target in self.targets:
            target.set_reference(design, value)
        self.journal.write_reference(iteration, evaluations, design, value)


class EvaluationChain:
    """The batched cost function an optimiser sees: replay or evaluate, journal, stop checks."""

    def __init__(self, evaluate: Callable, journal: Journal, stop: StopRequest):
        self.evaluate = evaluate
        self.journal = journal
        self.stop = stop

    def __call__(self, designs: np.ndarray) -> np.ndarray:
        self.stop.check()
        batch = self.journal.next_replayed(designs)
        fresh = batch is None
        if fresh:
            batch = self.evaluate(designs)
        self.journal.write_batch(batch, write=fresh)
        self.stop.check()  # the batch is journaled: a safe point to stop
        return batch.cost


@dataclass
class RunOutcome:
    status: str  # completed | interrupted | failed
    stop_reason: str
    error: str | None
    wall_s: float
    iterations: int
    restarts: int | None
    exception: BaseException | None = None  # what ended a failed run, re-raised by the caller


def execute(study, journal: Journal, *, progress: ProgressFn | None = None) -> RunOutcome:
    """Run the study's optimiser on its penalised objective, recording into ``journal``."""
    sense = 1.0 if study.mechanism.objective.sense == "min" else -1.0
    multi = study.multi  # several objectives: costs (n, m), the front's hypervolume as best
    evaluate = study.objective
    pool = None
    if study.spec.workers > 1:
        from .parallel import PoolEvaluator

        pool = evaluate = PoolEvaluator(study.objective, study.objective_factory(), study.spec.workers)
    stop = StopRequest()
    reference = None
    if study.spec.penalty.reference_update == "best_feasible":
        reference = MovingReference([pool or study.objective], journal, sense, study.objective.reference,
                                    study.objective.reference_value())

    def on_iteration(rec: IterationRecord) -> None:
        journal.write_iteration(rec.iteration, rec.evaluations, sense * rec.best_cost, rec.wall_s)
        if reference is not None:
            reference.update(rec.iteration, rec.evaluations)
        if progress is not None:
            best, feasible = journal.best or {}, journal.best_feasible or {}
            progress(RunProgress(rec.iteration, rec.evaluations, sense * rec.best_cost, bool(best.get("feasible", False)),
                                 rec.wall_s, rec.iteration <= journal.replay_iterations,
                                 feasible.get("value", math.nan)))

    offset = journal.replay_wall_s  # wall time already spent before a resume
    # one best so far: the journal's, which the problem reads (a multi-objective problem's is its front's)
    make_problem = (functools.partial(Problem, best=journal.best_so_far) if multi is None
                    else functools.partial(multi.problem, journal=journal))
    problem = make_problem(EvaluationChain(evaluate, journal, stop), study.lower, study.upper, study.x0,
                           study.termination, sense=sense, on_iteration=on_iteration,
                           clock=lambda: time.perf_counter() + offset, model_calls=lambda: journal.model_calls)
    optimizer = study.optimizer_class(study.optimizer_options)
    rng = np.random.default_rng(study.spec.seed)
    t0 = time.perf_counter() - offset
    status, error, exception = "completed", None, None
    outcome: OptimizerOutcome | None = None
    try:
        with stop:
            outcome = optimizer.run(problem, rng)
    except KeyboardInterrupt:
        status = "interrupted"
    except Exception as exc:  # a full disk, or a bug: keep the journal, say so in the summary
        status, error, exception = "failed", f"{type(exc).__name__}: {exc}", exc
    finally:
        if pool is not None:
            pool.close()
    wall = time.perf_counter() - t0
    stop_reason = outcome.stop_reason if outcome else (problem.stop_reason or status)
    return RunOutcome(status, stop_reason, error, wall, problem.iteration, outcome.restarts if outcome else None, exception)


def versions() -> dict[str, str]:
    out = {"penalopt": __version__, "python": platform.python_version()}
    for pkg in ("numpy", "scipy", "pandas", "pydantic", "pyyaml", "typer"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    return out


def build_summary(study, journal: Journal, settings: dict[str, Any], f_g: float, outcome: RunOutcome) -> dict[str, Any]:
    obj = study.mechanism.objective
    units = dict(study.mechanism.units)
    best = journal.best
    return {
        "format": "penalopt.summary/1",
        "study": study.spec.name,
        "config_file": study.file,
        "status": outcome.status,
        "stop_reason": outcome.stop_reason,
        "error": outcome.error,
        "mechanism": study.mechanism.name,
        "objective": {"name": obj.name, "sense": obj.sense, "unit": obj.unit},
        "optimizer": study.spec.optimizer["name"],
        "seed": study.spec.seed,
        "best": best,
        "best_feasible": journal.best_feasible,  # None (null) when no feasible design was evaluated
        "reference": {"design": dict(zip(study.names, (journal.references[0][0] if journal.references
                                                       else study.objective.reference).tolist())), "value": f_g},
        **({"reference_updates": len(journal.references) - 1,
            "reference_last": {"design": dict(zip(study.names, journal.references[-1][0].tolist())),
                               "value": journal.references[-1][1]}} if journal.track_references else {}),
        "units": {**units, obj.name: obj.unit},
        "n_evaluations": journal.n,
        "evaluations_to_best": (best["evaluation"] + 1) if best else None,
        "n_iterations": outcome.iterations,
        "resumed": journal.resumed,
        # what a resume took from the journal: iterations and rows replayed, rows of a cut-short iteration dropped
        "replayed_iterations": journal.replay_iterations,
        "replayed_evaluations": journal.replay_rows,
        "discarded_evaluations": journal.discarded_rows,
        "restarts": outcome.restarts,
        "model_calls": journal.model_calls,
        "outcomes": dict(sorted(journal.outcomes.items())),
        "wall_time_s": outcome.wall_s,
        "settings": settings,
        "versions": versions(),
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]) if sys.argv else "",
    }
