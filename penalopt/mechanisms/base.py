"""What a mechanism offers the penalty layer: parameters, objectives, a batched evaluation.

A mechanism knows nothing of penalties or optimisers. It takes a batch of
designs (rows, in the units its parameters declare) and says, for each, whether
the loops close at every configuration the objective needs, how well
conditioned J_v is there, whether its own design constraints hold, and the
objective's value where all of that is true.

Each mechanism owns what is its own: its options (a pydantic model, unknown keys
refused), the texts of its reason codes, and what it offers beyond ``evaluate``
(a probe, a cheap margin, a drawing), declared once in its ``capabilities`` and
checked against its methods when the class is loaded.
Most mechanisms do not subclass this directly but ``LoopMechanism``
(``penalopt.mechanisms.loop``), which closes the loops for them.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError, create_model

from ..errors import PenaloptError

Sense = Literal["min", "max"]
Conditioning = Literal["partitioned", "scaled", "global"]


class MechanismContractError(PenaloptError):
    """A mechanism returned something its protocol does not allow (wrong shape or type)."""


class PluginFault(MechanismContractError):
    """A plug-in's own method raised, or returned what the protocol does not allow, for a batch.

    ``fault`` is ``shape`` (wrong shape), ``dtype`` (not real numbers: None, text, objects,
    complex) or the class of the exception raised. The penalty evaluates the batch again design
    by design and marks the designs that cause it infeasible with ``reason``.
    """

    def __init__(self, message: str, method: str, fault: str):
        super().__init__(message)
        self.method = method
        self.fault = fault

    def __reduce__(self):  # raised in a pool's worker, it reaches the parent whole
        return type(self), (str(self), self.method, self.fault)

    @property
    def reason(self) -> str:
        return f"model_error@{self.method}:{self.fault}"


def _is_plugin_code(fn) -> bool:
    """Whether a callable (a bound method, say) was defined outside penalopt."""
    module = getattr(fn, "__module__", None) or ""
    return module != "penalopt" and not module.startswith("penalopt.")


@dataclass(frozen=True)
class Parameter:
    name: str
    unit: str
    description: str = ""


@dataclass(frozen=True)
class Objective:
    name: str
    sense: Sense
    unit: str
    description: str = ""


@dataclass(frozen=True)
class Threshold:
    """A conditioning or design-constraint threshold (an ε of the method) with its unit."""

    name: str
    unit: str
    default: float
    description: str = ""


class MechanismOptionError(ValueError):
    """A mechanism option is unknown or has a value its model refuses; ``option`` names it."""

    def __init__(self, message: str, option: str | None = None):
        super().__init__(message)
        self.option = option

    @classmethod
    def from_validation(cls, exc: ValidationError, allowed: list[str]) -> "MechanismOptionError":
        import difflib

        err = exc.errors()[0]
        option = ".".join(str(p) for p in err["loc"]) or None
        if err["type"] == "extra_forbidden":
            close = difflib.get_close_matches(str(err["loc"][-1]), allowed, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            return cls(f"unknown option {option!r}{hint}; allowed: {', '.join(allowed)}", option)
        got = f" (got {err['input']!r})" if "input" in err and not isinstance(err["input"], (dict, list)) else ""
        return cls(f"option {option!r}: {err['msg']}{got}", option)


class MechanismOptions(BaseModel):
    """Base of a mechanism's own options: typed, defaults given, unknown keys refused."""

    model_config = ConfigDict(extra="forbid")


@dataclass
class MechanismResult:
    """Per-design outcome of one batched evaluation (arrays of length n)."""

    feasible: np.ndarray  # bool
    value: np.ndarray  # objective value, NaN where not feasible
    raw_value: np.ndarray  # objective where the loops close (NaN where they do not)
    reason: np.ndarray  # object array of str, "" where feasible
    nr_iterations: np.ndarray  # int, Newton–Raphson updates summed over configurations
    conditioning: np.ndarray  # smallest conditioning measure met (the ε-tested quantity)
    # optional, for the penalty's border search: a continuous measure of feasibility, ≥ 0 where
    # feasible and < 0 where not (NaN where the mechanism has none), and the configuration that
    # failed (−1: none or unknown), which a mechanism with Capabilities.probe can test first next time
    margin: np.ndarray | None = None
    fail_index: np.ndarray | None = None

    def __post_init__(self):
        n = len(self.feasible)
        if self.margin is None:
            self.margin = np.full(n, np.nan)
        if self.fail_index is None:
            self.fail_index = np.full(n, -1, dtype=np.int64)

    @classmethod
    def empty(cls, n: int) -> "MechanismResult":
        return cls(
            feasible=np.zeros(n, dtype=bool),
            value=np.full(n, np.nan),
            raw_value=np.full(n, np.nan),
            reason=np.full(n, "", dtype=object),
            nr_iterations=np.zeros(n, dtype=np.int64),
            conditioning=np.full(n, np.nan),
        )


@dataclass(frozen=True)
class AssemblySettings:
    """Newton–Raphson and conditioning settings shared by every mechanism."""

    iter_max: int = 20
    nr_tol: float = 1e-10
    eps: dict[str, float] = field(default_factory=dict)
    conditioning: Conditioning = "partitioned"


@dataclass(frozen=True)
class Capabilities:
    """What a mechanism offers beyond ``evaluate``, declared once on its class (``capabilities``)
    and checked against the methods it defines when the class is loaded (``capability_problems``);
    penalopt then reads the declaration and never looks for the methods. Whether it runs
    compiled is its ``runs``."""

    # evaluate(designs, need_value, probe=…): with only feasibility asked, configuration probe[i]
    # (−1: none) is tested first
    probe: bool = False
    # margin(designs) -> (margin (n,), configuration (n,)): the margin evaluate reports, from a
    # cheaper computation, and the configuration where it is least (the border search's cheap phase)
    margin: bool = False
    # margin(designs, at=…): the margin of configuration at[i] alone (−1: all of them)
    margin_at: bool = False
    drawing: bool = False  # draw(fig, designs, titles): each design on a panel of a matplotlib Figure

    def names(self) -> list[str]:
        return [f.name for f in fields(self) if getattr(self, f.name)]


# the method each capability stands for, as the load check names it
_CAPABILITY_METHODS = {"probe": "evaluate(designs, need_value, probe=…)", "margin": "margin(designs)",
                       "margin_at": "margin(designs, at=…)", "drawing": "draw(fig, designs, titles)"}


def _takes(fn, name: str) -> bool | None:
    """Whether ``fn`` takes the keyword ``name`` (None: cannot tell, a **kwargs or no signature)."""
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return None
    if name in params:
        return True
    return None if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()) else False


def capability_problems(cls: type) -> list[str]:
    """Where a mechanism class's ``capabilities`` and its methods disagree (empty: they agree).
    Run when the class is loaded, never while it evaluates."""
    caps = cls.capabilities
    if not isinstance(caps, Capabilities):
        return [f"capabilities must be a penalopt.mechanisms.Capabilities, not {type(caps).__name__}"]
    problems = []
    if any("accepts_probe" in vars(k) for k in cls.__mro__):
        problems.append("accepts_probe is replaced by capabilities = Capabilities(probe=True, …)")
    margin = getattr(cls, "margin", None)  # the load check looks; the evaluation reads the declaration
    has = {"probe": _takes(cls.evaluate, "probe"), "margin": callable(margin),
           "margin_at": _takes(margin, "at") if callable(margin) else False,
           "drawing": callable(getattr(cls, "draw", None))}
    for name, offered in has.items():
        if getattr(caps, name) and offered is False:
            problems.append(f"capabilities.{name} is declared but it has no {_CAPABILITY_METHODS[name]}")
        elif offered and not getattr(caps, name):
            problems.append(f"it defines {_CAPABILITY_METHODS[name]} but does not declare it "
                            f"(capabilities = Capabilities({name}=True, …))")
    if caps.margin_at and not caps.margin:
        problems.append("capabilities.margin_at needs capabilities.margin")
    return problems


_CHECKED: set[type] = set()  # the classes whose capabilities passed capability_problems


# Reason codes every mechanism may give (the penalty adds the bound codes). A
# mechanism adds its own in its ``reasons`` mapping; "{where}" is what follows "@".
COMMON_REASONS = {
    "below_lower": "parameter {where} is below its lower bound",
    "above_upper": "parameter {where} is above its upper bound",
    "nr_not_converged": "Newton–Raphson did not converge within iter_max at {where}",
    "det_jv_below_eps": "the conditioning of J_v is below ε at {where}",
    "conditioning_below_eps": "the conditioning of the constraint Jacobian is below ε at {where}",
    "design_constraint": "the design constraint {where} is violated",
    "non_finite_value": "the model returned a non-finite objective",
    "invalid_design": "the design is not physical ({where})",
    "non_finite_design": "the design has a non-finite coordinate ({where})",
    # {where}: method:fault (a plug-in's method failed: shape, dtype or the exception raised), or
    # the class of what the mechanism's evaluate raised
    "model_error": "the model failed: {where}",
}


class Mechanism:
    """Base class: subclasses set the class attributes and implement ``evaluate``."""

    name: ClassVar[str]
    description: ClassVar[str] = ""
    parameters: ClassVar[tuple[Parameter, ...]]
    objectives: ClassVar[dict[str, Objective]]
    thresholds: ClassVar[tuple[Threshold, ...]] = ()
    Options: ClassVar[type[MechanismOptions]] = MechanismOptions
    default_options: ClassVar[dict[str, Any]] = {}  # derived from Options (kept for plain-dict plug-ins)
    reasons: ClassVar[dict[str, str]] = {}  # this mechanism's own reason codes → text
    conditionings: ClassVar[tuple[str, ...]] = ("partitioned",)  # which penalty.conditioning it supports
    # how its loops are closed, as `penalopt mechanisms` lists it: "python" (its own evaluate),
    # "numpy" (the loop-closure protocol), "compiled" (a numba kernel or the engine)
    runs: ClassVar[str] = "python"
    protocol: ClassVar[str] = "custom"  # "loop" (LoopMechanism), "engine" (EngineMechanism) or its own evaluate
    # the objectives a multi-objective study of it trades by default (`penalopt init` with nsga2):
    # None, all of them; a robot whose indices need different regions names a pair that go together
    front_objectives: ClassVar[tuple[str, ...] | None] = None
    capabilities: ClassVar[Capabilities] = Capabilities()  # probe, margin, margin_at, drawing (see Capabilities)
    path_options: ClassVar[tuple[str, ...]] = ()  # options naming files, read relative to the study file

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "Options" in cls.__dict__:
            try:
                cls.default_options = cls.Options().model_dump()
            except ValidationError:  # some options are required (a linkage description): the defaults of the rest
                cls.default_options = {k: f.get_default(call_default_factory=True)
                                       for k, f in cls.Options.model_fields.items() if not f.is_required()}
        elif "default_options" in cls.__dict__:
            # a plug-in giving a plain dict of defaults: make the typed model from it
            fields = {k: (type(v) if v is not None else Any, v) for k, v in cls.default_options.items()}
            cls.Options = create_model(f"{cls.__name__}Options", __base__=MechanismOptions, **fields)

    def __init__(self, objective: str, settings: AssemblySettings, options: dict[str, Any] | None = None):
        cls = type(self)
        if cls not in _CHECKED:  # a class not loaded through the registry is checked here, once
            problems = capability_problems(cls)
            if problems:
                raise MechanismContractError(f"{cls.__name__}: " + "; ".join(problems))
            _CHECKED.add(cls)
        if objective not in self.objectives:
            raise KeyError(objective)
        self.objective = self.objectives[objective]
        self.settings = settings
        self.eps = {t.name: float(settings.eps.get(t.name, t.default)) for t in self.thresholds}
        if settings.conditioning not in self.conditionings:
            raise ValueError(f"conditioning {settings.conditioning!r} is not offered by {self.name}; "
                             f"allowed: {', '.join(self.conditionings)}")
        self.config = self.validate_options(options)
        self.options = self.config.model_dump()
        self.parameters = tuple(type(self).parameters_for(self.config))

    @classmethod
    def validate_options(cls, options: dict[str, Any] | None) -> MechanismOptions:
        """The typed options, or a MechanismOptionError naming the option at fault."""
        try:
            return cls.Options.model_validate(options or {})
        except ValidationError as exc:
            raise MechanismOptionError.from_validation(exc, list(cls.Options.model_fields)) from None

    @classmethod
    def parameters_for(cls, config: MechanismOptions) -> tuple[Parameter, ...]:
        """The design parameters of this mechanism under the validated options ``config``.

        Most mechanisms have a fixed list (the class's ``parameters``); one whose
        parameters are named in its options (a linkage description) derives them here.
        """
        return tuple(cls.parameters)

    # -- calls into a subclass's methods: a plug-in's faults are named, penalopt's own are bugs ----
    def call(self, method: str, *args, **kwargs):
        """``self.<method>(…)``; where a plug-in defines that method, what it raises becomes a
        PluginFault naming the method (penalopt's own methods raise as they are: bugs surface)."""
        fn = getattr(self, method)
        if not _is_plugin_code(fn):
            return fn(*args, **kwargs)
        try:
            return fn(*args, **kwargs)
        except Exception as exc:
            raise PluginFault(f"{type(self).__name__}.{method} raised {type(exc).__name__}: {exc}", method,
                              type(exc).__name__) from exc

    def checked(self, method: str, out, *shapes: tuple[int, ...], dtype=float) -> np.ndarray:
        """What ``method`` returned, as an array of ``dtype``, if it holds real numbers (bool, int or
        float) in one of ``shapes`` (the first one is the one named); else a PluginFault (a plug-in's
        method) or a MechanismContractError (penalopt's own). One test per call, whatever the size."""
        try:
            arr = out if isinstance(out, np.ndarray) else np.asarray(out)
        except (TypeError, ValueError):  # a ragged nest of lists
            arr = None
        if arr is None or arr.dtype.kind not in "biuf":
            got = ("a ragged sequence" if arr is None else "None" if out is None
                   else f"{type(out).__name__} of dtype {arr.dtype}")
            raise self._contract_fault(method, "dtype", f"returned {got}; expected real numbers of shape {shapes[0]}")
        if arr.shape not in shapes:
            rows = f" for {shapes[0][0]} design(s)" if shapes[0] else ""
            raise self._contract_fault(method, "shape", f"returned shape {arr.shape}{rows}; "
                                                        f"expected {' or '.join(map(str, shapes))}")
        return arr if arr.dtype == dtype else arr.astype(dtype)

    def _contract_fault(self, method: str, fault: str, text: str) -> MechanismContractError:
        message = f"{type(self).__name__}.{method} {text}"
        if _is_plugin_code(getattr(self, method)):
            return PluginFault(message, method, fault)
        return MechanismContractError(message)

    @property
    def parameter_names(self) -> list[str]:
        return [p.name for p in self.parameters]

    @property
    def units(self) -> dict[str, str]:
        return {p.name: p.unit for p in self.parameters}

    def evaluate(self, designs: np.ndarray, need_value: bool = True) -> MechanismResult:  # pragma: no cover
        """Evaluate a batch. With ``need_value=False`` only feasibility is needed (the
        bisection's tests), and a mechanism may skip the objective's cost."""
        raise NotImplementedError

    def eps_in_force(self) -> float:
        """The ε the conditioning c of ``evaluate`` is tested against (the constraint strategies'
        violation reads it): the first threshold's (Hunt: det), NaN without thresholds. The
        loop-closure and engine protocols override it with the one of penalty.conditioning."""
        return float(self.eps[self.thresholds[0].name]) if self.thresholds else np.nan

    def resolved_options(self) -> dict[str, Any]:
        """The mechanism options after defaults, as written to summary.json."""
        return dict(self.options)

    @classmethod
    def describe_reason(cls, reason: str) -> str:
        """The text of a reason "code@where" (codes this mechanism or every mechanism gives)."""
        return describe_reason(reason, cls.reasons)

    # Optional, each declared in ``capabilities`` (Capabilities): ``margin(designs[, at=…])``, the
    # continuous margin ``evaluate`` reports (≥ 0 feasible, < 0 not) from a cheaper computation,
    # and the configuration where it is least (−1: unknown), for the border search (border.py,
    # docs/protocol.md): its sign must be feasibility wherever the model's own test agrees with
    # it, and the search verifies its answer with ``evaluate``; ``draw(fig, designs, titles)``,
    # each design of the list on the matplotlib Figure ``fig`` (one panel each).


def reason_code(reason: str) -> str:
    return reason.split("@", 1)[0]


def describe_reason(reason: str, own: dict[str, str] | None = None) -> str:
    code, _, where = reason.partition("@")
    template = (own or {}).get(code) or COMMON_REASONS.get(code)
    return template.format(where=where) if template else reason


def first_failure(tests: list[tuple[str, np.ndarray]], labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Combine per-configuration pass/fail tests into a per-design verdict and reason.

    ``tests`` holds (code, ok) with ok of shape (n, K) over the K configurations,
    checked in the order given at each configuration. The reason names the
    first configuration, in order, where any test fails, and the first test
    failing there: "code@label".
    """
    oks = np.stack([np.asarray(ok, dtype=bool) for _, ok in tests])  # (T, n, K)
    ok_all = oks.all(axis=0)
    feasible = ok_all.all(axis=1)
    reason = np.full(feasible.shape[0], "", dtype=object)
    bad = np.flatnonzero(~feasible)
    if bad.size:
        j = np.argmin(ok_all[bad], axis=1)  # first failing configuration
        t = np.argmin(oks[:, bad, j], axis=0)  # first failing test there
        codes = np.array([code for code, _ in tests], dtype=object)
        reason[bad] = codes[t] + "@" + np.asarray(labels, dtype=object)[j]
    return feasible, reason
