"""Study files: the YAML schema, loading, overrides and every check a user can fail.

Every problem is reported as a ConfigError that names the file, the field (as
a dotted path) and what is allowed. Loading never constructs Python objects
from YAML tags (safe loading) and refuses duplicate keys.

The schema is checked before anything of the mechanisms or optimisers is imported
(the registries and their numpy, numba and scipy come after), so that a file
refused by it is refused at once.
"""

from __future__ import annotations

import difflib
import math
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from .errors import ConfigError
from .registry import PluginError
from .registry import names as registry_names


# -- YAML loading ----------------------------------------------------------------------
class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that refuses a key given twice in one mapping."""


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False):
    seen: set = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark
            )
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def load_yaml(path: Path) -> dict[str, Any]:
    where = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError("file not found", file=where) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read the file ({exc.__class__.__name__}: {exc})", file=where) from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"not valid YAML{at}: {problem}", file=where) from None
    if data is None:
        raise ConfigError("the file is empty; a study is a mapping with name, mechanism, parameters, penalty, optimizer", file=where)
    if not isinstance(data, dict):
        raise ConfigError(f"a study file must be a mapping of keys, not a {type(data).__name__}", file=where)
    return data


def parse_override(text: str) -> tuple[list[str], Any]:
    """'penalty.slope=50' -> (['penalty', 'slope'], 50); the value is read as YAML."""
    if "=" not in text:
        raise ConfigError(f"override {text!r} must look like key.path=value", field="--set")
    key, _, raw = text.partition("=")
    path = [p for p in key.strip().split(".")]
    if not key.strip() or any(not p for p in path):
        raise ConfigError(f"override {text!r} has an empty key", field="--set")
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError:
        raise ConfigError(f"override {text!r}: the value is not valid YAML", field="--set") from None
    return path, value


def apply_overrides(data: dict[str, Any], overrides: list[str], *, file: str) -> dict[str, Any]:
    for text in overrides:
        path, value = parse_override(text)
        node = data
        for i, part in enumerate(path[:-1]):
            nxt = node.get(part) if isinstance(node, dict) else None
            if nxt is None:
                nxt = {}
                node[part] = nxt
            if not isinstance(nxt, dict):
                raise ConfigError(f"cannot set {text!r}: {'.'.join(path[: i + 1])} is not a mapping", file=file, field=".".join(path))
            node = nxt
        node[path[-1]] = value
    return data


# -- schema ----------------------------------------------------------------------------
class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class MechanismSpec(_Strict):
    name: str  # a registered name, module:Class, an entry point, or the class's name in ``file``
    file: str | None = None  # a Python file defining the mechanism, relative to the study file
    objective: str | None = None  # one objective, or …
    objectives: list[str] | None = None  # … several: a multi-objective study (multiobjective.py)
    options: dict[str, Any] = Field(default_factory=dict)


class BoundSpec(_Strict):
    lower: float
    upper: float
    unit: str | None = None  # optional; if given it must match the mechanism's unit


class PenaltySpec(_Strict):
    G: dict[str, float] = Field(description="the feasible reference design: every bisection runs from G towards the design")
    slope: float | dict[str, float] = Field(
        100.0, description="s ≥ 0, objective units per unit of distance past the border; several objectives: one "
        "number for all or a mapping objective → s")
    eps: dict[str, float] = Field(default_factory=dict, description="the mechanism's thresholds ε (defaults where left out)")
    iter_max: int = Field(20, ge=1, le=10_000, description="Newton–Raphson cap iter_M: a solve converges in fewer updates")
    nr_tol: float = Field(1e-10, gt=0, description="Newton–Raphson tolerance on the scaled residual")
    extension: Literal["linear", "discontinuous"] = Field(
        "linear", description="linear: f(B') worsened by s·d past the border B' found by bisection; discontinuous: bound worsened by s·d from G (no bisection)")
    bound: float | None = Field(None, description="discontinuous extension, death, static and deb strategies: a value no better than any feasible design's")
    conditioning: Literal["partitioned", "scaled", "global"] = Field(
        "partitioned", description="loop mechanisms: the measure the ε test reads: partitioned |det J_v|, scaled |det J_v|/∏‖J_i‖, global σ_min of [J_u J_v]")
    distance: Literal["scaled", "raw"] = Field("scaled", description="d measured in bound ranges (scaled) or parameter units (raw)")
    bisection_tol: float = Field(1e-6, gt=0, description="the bisection along [G, X] stops when its bracket is this short (in the distance measure)")
    max_bisections: int = Field(60, ge=1, le=200, description="cap on the bisection steps")
    border_values: Literal["at_border", "every_step"] | None = Field(
        None, description="the border search asks the objective at B' alone, one more model call (null or at_border), "
        "or at each of its steps (every_step: no call after the last one; pays where the value comes with the "
        "assembly, as on the engine's mechanisms)")
    strategy: Literal["border", "death", "static", "deb", "banded"] = Field(
        "border", description="what an infeasible design is worth: border (the method), death, static, deb (Deb's rules) or banded (fixed bands by what failed); docs/strategies.md")
    reference_update: Literal["fixed", "best_feasible"] = Field(
        "fixed", description="fixed G, or G moved to the best feasible design between iterations (border strategy only)")


class StudySpec(_Strict):
    name: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
    description: str = ""
    mechanism: MechanismSpec
    parameters: dict[str, BoundSpec]
    start: dict[str, float] | None = None
    penalty: PenaltySpec
    optimizer: dict[str, Any]
    seed: int = Field(0, ge=0, le=2**63 - 1)
    output: str = "results"
    workers: int = Field(1, ge=1, le=1024)
    # multi-objective studies: the point the hypervolume is measured from (objective → value, each
    # in its own sense and unit); default f(G)
    hypervolume_reference: dict[str, float] | None = None

    @field_validator("optimizer")
    @classmethod
    def _has_name(cls, v: dict[str, Any]) -> dict[str, Any]:
        if "name" not in v:
            raise ValueError("needs a name: one of " + ", ".join(sorted(registry_names("penalopt.optimizers"))))
        return v


def _loc(loc: tuple) -> str:
    return ".".join(str(p) for p in loc)


def _suggest(word: str, choices) -> str:
    close = difflib.get_close_matches(str(word), list(choices), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _pydantic_error(exc: ValidationError, file: str, prefix: str = "", allowed: dict[str, list[str]] | None = None) -> ConfigError:
    errors = exc.errors()
    err = errors[0]
    field = _loc(err["loc"])
    if prefix:
        field = f"{prefix}.{field}" if field else prefix
    if err["type"] == "extra_forbidden":
        parent = _loc(err["loc"][:-1])
        names = (allowed or {}).get(parent, [])
        msg = f"unknown key{_suggest(err['loc'][-1], names)}" + (f"; allowed: {', '.join(names)}" if names else "")
    elif err["type"] == "missing":
        msg = "is required"
    else:
        msg = err["msg"]
        if "input" in err and not isinstance(err["input"], (dict, list)):
            msg += f" (got {err['input']!r})"
    more = f" (and {len(errors) - 1} more problem{'s' if len(errors) > 2 else ''})" if len(errors) > 1 else ""
    return ConfigError(msg + more, file=file, field=field)


def _allowed_keys() -> dict[str, list[str]]:
    return {
        "": list(StudySpec.model_fields),
        "mechanism": list(MechanismSpec.model_fields),
        "penalty": list(PenaltySpec.model_fields),
    }


def _check_finite(node: Any, path: str, file: str) -> None:
    if isinstance(node, dict):
        for k, v in node.items():
            _check_finite(v, f"{path}.{k}" if path else str(k), file)
    elif isinstance(node, list):
        for i, v in enumerate(node):
            _check_finite(v, f"{path}[{i}]", file)
    elif isinstance(node, float) and not math.isfinite(node):
        raise ConfigError(f"must be a finite number (got {node})", file=file, field=path)
    elif isinstance(node, float) and abs(node) > 1e300:
        raise ConfigError(f"number too large (got {node})", file=file, field=path)


FILL = "FILL"  # what `penalopt init` writes where the user must give a value


def unfilled_fields(node: Any, path: str = "") -> list[str]:
    """Dotted paths of every value still holding the FILL placeholder."""
    if isinstance(node, dict):
        return [f for k, v in node.items() for f in unfilled_fields(v, f"{path}.{k}" if path else str(k))]
    if isinstance(node, list):
        return [f for i, v in enumerate(node) for f in unfilled_fields(v, f"{path}[{i}]")]
    return [path] if node == FILL else []


def validate_study(data: dict[str, Any], *, file: str) -> StudySpec:
    """Schema checks plus the checks that need the registries (names, bounds, G inside)."""
    spec = _schema(data, file)
    mech = resolve_mechanism(spec, file=file)
    _check_objectives(spec, mech, file)
    resolve_option_paths(spec, mech, file=file)
    units = _parameter_units(spec, mech, file)
    _check_design(spec, units, {k: 0.0 for k in spec.parameters}, "parameters", file, inside=False)
    _check_bounds(spec, units, file)
    _check_design(spec, units, spec.penalty.G, "penalty.G", file, inside=True)
    if spec.start is not None:
        _check_design(spec, units, spec.start, "start", file, inside=True)
    _check_penalty(spec, mech, file)
    split_optimizer(spec, file=file)
    _check_strategy(spec, resolve_optimizer(spec, file=file), file)
    return spec


def _schema(data: dict[str, Any], file: str) -> StudySpec:
    """The study's own schema: no field left to fill, finite numbers, the pydantic model."""
    todo = unfilled_fields(data)
    if todo:
        raise ConfigError(f"{len(todo)} field{'s' if len(todo) > 1 else ''} left to fill (replace {FILL} with a value): "
                          + ", ".join(todo), file=file)
    _check_finite(data, "", file)
    try:
        return StudySpec.model_validate(data)
    except ValidationError as exc:
        raise _pydantic_error(exc, file, allowed=_allowed_keys()) from None


def _parameter_units(spec: StudySpec, mech: type, file: str) -> dict[str, str]:
    """{name: unit} of the mechanism's parameters under the study's options (which may define them)."""
    from .mechanisms.base import MechanismOptionError

    try:
        parameters = mech.parameters_for(mech.validate_options(spec.mechanism.options))
    except MechanismOptionError as exc:
        raise ConfigError(str(exc), file=file, field=f"mechanism.options.{exc.option}" if exc.option else "mechanism.options") from None
    return {p.name: p.unit for p in parameters}


def _check_design(spec: StudySpec, units: dict[str, str], design: dict[str, float], field: str, file: str,
                  *, inside: bool) -> None:
    """Every parameter named once and known; with ``inside``, within the study's bounds."""
    mname, names = spec.mechanism.name, list(units)
    for key in design:
        if key not in units:
            raise ConfigError(f"unknown parameter {key!r}{_suggest(key, names)}; {mname} has: {', '.join(names)}",
                              file=file, field=f"{field}.{key}")
    missing = [n for n in names if n not in design]
    if missing:
        raise ConfigError(f"missing parameter(s) {', '.join(missing)}; {mname} needs all of: {', '.join(names)}",
                          file=file, field=field)
    if inside:
        for n in names:
            b = spec.parameters[n]
            if not b.lower <= design[n] <= b.upper:
                raise ConfigError(f"{design[n]} {units[n]} is outside the bounds [{b.lower}, {b.upper}] {units[n]}",
                                  file=file, field=f"{field}.{n}")


def _check_bounds(spec: StudySpec, units: dict[str, str], file: str) -> None:
    for n, b in spec.parameters.items():
        if not b.lower < b.upper:
            raise ConfigError(f"lower ({b.lower}) must be smaller than upper ({b.upper})", file=file, field=f"parameters.{n}")
        if b.unit is not None and b.unit != units[n]:
            raise ConfigError(f"unit {b.unit!r} does not match the mechanism's unit {units[n]!r} (values are read in {units[n]})",
                              file=file, field=f"parameters.{n}.unit")


def _check_penalty(spec: StudySpec, mech: type, file: str) -> None:
    """The ε named are the mechanism's and positive; its conditioning; a bound where one is needed."""
    mname = spec.mechanism.name
    thresholds = {t.name: t for t in mech.thresholds}
    for key, val in spec.penalty.eps.items():
        if key not in thresholds:
            raise ConfigError(f"unknown threshold {key!r}{_suggest(key, thresholds)}; {mname} has: "
                              + ", ".join(f"{t.name} [{t.unit}]" for t in mech.thresholds), file=file, field=f"penalty.eps.{key}")
        if not val > 0:
            raise ConfigError(f"must be > 0 (got {val})", file=file, field=f"penalty.eps.{key}")
    if spec.penalty.conditioning not in mech.conditionings:
        raise ConfigError(f"{spec.penalty.conditioning!r} is not offered by {mname}; allowed: {', '.join(mech.conditionings)}",
                          file=file, field="penalty.conditioning")
    if spec.penalty.extension == "discontinuous" and spec.penalty.bound is None:
        raise ConfigError("the discontinuous extension needs a bound: a value no better than any feasible design's",
                          file=file, field="penalty.bound")


def _check_objectives(spec: StudySpec, mech: type, file: str) -> None:
    """One objective or a list of several, each the mechanism's; the slope and the hypervolume's
    reference point fit them."""
    m, allowed = spec.mechanism, ", ".join(mech.objectives)
    if (m.objective is None) == (m.objectives is None):
        raise ConfigError("give either objective (one name) or objectives (a list of two or more); allowed: " + allowed,
                          file=file, field="mechanism.objective")
    names = [m.objective] if m.objectives is None else m.objectives
    where = "mechanism.objective" if m.objectives is None else "mechanism.objectives"
    for i, name in enumerate(names):
        if name not in mech.objectives:
            at = where if m.objectives is None else f"{where}[{i}]"
            raise ConfigError(f"unknown objective {name!r} for {m.name}{_suggest(name, mech.objectives)}; allowed: {allowed}",
                              file=file, field=at)
    if m.objectives is not None and (len(names) < 2 or len(set(names)) != len(names)):
        raise ConfigError(f"needs two or more different objectives (got {names}); for one, write objective: NAME",
                          file=file, field=where)
    slope = spec.penalty.slope
    slopes = slope if isinstance(slope, dict) else {n: slope for n in names}
    if isinstance(slope, dict) and sorted(slope) != sorted(names):
        raise ConfigError(f"a mapping of slopes must name each objective once: {', '.join(names)} (got "
                          f"{', '.join(slope) or 'none'})", file=file, field="penalty.slope")
    for name, s in slopes.items():
        if not s >= 0:
            raise ConfigError(f"must be greater than or equal to 0 (got {s})", file=file,
                              field=f"penalty.slope.{name}" if isinstance(slope, dict) else "penalty.slope")
    ref = spec.hypervolume_reference
    if ref is not None and (m.objectives is None or sorted(ref) != sorted(names)):
        raise ConfigError("a point in objective space for multi-objective studies: one value per objective of "
                          f"mechanism.objectives ({', '.join(names)})", file=file, field="hypervolume_reference")
    if m.objectives is not None:
        p = spec.penalty
        for key, value, wanted in (("strategy", p.strategy, "border"), ("extension", p.extension, "linear"),
                                   ("reference_update", p.reference_update, "fixed"),
                                   ("border_values", p.border_values or "at_border", "at_border")):
            if value != wanted:
                raise ConfigError(f"a multi-objective study uses {key}: {wanted} (got {value})", file=file,
                                  field=f"penalty.{key}")


def objective_names(spec: StudySpec) -> list[str]:
    """The objectives a study names, one or several."""
    return [spec.mechanism.objective] if spec.mechanism.objectives is None else list(spec.mechanism.objectives)


def resolve_mechanism(spec: StudySpec, *, file: str = "") -> type:
    """The mechanism class a study names (registered, module:Class, entry point or file)."""
    from .mechanisms import MECHANISMS

    base_dir = Path(file).parent if file else None
    try:
        return MECHANISMS.resolve(spec.mechanism.name, file=spec.mechanism.file, base_dir=base_dir)
    except PluginError as exc:
        field = "mechanism.file" if exc.in_file else "mechanism.name"
        raise ConfigError(str(exc), file=file, field=field) from None


def resolve_option_paths(spec: StudySpec, mech: type, *, file: str = "") -> None:
    """Options the mechanism reads as files (``path_options``) made absolute, relative to the study file."""
    base = Path(file).parent if file else Path(".")
    for key in getattr(mech, "path_options", ()):
        value = spec.mechanism.options.get(key)
        if isinstance(value, str):
            path = Path(value).expanduser()
            if not path.is_absolute():
                path = base / path
            if not path.is_file():
                raise ConfigError(f"file not found: {value!r} (read relative to the study file's folder {str(base)!r})",
                                  file=file, field=f"mechanism.options.{key}")
            spec.mechanism.options[key] = str(path.resolve())


def resolve_optimizer(spec: StudySpec, *, file: str = "") -> type:
    """The optimiser class a study names (registered, module:Class or entry point)."""
    from .optimizers import OPTIMIZERS

    name = spec.optimizer["name"]
    if not isinstance(name, str):
        raise ConfigError(f"must be one name, not a {_kind(name)}; allowed: {', '.join(sorted(OPTIMIZERS))}",
                          file=file, field="optimizer.name")
    try:
        return OPTIMIZERS.resolve(spec.optimizer["name"])
    except PluginError as exc:
        raise ConfigError(str(exc), file=file, field="optimizer.name") from None


def _kind(value: Any) -> str:
    return {list: "list", dict: "mapping"}.get(type(value), type(value).__name__)


def _check_strategy(spec: StudySpec, optimizer: type, file: str) -> None:
    """The constraint strategy, the moving G and the optimiser must fit together."""
    p = spec.penalty
    multi = spec.mechanism.objectives is not None
    if multi != bool(getattr(optimizer, "multi_objective", False)):
        from .optimizers import OPTIMIZERS

        kind = "several objectives" if multi else "one objective"
        fit = sorted(n for n, c in OPTIMIZERS.items() if bool(getattr(c, "multi_objective", False)) == multi)
        raise ConfigError(f"{optimizer.name} does not optimise {kind}; with {kind} use: {', '.join(fit)}", file=file,
                          field="optimizer.name")
    rank_based = bool(getattr(optimizer, "rank_based", False))
    if p.strategy in ("static", "deb") and p.bound is None:
        raise ConfigError(f"the {p.strategy} strategy needs a bound: a value no better than any feasible design's",
                          file=file, field="penalty.bound")
    if p.strategy == "deb" and not rank_based:
        raise ConfigError(f"Deb's feasibility rules rank designs, and {optimizer.name} uses cost differences; "
                          "use them with a rank-based optimizer: " + ", ".join(_rank_based()), file=file,
                          field="penalty.strategy")
    if p.strategy == "death" and p.bound is None and not rank_based:
        raise ConfigError(f"a death penalty without a bound gives +inf, which {optimizer.name} cannot take; "
                          f"give penalty.bound or use a rank-based optimizer: {', '.join(_rank_based())}",
                          file=file, field="penalty.bound")
    if p.reference_update != "fixed" and p.strategy != "border":
        raise ConfigError(f"reference_update: {p.reference_update} moves G, which only the border strategy uses "
                          f"(strategy is {p.strategy})", file=file, field="penalty.reference_update")


def _rank_based() -> list[str]:
    from .optimizers import OPTIMIZERS

    return sorted(n for n, c in OPTIMIZERS.items() if getattr(c, "rank_based", False))


def split_optimizer(spec: StudySpec, *, file: str = ""):
    """(optimizer options model, Termination) from the optimizer mapping."""
    from .optimizers import Termination

    cls = resolve_optimizer(spec, file=file)
    raw = {k: v for k, v in spec.optimizer.items() if k != "name"}
    term_keys = set(Termination.model_fields)
    term = {k: v for k, v in raw.items() if k in term_keys}
    own = {k: v for k, v in raw.items() if k not in term_keys}
    allowed = sorted(set(cls.Options.model_fields) | term_keys)
    try:
        termination = Termination.model_validate(term)
    except ValidationError as exc:
        raise _pydantic_error(exc, file, prefix="optimizer") from None
    try:
        options = cls.Options.model_validate(own)
    except ValidationError as exc:
        raise _pydantic_error(exc, file, prefix="optimizer", allowed={"": ["name", *allowed]}) from None
    for key in ("max_evaluations", "max_generations", "stall_generations", "max_model_calls"):
        value = getattr(termination, key)
        if value is not None and value < 1:
            raise ConfigError(f"must be ≥ 1 (got {value})", file=file, field=f"optimizer.{key}")
    if termination.max_wall_seconds is not None and not termination.max_wall_seconds > 0:
        raise ConfigError("must be > 0", file=file, field="optimizer.max_wall_seconds")
    stops = tuple(k for k in Termination.model_fields if k != "stall_tol")  # each can end a run alone
    if all(getattr(termination, k) is None for k in stops) and not getattr(cls, "self_terminating", False):
        raise ConfigError(f"needs at least one stopping test: {', '.join(stops[:-1])} or {stops[-1]}",
                          file=file, field="optimizer")
    return options, termination


def load_study(path: str | Path, overrides: list[str] | None = None) -> StudySpec:
    path = Path(path)
    data = load_yaml(path)
    overrides = list(overrides or [])
    data = apply_overrides(data, overrides, file=str(path))
    try:
        return validate_study(data, file=str(path))
    except ConfigError as exc:
        # a field set on the command line: say so, the file is not where the value came from
        for text in overrides:
            key = text.partition("=")[0].strip()
            if exc.field and (exc.field == key or exc.field.startswith(key + ".") or key.startswith(exc.field + ".")):
                raise ConfigError(f"{exc.detail} (from --set {text})", file=exc.file, field=exc.field) from None
        raise
