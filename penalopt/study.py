"""A resolved study, and the calls that run it: config → mechanism → penalty → optimiser → result.

``build_study`` turns a validated StudySpec into live objects (no run state: a Study
can be run any number of times); ``run_study`` runs it, writing the run folder;
``evaluate_design`` puts one design through the penalised objective.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from .atomic import atomic_write_json, atomic_write_text, jsonable
from .config import StudySpec, resolve_mechanism, resolve_optimizer, split_optimizer
from .errors import AssemblyError, ConfigError, OutputError
from .journal import Journal
from .mechanisms import AssemblySettings, Mechanism, MechanismContractError, PluginFault
from .mechanisms.base import MechanismOptionError
from .optimizers import Termination
from .optimizers.base import OptimizerOptions
from .penalty import PenalisedObjective, PenaltySettings
from .registry import import_roots, plugin_path
from .run import ProgressFn, build_summary, execute
from .runfolder import claim_run_folder, run_status
from .schema import STUDY_COPY, SUMMARY


@dataclass
class Study:
    spec: StudySpec
    file: str
    mechanism: Mechanism
    objective: PenalisedObjective
    lower: np.ndarray
    upper: np.ndarray
    x0: np.ndarray
    optimizer_class: type
    optimizer_options: OptimizerOptions
    termination: Termination
    multi: Any = None  # multiobjective.MultiObjectiveSetup where the study names several objectives

    @property
    def names(self) -> list[str]:
        return self.mechanism.parameter_names

    def design_vector(self, design: dict[str, float]) -> np.ndarray:
        return np.array([float(design[n]) for n in self.names])

    def default_run_folder(self) -> Path:
        return Path(self.spec.output) / self.spec.name / f"{_slug(self.spec.optimizer['name'])}-seed{self.spec.seed}"

    def objective_factory(self) -> "ObjectiveFactory":
        """A picklable callable that builds this study's penalised objective (for worker processes)."""
        roots = import_roots(type(self.mechanism)) + import_roots(self.optimizer_class)
        return ObjectiveFactory(self.spec.model_dump(), self.file, tuple(dict.fromkeys(roots)))


def _slug(name: str) -> str:
    """A plug-in optimiser's module:Class name as a folder name."""
    return name.rsplit(":", 1)[-1].rsplit(".", 1)[-1]


@dataclass(frozen=True)
class ObjectiveFactory:
    """Builds a study's penalised objective again, in a worker process, from plain data.

    ``sys_path``: the folders the study's plug-in modules were imported from in this process
    (registry.import_roots). A spawned worker puts those it lacks on its own sys.path before it
    calls the factory (parallel._init_worker): a module importable here only because a folder was
    put on sys.path, for a while or under a relative name, is then importable there too.
    """

    spec: dict[str, Any]
    file: str
    sys_path: tuple[str, ...] = ()

    def __call__(self) -> PenalisedObjective:
        return build_study(StudySpec.model_validate(self.spec), file=self.file).objective


@dataclass
class StudyResult:
    """What a run gives back, as scipy's OptimizeResult does: the best design and how it was found.

    ``best_feasible`` says whether the best design is feasible; past the border the
    penalised value f(B') + s·d can beat every built design, so the best feasible
    design is given apart (``best_feasible_design``, ``best_feasible_value``,
    ``best_feasible_evaluation``: summary.json's ``best_feasible`` record).
    ``history`` and ``evaluations`` are DataFrames with the columns of history.csv
    and evaluations.csv (read from the run folder, or kept in memory when the run
    wrote none).
    """

    folder: Path | None
    best_design: dict[str, float]
    best_value: float
    best_feasible: bool
    n_evaluations: int
    stop_reason: str
    wall_time_s: float
    status: str
    summary: dict[str, Any] = field(default_factory=dict)
    _journal: Journal | None = field(default=None, repr=False)

    # the names scipy users reach for
    @property
    def x(self) -> dict[str, float]:
        return self.best_design

    @property
    def fun(self) -> float:
        return self.best_value

    @property
    def success(self) -> bool:
        return self.status == "completed" and self.best_feasible

    @property
    def raw_value(self) -> float:
        return float((self.summary.get("best") or {}).get("raw_value", float("nan")))

    @property
    def best_feasible_design(self) -> dict[str, float]:
        """The best feasible design evaluated (name → value); empty when none was."""
        return dict((self.summary.get("best_feasible") or {}).get("design", {}))

    @property
    def best_feasible_value(self) -> float:
        """Its value, in the objective's own sense and unit; NaN when no feasible design was evaluated."""
        return float((self.summary.get("best_feasible") or {}).get("value", float("nan")))

    @property
    def best_feasible_evaluation(self) -> int | None:
        """Its row in evaluations.csv (from 0); None when no feasible design was evaluated."""
        return (self.summary.get("best_feasible") or {}).get("evaluation")

    @property
    def outcomes(self) -> dict[str, int]:
        return dict(self.summary.get("outcomes", {}))

    @property
    def evaluations_to_best(self) -> int | None:
        return self.summary.get("evaluations_to_best")

    @property
    def model_calls(self) -> int:
        return int(self.summary.get("model_calls", 0))

    @property
    def history(self) -> pd.DataFrame:
        return self._journal.history_frame()

    @property
    def evaluations(self) -> pd.DataFrame:
        return self._journal.evaluations_frame()


@contextlib.contextmanager
def _mechanism_errors(file: str):
    """A mechanism that cannot be built with the study's options: a ConfigError naming the field."""
    try:
        yield
    except MechanismOptionError as exc:
        where = f"mechanism.options.{exc.option}" if exc.option else "mechanism.options"
        raise ConfigError(str(exc), file=file, field=where) from None
    except MechanismContractError as exc:
        raise ConfigError(str(exc), file=file, field="mechanism.name") from None
    except (ValueError, TypeError) as exc:
        raise ConfigError(str(exc), file=file, field="mechanism.options") from None


def _box(spec: StudySpec, names: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Lower and upper bounds, G and the start point, in the mechanism's parameter order."""
    p = spec.penalty
    return (np.array([spec.parameters[n].lower for n in names]), np.array([spec.parameters[n].upper for n in names]),
            np.array([p.G[n] for n in names]), np.array([(spec.start or p.G)[n] for n in names]))


def build_study(spec: StudySpec, *, file: str = "") -> Study:
    cls = resolve_mechanism(spec, file=file)
    settings = AssemblySettings(iter_max=spec.penalty.iter_max, nr_tol=spec.penalty.nr_tol, eps=dict(spec.penalty.eps),
                                conditioning=spec.penalty.conditioning)
    if spec.mechanism.objectives is not None:
        return _build_multi(spec, file, cls, settings)
    with _mechanism_errors(file):
        mechanism = cls(spec.mechanism.objective, settings, spec.mechanism.options)
    lower, upper, g, x0 = _box(spec, mechanism.parameter_names)
    p = spec.penalty
    slope = next(iter(p.slope.values())) if isinstance(p.slope, dict) else p.slope  # {objective: s}
    penalty = _penalty_settings(p, g, slope)
    objective = PenalisedObjective(mechanism, lower, upper, penalty)
    options, termination = split_optimizer(spec, file=file)
    return Study(spec, file, mechanism, objective, lower, upper, x0, resolve_optimizer(spec, file=file), options,
                 termination)


def _penalty_settings(p, g: np.ndarray, slope: float) -> PenaltySettings:
    """The penalty's settings from the study's ``penalty`` section, G and the slope in force."""
    return PenaltySettings(reference=g, slope=slope, extension=p.extension, bound=p.bound, distance=p.distance,
                           bisection_tol=p.bisection_tol, max_bisections=p.max_bisections, strategy=p.strategy,
                           border_values=p.border_values or "at_border")


def _build_multi(spec: StudySpec, file: str, cls: type, settings: AssemblySettings) -> Study:
    """build_study for a study with several objectives (multiobjective.py)."""
    from .multiobjective import build_multi

    p = spec.penalty
    with _mechanism_errors(file):
        names = [q.name for q in cls.parameters_for(cls.validate_options(spec.mechanism.options))]
    lower, upper, g, x0 = _box(spec, names)
    penalty = _penalty_settings(p, g, 0.0)
    with _mechanism_errors(file):
        multi = build_multi(cls, list(spec.mechanism.objectives), settings, spec.mechanism.options, lower, upper,
                            penalty, p.slope, spec.hypervolume_reference)
    options, termination = split_optimizer(spec, file=file)
    return Study(spec, file, multi.objective.mechanism, multi.objective, lower, upper, x0,
                 resolve_optimizer(spec, file=file), options, termination, multi)


def check_reference(study: Study) -> float:
    """f(G), or a ConfigError on penalty.G that says which test failed there."""
    try:
        f_g = study.objective.reference_value()
        # a batch of two as well: a plug-in right for one design may still ignore the batch axis
        study.objective.assess(np.repeat(study.objective.reference[None, :], 2, axis=0), contain_plugin_faults=False)
        if study.multi is not None:
            study.multi.objective.reference_values()
        return f_g
    except AssemblyError as exc:
        raise ConfigError(f"{exc}; G must be a design that assembles", file=study.file, field="penalty.G") from None
    except MechanismContractError as exc:  # a plug-in's method fails (raises, wrong shape) at its first call
        at_g = f" at the reference point G ({exc.reason})" if isinstance(exc, PluginFault) else ""
        raise ConfigError(f"{exc}{at_g}", file=study.file, field="mechanism.name") from None


def evaluate_design(study: Study, design: dict[str, float]) -> dict[str, Any]:
    """One design through the penalised objective, as a plain record."""
    check_reference(study)
    batch = study.objective(study.design_vector(design)[None, :])
    names = study.names
    border = batch.border[0]
    multi = {} if study.multi is None else {  # several objectives: each value by its name
        "objectives": [{"name": o.name, "sense": o.sense, "unit": o.unit} for o in study.multi.objectives],
        "values": dict(zip(study.multi.names, batch.value[0].tolist())),
        "raw_values": dict(zip(study.multi.names, batch.raw_value[0].tolist())),
        "border_values": dict(zip(study.multi.names, batch.border_value[0].tolist()))}
    return jsonable({
        "design": design,
        "value": batch.value[0],
        "raw_value": batch.raw_value[0],
        "feasible": bool(batch.feasible[0]),
        "reason": batch.reason[0] or None,
        "reason_text": study.mechanism.describe_reason(batch.reason[0]) if batch.reason[0] else None,
        "distance": batch.distance[0],
        "border": dict(zip(names, border.tolist())) if np.isfinite(border).all() else None,
        "border_value": batch.border_value[0],
        "nr_iterations": int(batch.nr_iterations[0]),
        "model_calls": int(batch.model_calls[0]),
        "objective": {"name": study.mechanism.objective.name, "sense": study.mechanism.objective.sense,
                      "unit": study.mechanism.objective.unit},
        "units": study.mechanism.units,
        **multi,
    })


# penalty settings added after the paper's runs (results/paper); at their defaults they change nothing
_LATER_PENALTY_DEFAULTS = {"conditioning": "partitioned", "strategy": "border", "reference_update": "fixed"}


def resolved_settings(study: Study) -> dict[str, Any]:
    spec = study.spec.model_dump()
    spec["mechanism"]["options"] = study.mechanism.resolved_options()
    if spec["mechanism"].get("file") is not None:
        # the run folder's study.yaml must find the plug-in wherever the folder is read from
        spec["mechanism"]["file"] = str(plugin_path(spec["mechanism"]["file"], Path(study.file).parent if study.file else None))
    else:
        spec["mechanism"].pop("file", None)
    spec["penalty"]["eps"] = dict(study.mechanism.eps)
    for key in ("objective", "objectives"):  # the one of the two the study gives
        if spec["mechanism"].get(key) is None:
            spec["mechanism"].pop(key, None)
    if spec.get("hypervolume_reference") is None:
        spec.pop("hypervolume_reference", None)
    for key, default in _LATER_PENALTY_DEFAULTS.items():
        if spec["penalty"].get(key) == default:
            spec["penalty"].pop(key)  # at its default: kept out, so runs compare with those made before it existed
    spec["optimizer"] = {"name": study.spec.optimizer["name"], **study.optimizer_options.model_dump(),
                         **study.termination.model_dump()}
    return spec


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
    if run_status(folder) == "completed":
        raise OutputError(f"{folder}: this run is already complete; nothing to resume")
    return run_study(load_run(folder), folder, progress=progress, resume=True)


def run_study(study: Study, folder: Path | None = None, *, force: bool = False, progress: ProgressFn | None = None,
              resume: bool = False, write: bool = True) -> StudyResult:
    """Run the optimiser on the penalised objective; with ``write`` (the default) into a run folder.

    With ``resume`` the folder's journal is replayed first (see journal.Journal).
    Without ``write`` nothing touches the disk: the journal is kept in memory.
    """
    f_g = check_reference(study)
    settings = resolved_settings(study)
    if not write:
        folder = None
    elif resume:
        folder = Path(folder)
    else:
        exact = folder is not None
        folder = claim_run_folder(Path(folder) if folder is not None else study.default_run_folder(), exact=exact,
                                  force=force)
        atomic_write_text(folder / STUDY_COPY, yaml.safe_dump(jsonable(settings), sort_keys=False, allow_unicode=True))
    if study.multi is None:
        journal = Journal(folder, study.names, resume=resume,
                          references=study.spec.penalty.reference_update == "best_feasible")
    else:
        journal = study.multi.journal(folder, study.names, resume=resume)
    outcome = execute(study, journal, progress=progress)
    summary = build_summary(study, journal, settings, f_g, outcome)
    if study.multi is not None:
        summary.update(study.multi.summary(journal, study.names))
    try:
        journal.close()
        if folder is not None:
            if study.multi is not None:
                study.multi.write_front(folder, journal, study.names)
            atomic_write_json(folder / SUMMARY, summary)
    except OSError:
        if outcome.status == "completed":
            raise OutputError(f"cannot write the summary to {folder}; the journal written so far is kept") from None
    exc = outcome.exception
    if isinstance(exc, OSError):  # the disk filled up or went read-only under us
        raise OutputError(f"cannot write to {folder} ({exc.strerror or exc}); what was written before is kept") from None
    if exc is not None:
        raise exc
    best = journal.best or {}
    result = StudyResult(folder, best.get("design", {}), best.get("value", float("nan")), bool(best.get("feasible", False)),
                         journal.n, summary["stop_reason"], outcome.wall_s, outcome.status, summary, journal)
    if outcome.status == "interrupted":
        raise KeyboardInterrupt(result)
    return result
