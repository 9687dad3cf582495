"""The Python API: ``minimize`` and ``evaluate``, in the spirit of ``scipy.optimize.minimize``.

A study can be given three ways:

* a study file: ``minimize("configs/hunt.yaml")``;
* a study mapping, with the keys of a study file: ``minimize({"name": …, "mechanism": …})``;
* a mechanism and its problem: ``minimize(mechanism=FiveBar, objective="torque",
  bounds={"a": (1, 5), …}, G={"a": 2, …}, optimizer="simplex", max_evaluations=2000)``
  where ``mechanism`` is a Mechanism class (a LoopMechanism subclass, say) or a name.

With a mechanism, an optimiser other than the simplex (which stops on its own
convergence test) gets ``max_evaluations=10_000`` unless a stopping test is given.

``minimize`` returns a StudyResult (best design as name → value, value, raw value,
feasibility, the best feasible design with its value and evaluation, stop reason, counts
by outcome, evaluations to best, ``history`` and ``evaluations`` as DataFrames) and writes
nothing unless ``out`` names a run folder.
Bad input raises ConfigError with the field it concerns, as the CLI reports it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .config import load_study, validate_study
from .errors import ConfigError
from .mechanisms import MECHANISMS
from .optimizers import Termination
from .registry import PluginError
from .run import ProgressFn
from .study import Study, StudyResult, build_study, check_reference, evaluate_design, run_study

_TERMINATION = tuple(Termination.model_fields)  # the stopping tests every optimiser shares


def study_from(study: str | Path | Mapping[str, Any] | Study | None = None, *, mechanism: type | str | None = None,
               objective: str | None = None, bounds: Mapping[str, Any] | None = None,
               G: Mapping[str, float] | Sequence[float] | None = None, optimizer: str | Mapping[str, Any] = "simplex",
               penalty: Mapping[str, Any] | None = None, mechanism_options: Mapping[str, Any] | None = None,
               start: Mapping[str, float] | None = None, seed: int | None = None, name: str | None = None,
               workers: int | None = None, overrides: Sequence[str] = (), **optimizer_options: Any) -> Study:
    """A resolved Study from any of the three forms (see the module's doc)."""
    if isinstance(study, Study):
        return study
    if study is not None and mechanism is not None:
        raise ConfigError("give a study (file or mapping) or a mechanism with its problem, not both", field="mechanism")
    extra = list(overrides) + ([f"seed={seed}"] if seed is not None else [])
    if isinstance(study, (str, Path)):
        spec = load_study(study, extra)
        file = str(study)
    elif isinstance(study, Mapping):
        from .config import apply_overrides

        file = "<study mapping>"
        spec = validate_study(apply_overrides(_plain(study), extra, file=file), file=file)
    elif mechanism is not None:
        file = "<minimize arguments>"
        data = _problem_mapping(mechanism, objective, bounds, G, optimizer, penalty, mechanism_options, start, name,
                                optimizer_options)
        if workers is not None:
            data["workers"] = workers
        from .config import apply_overrides

        spec = validate_study(apply_overrides(data, extra, file=file), file=file)
    else:
        raise ConfigError("nothing to optimise: give a study file, a study mapping, or mechanism=…", field="study")
    return build_study(spec, file=file)


def minimize(study: str | Path | Mapping[str, Any] | Study | None = None, *, out: str | Path | None = None,
             force: bool = False, progress: ProgressFn | None = None, **kwargs: Any) -> StudyResult:
    """Optimise the penalised objective of a study; see the module's doc for the forms of ``study``.

    ``out``: a run folder to write (evaluations.csv, history.csv, summary.json, study.yaml);
    by default nothing is written and the journal is kept in memory.
    """
    s = study_from(study, **kwargs)
    check_reference(s)
    return run_study(s, Path(out) if out is not None else None, force=force, progress=progress, write=out is not None)


def evaluate(study: str | Path | Mapping[str, Any] | Study | None = None, design: Any = None, **kwargs: Any):
    """Designs through the penalised objective.

    ``design``: a mapping name → value (parameters left out take G's value) gives one
    record (a dict, as ``penalopt evaluate`` prints); a sequence of mappings or a 2-D array
    (columns in parameter order) gives a DataFrame, one row per design.
    """
    s = study_from(study, **kwargs)
    g = dict(zip(s.names, s.objective.reference.tolist()))
    if design is None or isinstance(design, Mapping):
        point = {**g, **_checked_design(s, design or {})}
        return evaluate_design(s, point)
    if isinstance(design, np.ndarray):
        if np.atleast_2d(design).shape[1] != len(s.names):
            raise ConfigError(f"designs need {len(s.names)} columns ({', '.join(s.names)})", field="design")
        rows = [dict(zip(s.names, map(float, row))) for row in np.atleast_2d(design)]
    else:
        rows = [{**g, **_checked_design(s, d)} for d in design]
    records = [evaluate_design(s, r) for r in rows]
    flat = []
    for rec in records:
        row = {**rec["design"], **{k: rec[k] for k in ("value", "raw_value", "feasible", "reason", "distance",
                                                      "border_value", "nr_iterations", "model_calls")}}
        flat.append(row)
    return pd.DataFrame(flat)


def _checked_design(s: Study, design: Mapping[str, Any]) -> dict[str, float]:
    unknown = [k for k in design if k not in s.names]
    if unknown:
        raise ConfigError(f"unknown parameter(s) {', '.join(map(str, unknown))}; {s.mechanism.name} has: "
                          f"{', '.join(s.names)}", field="design")
    return {k: float(v) for k, v in design.items()}


def _plain(obj: Any) -> Any:
    """Mappings and sequences of a study as plain dicts and lists (copies), numbers as floats."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def _problem_mapping(mechanism, objective, bounds, G, optimizer, penalty, mechanism_options, start, name,
                     optimizer_options) -> dict[str, Any]:
    if isinstance(mechanism, type):
        try:
            ref = MECHANISMS.reference(mechanism)
        except PluginError as exc:
            raise ConfigError(str(exc), field="mechanism") from None
        names = [p.name for p in mechanism.parameters]
        objectives = list(mechanism.objectives)
    else:
        ref = str(mechanism)
        try:
            cls = MECHANISMS.resolve(ref)
        except PluginError as exc:
            raise ConfigError(str(exc), field="mechanism") from None
        names, objectives = [p.name for p in cls.parameters], list(cls.objectives)
    if objective is None:
        if len(objectives) != 1:
            raise ConfigError(f"name the objective: one of {', '.join(objectives)}", field="objective")
        objective = objectives[0]
    if bounds is None:
        raise ConfigError(f"bounds are needed for every parameter: {', '.join(names)}", field="bounds")
    parameters = {}
    for key, b in bounds.items():
        if isinstance(b, Mapping):
            parameters[key] = _plain(b)
        else:
            try:
                lo, hi = b
            except (TypeError, ValueError):
                raise ConfigError(f"{b!r}: a bound is (lower, upper) or {{lower: …, upper: …}}", field=f"bounds.{key}") from None
            parameters[key] = {"lower": float(lo), "upper": float(hi)}
    if G is None:
        raise ConfigError("G, a feasible reference design, is needed", field="G")
    if not isinstance(G, Mapping):
        values = list(np.asarray(G, dtype=float).ravel())
        if len(values) != len(names):
            raise ConfigError(f"G has {len(values)} values; {len(names)} parameters: {', '.join(names)}", field="G")
        G = dict(zip(names, values))
    opt = {"name": optimizer} if isinstance(optimizer, str) else _plain(optimizer)
    opt.update(_plain(optimizer_options))
    if not any(k in opt for k in _TERMINATION) and opt.get("name") != "simplex":
        opt["max_evaluations"] = 10_000
    data: dict[str, Any] = {
        "name": name or (mechanism.name if isinstance(mechanism, type) else ref.rsplit(":", 1)[-1]).replace(":", "-"),
        "mechanism": {"name": ref, "objective": objective, "options": _plain(mechanism_options or {})},
        "parameters": parameters,
        "penalty": {**_plain(penalty or {}), "G": _plain(dict(G))},
        "optimizer": opt,
    }
    if start is not None:
        data["start"] = _plain(dict(start))
    return data
