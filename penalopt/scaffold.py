"""A complete, commented study file for any registered mechanism (``penalopt init``).

Everything written comes from the models it describes: the mechanism's
parameters, objectives, thresholds and options (its typed ``Options`` model when
it has one, else ``default_options``), the penalty schema's fields and defaults,
and the optimiser's ``Options`` model and the shared termination tests. A
mechanism may offer default bounds and a reference design, as class attributes
``default_bounds`` ({name: (lower, upper)}) and ``default_reference``
({name: value}) or as ``lower``/``upper``/``reference`` on its parameters; what
it does not offer is written as FILL, which validation lists by field.
"""

from __future__ import annotations

import difflib
import os
import re
import types
import typing
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel

from .config import FILL, PenaltySpec, StudySpec
from .errors import ConfigError
from .registry import PluginError
from .mechanisms import MECHANISMS
from .optimizers import OPTIMIZERS, Termination

DEFAULT_OPTIMIZER = "simplex"
DEFAULT_BUDGET = 20_000  # max_evaluations written for every optimiser
COMMENT_COLUMN = 34


def _scalar(value: Any) -> str:
    """A value as one YAML flow token."""
    if value == FILL:
        return FILL
    text = yaml.safe_dump(value, default_flow_style=True, allow_unicode=True, width=10_000).strip()
    return text[:-4].strip() if text.endswith("\n...") else text


def _line(indent: int, key: str, value: Any, comment: str = "") -> str:
    text = " " * indent + f"{key}: {_scalar(value)}" if value is not _BLOCK else " " * indent + f"{key}:"
    if comment:
        text = f"{text.ljust(COMMENT_COLUMN - 1)} # {comment}"
    return text


_BLOCK = object()  # a key whose value follows on the next lines


def _unwrap(annotation: Any) -> Any:
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    if typing.get_origin(annotation) in (typing.Union, types.UnionType) and len(args) == 1:
        return args[0]
    return annotation


def _constraints(info) -> str:
    """'≥ 0', 'one of: a, b', … from a pydantic field's annotation and metadata."""
    parts = []
    ann = _unwrap(info.annotation)
    if typing.get_origin(ann) is typing.Literal:
        parts.append("one of: " + ", ".join(str(a) for a in typing.get_args(ann)))
    for meta in info.metadata:
        for attr, sign in (("ge", "≥"), ("gt", ">"), ("le", "≤"), ("lt", "<")):
            bound = getattr(meta, attr, None)
            if bound is not None:
                parts.append(f"{sign} {bound:g}" if isinstance(bound, (int, float)) else f"{sign} {bound}")
    return ", ".join(parts)


def _field_default(info) -> Any:
    value = info.default_factory() if info.default_factory is not None else info.default
    if isinstance(value, BaseModel):  # a structured default (a robot's workspace grid): as the study writes it
        return value.model_dump()
    return value


def _field_comment(info, extra: str = "") -> str:
    desc = (info.description or "").strip()
    limits = _constraints(info)
    return "; ".join(p for p in (desc, f"{limits}" if limits else "", extra) if p)


def mechanism_options(cls) -> list[tuple[str, Any, str]]:
    """(name, default, comment) of a mechanism's options: from its Options model where it has one."""
    model = getattr(cls, "Options", None)
    fields = getattr(model, "model_fields", None)
    if fields:
        return [(name, _field_default(info), _field_comment(info)) for name, info in fields.items()]
    return [(name, value, "") for name, value in dict(getattr(cls, "default_options", {}) or {}).items()]


def _parameter_default(cls, p, key: str) -> Any:
    """A parameter's default lower/upper/reference, or FILL if the mechanism gives none."""
    value = getattr(p, key, None)
    if value is None:
        if key == "reference":
            value = (getattr(cls, "default_reference", None) or {}).get(p.name)
        else:
            bounds = (getattr(cls, "default_bounds", None) or {}).get(p.name)
            if bounds is not None:
                value = bounds[0] if key == "lower" else bounds[1]
    return FILL if value is None else float(value)


def _resolve(name: str, registry: dict, what: str, field: str, of: str = "") -> Any:
    if name not in registry:
        close = difflib.get_close_matches(name, list(registry), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ConfigError(f"unknown {what} {name!r}{of}{hint}; allowed: {', '.join(sorted(registry))}", field=field)
    return registry[name]


def resolve_mechanism_class(mechanism: str, file: str | Path | None = None):
    """The class ``penalopt init`` writes for: registered, module:Class, entry point, or a class in ``file``."""
    try:
        return MECHANISMS.resolve(mechanism, file=file)
    except PluginError as exc:
        raise ConfigError(str(exc), field="--file" if file is not None else "MECHANISM") from None


def default_objective(cls) -> str:
    return next(iter(cls.objectives))


def study_name(cls, objective: str) -> str:
    """MECHANISM-OBJECTIVE, in the characters a study name allows."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", f"{cls.name}-{objective}").lstrip("_.-") or "study"


def study_template(mechanism: str, objective: str | None = None, optimizer: str | None = None, *,
                   file: str | Path | None = None, study_dir: str | Path | None = None) -> str:
    """The text of a study file for ``mechanism``: every field, its default and a comment.

    ``file`` is a plug-in file defining the mechanism (as a path from here); the study
    names it relative to ``study_dir``, the folder the study file is written to.
    """
    cls = resolve_mechanism_class(mechanism, file)
    objectives = dict(cls.objectives)
    objective = objective or default_objective(cls)
    if objective not in objectives:
        _resolve(objective, objectives, "objective", "--objective", of=f" for {mechanism}")
    opt_name = optimizer or DEFAULT_OPTIMIZER
    try:
        opt_cls = OPTIMIZERS.resolve(opt_name)
    except PluginError as exc:
        raise ConfigError(str(exc), field="--optimizer") from None
    # a multi-objective optimiser: a study of every objective of the mechanism (docs/multiobjective.md)
    multi = bool(getattr(opt_cls, "multi_objective", False))
    if multi and cls.front_objectives:
        objectives = {name: objectives[name] for name in cls.front_objectives}
    if multi and len(objectives) < 2:
        raise ConfigError(f"{opt_name} optimises several objectives, and {cls.name} has one ({objective}); "
                          "choose a single-objective optimizer", field="--optimizer")
    t = _Template(cls, mechanism, objectives, objective, opt_name, opt_cls, multi)
    out = t.header(file) + t.mechanism(file, study_dir) + t.parameters() + t.penalty() + t.optimizer()
    out.append(_line(0, "seed", 1, "seeds every random draw: same seed, same results"))
    out.append(_line(0, "output", _field_default(StudySpec.model_fields["output"]), "folder of the run folders"))
    out.append(_line(0, "workers", _field_default(StudySpec.model_fields["workers"]), "processes evaluating each population"))
    return "\n".join(out) + "\n"


class _Template:
    """The blocks of a study file, each a list of lines (study_template joins them)."""

    def __init__(self, cls, mechanism, objectives, objective, opt_name, opt_cls, multi):
        self.cls, self.mechanism_name, self.objectives, self.objective = cls, mechanism, objectives, objective
        self.opt_name, self.opt_cls, self.multi = opt_name, opt_cls, multi
        self.obj = cls.objectives[objective]
        self.params = list(cls.parameters)
        self.bounds = {p.name: (_parameter_default(cls, p, "lower"), _parameter_default(cls, p, "upper"))
                       for p in self.params}
        self.reference = {p.name: _parameter_default(cls, p, "reference") for p in self.params}

    def header(self, file) -> list[str]:
        cls, multi, obj = self.cls, self.multi, self.obj
        todo = sum(v == FILL for b in self.bounds.values() for v in b) + sum(v == FILL for v in self.reference.values())
        plugin = f" --file {Path(file).as_posix()}" if file is not None else ""
        out = [f"# A study of the {cls.name} mechanism: {getattr(cls, 'description', '')}".rstrip(": "),
               f"# Written by `penalopt init {self.mechanism_name}{plugin}" + ("" if multi else f" --objective {self.objective}")
               + f" --optimizer {self.opt_name}`.",
               "# Check it with `penalopt validate FILE`, run it with `penalopt run FILE`."]
        if todo:
            out.append(f"# {todo} value{'s are' if todo > 1 else ' is'} marked {FILL}: replace each with a number "
                       "(validate lists those left).")
        out.append(_line(0, "name", study_name(cls, "front" if multi else self.objective),
                         "names the run folder OUTPUT/NAME/OPTIMIZER-seedN"))
        sense = "maximised" if obj.sense == "max" else "minimised"
        out.append(_line(0, "description", f"{cls.name}, " + (" against ".join(self.objectives) if multi
                                                              else f"{obj.name} ({sense})")))
        return out

    def mechanism(self, file, study_dir) -> list[str]:
        obj, multi = self.obj, self.multi
        out = [_line(0, "mechanism", _BLOCK),
               _line(2, "name", self.mechanism_name, "" if file is None else "the class defined in the file below")]
        if file is not None:
            where = os.path.relpath(Path(file).resolve(), Path(study_dir or ".").resolve())
            out.append(_line(2, "file", Path(where).as_posix(), "the plug-in, relative to this study file"))
        others = [f"{o.name} ({o.sense}, {o.unit})" for o in self.cls.objectives.values() if o.name != self.objective]
        sense = "maximised" if obj.sense == "max" else "minimised"
        if multi:
            out.append(_line(2, "objectives", list(self.objectives), "several objectives: "
                             + ", ".join(f"{o.name} ({o.sense}, {o.unit})" for o in self.objectives.values())))
        else:
            out.append(_line(2, "objective", self.objective, f"{sense}, {obj.unit}: {obj.description}"))
        if others and not multi:
            out.append(" " * 2 + f"# other objectives: {', '.join(others)}")
        options = mechanism_options(self.cls)
        if options:
            out.append(_line(2, "options", _BLOCK, "the mechanism's own settings, defaults shown"))
            out.extend(_line(4, name, value, comment) for name, value, comment in options)
        else:
            out.append(_line(2, "options", {}, "this mechanism has no options"))
        return out

    def parameters(self) -> list[str]:
        out = [_line(0, "parameters", _BLOCK, "the box the optimiser searches, in each parameter's unit")]
        b = self.bounds
        rows = [(f"  {p.name}: {{lower: {_scalar(b[p.name][0])}, upper: {_scalar(b[p.name][1])}, "
                 f"unit: {_scalar(p.unit)}}}", p.description) for p in self.params]
        width = max(len(text) for text, _ in rows) + 1
        out.extend(text.ljust(width) + (f"# {desc}" if desc else "").rstrip() for text, desc in rows)
        out.append(_line(0, "start", None, "optional start design {name: value, …}; null: start at G"))
        return out

    def penalty(self) -> list[str]:
        pen = PenaltySpec.model_fields
        out = [_line(0, "penalty", _BLOCK), _line(2, "G", _BLOCK, pen["G"].description + "; it must assemble")]
        out.extend(_line(4, p.name, self.reference[p.name], p.unit) for p in self.params)
        if self.multi:
            out.append(_line(2, "slope", {o: _field_default(pen["slope"]) for o in self.objectives},
                             "s ≥ 0 of each objective, in its unit per unit of d"))
        else:
            out.append(_line(2, "slope", _field_default(pen["slope"]),
                             _field_comment(pen["slope"], f"here {self.obj.unit} per unit of d")))
        out.append(_line(2, "eps", _BLOCK if self.cls.thresholds else {}, pen["eps"].description))
        out.extend(_line(4, t.name, float(t.default), f"[{t.unit}] {t.description}") for t in self.cls.thresholds)
        out.extend(_line(2, key, _field_default(pen[key]), _field_comment(pen[key]))
                   for key in pen if key not in ("G", "slope", "eps"))
        return out

    def optimizer(self) -> list[str]:
        out = []
        if self.multi:
            out.append(_line(0, "hypervolume_reference", None, "{objective: value}: where the front's hypervolume is "
                             "measured from; null: f(G)"))
        out += [_line(0, "optimizer", _BLOCK),
                _line(2, "name", self.opt_name, "one of: " + ", ".join(sorted(OPTIMIZERS.available())))]
        out.extend(_line(2, key, _field_default(info), _field_comment(info))
                   for key, info in self.opt_cls.Options.model_fields.items())
        out.append("  # stopping tests, shared by every optimiser: any one that is set ends the run (null: not used)")
        for key, info in Termination.model_fields.items():
            value = DEFAULT_BUDGET if key == "max_evaluations" else _field_default(info)
            out.append(_line(2, key, value, _field_comment(info)))
        return out
