"""A resolved study and run_study(): config → mechanism → penalty → optimiser → files."""

from __future__ import annotations

import json
import platform
import signal
import threading
import sys
import time
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any, Callable

import numpy as np
import yaml

from . import __version__
from .config import StudySpec, split_optimizer
from .errors import AssemblyError, ConfigError, OutputError
from .mechanisms import MECHANISMS, AssemblySettings, Mechanism
from .optimizers import OPTIMIZERS, Problem, Termination
from .optimizers.base import IterationRecord, OptimizerOptions
from .penalty import PenalisedObjective, PenaltySettings, describe_reason
from .results import SUMMARY, STUDY_COPY, Journal, atomic_write_json, atomic_write_text, claim_run_folder, jsonable


@dataclass
class Study:
    spec: StudySpec
    file: str
    mechanism: Mechanism
    objective: PenalisedObjective
    lower: np.ndarray
    upper: np.ndarray
    x0: np.ndarray
    optimizer_options: OptimizerOptions
    termination: Termination

    @property
    def names(self) -> list[str]:
        return self.mechanism.parameter_names

    def design_vector(self, design: dict[str, float]) -> np.ndarray:
        return np.array([float(design[n]) for n in self.names])

    def default_run_folder(self) -> Path:
        return Path(self.spec.output) / self.spec.name / f"{self.spec.optimizer['name']}-seed{self.spec.seed}"


@dataclass
class StudyResult:
    folder: Path
    best_design: dict[str, float]
    best_value: float
    best_feasible: bool
    n_evaluations: int
    stop_reason: str
    wall_time_s: float
    status: str
    summary: dict[str, Any] = field(default_factory=dict)


def build_study(spec: StudySpec, *, file: str = "") -> Study:
    cls = MECHANISMS[spec.mechanism.name]
    settings = AssemblySettings(iter_max=spec.penalty.iter_max, nr_tol=spec.penalty.nr_tol, eps=dict(spec.penalty.eps))
    try:
        mechanism = cls(spec.mechanism.objective, settings, spec.mechanism.options)
    except (ValueError, TypeError) as exc:
        raise ConfigError(str(exc), file=file, field="mechanism.options") from None
    names = mechanism.parameter_names
    lower = np.array([spec.parameters[n].lower for n in names])
    upper = np.array([spec.parameters[n].upper for n in names])
    g = np.array([spec.penalty.G[n] for n in names])
    x0 = np.array([(spec.start or spec.penalty.G)[n] for n in names])
    p = spec.penalty
    penalty = PenaltySettings(reference=g, slope=p.slope, extension=p.extension, bound=p.bound, distance=p.distance,
                              bisection_tol=p.bisection_tol, max_bisections=p.max_bisections)
    objective = PenalisedObjective(mechanism, lower, upper, penalty)
    options, termination = split_optimizer(spec, file=file)
    return Study(spec, file, mechanism, objective, lower, upper, x0, options, termination)


def check_reference(study: Study) -> float:
    """f(G), or a ConfigError on penalty.G that says which test failed there."""
    try:
        return study.objective.reference_value()
    except AssemblyError as exc:
        raise ConfigError(f"{exc}; G must be a design that assembles", file=study.file, field="penalty.G") from None


def evaluate_design(study: Study, design: dict[str, float]) -> dict[str, Any]:
    """One design through the penalised objective, as a plain record."""
    check_reference(study)
    batch = study.objective(study.design_vector(design)[None, :])
    names = study.names
    border = batch.border[0]
    return jsonable({
        "design": design,
        "value": batch.value[0],
        "raw_value": batch.raw_value[0],
        "feasible": bool(batch.feasible[0]),
        "reason": batch.reason[0] or None,
        "reason_text": describe_reason(batch.reason[0]) if batch.reason[0] else None,
        "distance": batch.distance[0],
        "border": dict(zip(names, border.tolist())) if np.isfinite(border).all() else None,
        "border_value": batch.border_value[0],
        "nr_iterations": int(batch.nr_iterations[0]),
        "model_calls": int(batch.model_calls[0]),
        "objective": {"name": study.mechanism.objective.name, "sense": study.mechanism.objective.sense,
                      "unit": study.mechanism.objective.unit},
        "units": study.mechanism.units,
    })


def versions() -> dict[str, str]:
    out = {"penalopt": __version__, "python": platform.python_version()}
    for pkg in ("numpy", "scipy", "pandas", "pydantic", "pyyaml", "typer"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    return out


def resolved_settings(study: Study) -> dict[str, Any]:
    spec = study.spec.model_dump()
    spec["mechanism"]["options"] = study.mechanism.resolved_options()
    spec["penalty"]["eps"] = dict(study.mechanism.eps)
    spec["optimizer"] = {"name": study.spec.optimizer["name"], **study.optimizer_options.model_dump(),
                         **study.termination.model_dump()}
    return spec


ProgressFn = Callable[[IterationRecord, float], None]


def load_run(folder: Path) -> Study:
    """The study of an existing run folder, from the settings copy it holds."""
    from .config import load_study

    folder = Path(folder)
    copy = folder / STUDY_COPY
    if not copy.is_file():
        raise OutputError(f"{folder}: no {STUDY_COPY} here: not a penalopt run folder (or it died before starting)")
    return build_study(load_study(copy), file=str(copy))


def resume_study(folder: Path, *, progress: ProgressFn | None = None) -> StudyResult:
    """Continue an interrupted or killed run to exactly the result an uninterrupted run gives."""
    folder = Path(folder)
    summary = folder / SUMMARY
    if summary.is_file():
        try:
            status = json.loads(summary.read_text(encoding="utf-8")).get("status")
        except json.JSONDecodeError:
            status = None
        if status == "completed":
            raise OutputError(f"{folder}: this run is already complete; nothing to resume")
    return run_study(load_run(folder), folder, progress=progress, resume=True)


def run_study(study: Study, folder: Path | None = None, *, force: bool = False, progress: ProgressFn | None = None,
              resume: bool = False) -> StudyResult:
    """Run the optimiser on the penalised objective and write the run folder.

    With ``resume`` the folder's journal is replayed first (see results.Journal).
    """
    f_g = check_reference(study)
    settings = resolved_settings(study)
    if resume:
        folder = Path(folder)
    else:
        exact = folder is not None
        folder = claim_run_folder(Path(folder) if folder is not None else study.default_run_folder(), exact=exact,
                                  force=force)
        atomic_write_text(folder / STUDY_COPY, yaml.safe_dump(jsonable(settings), sort_keys=False, allow_unicode=True))
    journal = Journal(folder, study.names, resume=resume)
    sense = 1.0 if study.mechanism.objective.sense == "min" else -1.0

    evaluator = study.objective
    pool = None
    if study.spec.workers > 1:
        from .parallel import PoolEvaluator

        pool = evaluator = PoolEvaluator(study.objective, study.spec.model_dump(), study.file, study.spec.workers)

    stop = _StopRequest()

    def cost(designs: np.ndarray) -> np.ndarray:
        stop.check()
        batch = journal.next_replayed(designs)
        fresh = batch is None
        if fresh:
            batch = evaluator(designs)
        journal.write_batch(batch, write=fresh)
        stop.check()  # the batch is journaled: a safe point to stop
        return batch.cost

    def on_iteration(rec: IterationRecord) -> None:
        journal.write_iteration(rec.iteration, rec.evaluations, sense * rec.best_cost, rec.wall_s)
        if progress is not None:
            progress(rec, sense * rec.best_cost)

    offset = journal.replay_wall_s  # wall time already spent before a resume
    problem = Problem(cost, study.lower, study.upper, study.x0, study.termination, sense=sense, on_iteration=on_iteration,
                      clock=lambda: time.perf_counter() + offset)
    optimizer = OPTIMIZERS[study.spec.optimizer["name"]](study.optimizer_options)
    rng = np.random.default_rng(study.spec.seed)
    t0 = time.perf_counter() - offset
    status, error = "completed", None
    outcome = None
    try:
        with stop:
            outcome = optimizer.run(problem, rng)
    except KeyboardInterrupt:
        status = "interrupted"
    except OSError as exc:  # the disk filled up or went read-only under us
        status, error = "failed", f"{type(exc).__name__}: {exc}"
        raise OutputError(f"cannot write to {folder} ({exc.strerror or exc}); what was written before is kept") from None
    except Exception as exc:  # a bug: keep the journal, say so in the summary, re-raise
        status, error = "failed", f"{type(exc).__name__}: {exc}"
        raise
    finally:
        wall = time.perf_counter() - t0
        if pool is not None:
            pool.close()
        summary = build_summary(study, journal, settings, f_g, status, wall,
                                outcome.stop_reason if outcome else (problem.stop_reason or status), error,
                                restarts=outcome.restarts if outcome else None, iterations=problem.iteration)
        try:
            journal.close()
            atomic_write_json(folder / SUMMARY, summary)
        except OSError:
            if status == "completed":
                raise OutputError(f"cannot write the summary to {folder}; the journal written so far is kept") from None
    best = journal.best or {}
    result = StudyResult(folder, best.get("design", {}), best.get("value", float("nan")), bool(best.get("feasible", False)),
                         journal.n, summary["stop_reason"], wall, status, summary)
    if status == "interrupted":
        raise KeyboardInterrupt(result)
    return result


class _StopRequest:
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


def build_summary(study: Study, journal: Journal, settings: dict[str, Any], f_g: float, status: str, wall: float,
                  stop_reason: str, error: str | None, *, restarts: int | None, iterations: int) -> dict[str, Any]:
    obj = study.mechanism.objective
    units = dict(study.mechanism.units)
    best = journal.best
    return {
        "format": "penalopt.summary/1",
        "study": study.spec.name,
        "config_file": study.file,
        "status": status,
        "stop_reason": stop_reason,
        "error": error,
        "mechanism": study.mechanism.name,
        "objective": {"name": obj.name, "sense": obj.sense, "unit": obj.unit},
        "optimizer": study.spec.optimizer["name"],
        "seed": study.spec.seed,
        "best": best,
        "reference": {"design": dict(zip(study.names, study.objective.reference.tolist())), "value": f_g},
        "units": {**units, obj.name: obj.unit},
        "n_evaluations": journal.n,
        "evaluations_to_best": (best["evaluation"] + 1) if best else None,
        "n_iterations": iterations,
        "resumed": bool(journal.replay_iterations),
        "restarts": restarts,
        "model_calls": journal.model_calls,
        "outcomes": dict(sorted(journal.outcomes.items())),
        "wall_time_s": wall,
        "settings": settings,
        "versions": versions(),
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]) if sys.argv else "",
    }
