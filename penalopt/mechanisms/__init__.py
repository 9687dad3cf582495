"""Mechanism registry: a YAML ``mechanism: {name: …}`` resolves here (or to a plug-in).

The built-in mechanisms are known by name (penalopt.registry.BUILT_IN): their modules (and numba, which compiles
their kernels) are imported when a study first uses one, not when the registry is read.
"""

from __future__ import annotations

from ..registry import BUILT_IN, Registry
from .base import (AssemblySettings, Capabilities, Mechanism, MechanismContractError, MechanismOptions, MechanismResult,
                   Objective, Parameter, PluginFault, Threshold, capability_problems, describe_reason, reason_code)
from .loop import Closure, LoopMechanism


def check_mechanism(cls: type) -> list[str]:
    """What a class lacks to be used as a mechanism (empty when it is usable)."""
    if not issubclass(cls, Mechanism):
        return ["it does not derive from penalopt.mechanisms.Mechanism (or LoopMechanism)"]
    problems = []
    for attr in ("name", "parameters", "objectives"):
        if attr == "parameters" and cls.parameters_for.__func__ is not Mechanism.parameters_for.__func__:
            continue  # derived from the options
        if not getattr(cls, attr, None):
            problems.append(f"it has no {attr}")
    if issubclass(cls, LoopMechanism):
        if not isinstance(getattr(cls, "n_dependent", None), int) or cls.n_dependent < 1:
            problems.append("n_dependent must be a whole number ≥ 1 (how many dependent coordinates v)")
        for method in ("inputs", "initial_guess", "residual", "objective_value"):
            if getattr(cls, method) is getattr(LoopMechanism, method):
                problems.append(f"it does not define {method}()")
    elif cls.evaluate is Mechanism.evaluate:
        problems.append("it does not define evaluate()")
    for p in getattr(cls, "parameters", ()) or ():
        if not isinstance(p, Parameter):
            problems.append("parameters must be Parameter(name, unit, description) entries")
            break
    for name, o in (getattr(cls, "objectives", {}) or {}).items():
        if not isinstance(o, Objective) or o.name != name or o.sense not in ("min", "max"):
            problems.append(f"objective {name!r} must be Objective({name!r}, 'min' or 'max', unit)")
    return problems + capability_problems(cls)


MECHANISMS = Registry("mechanism", "penalopt.mechanisms", check=check_mechanism)
register = MECHANISMS.register

# the built-in classes are also reached as attributes: penalopt.mechanisms.HuntPlatform
_BY_CLASS = {ref.partition(":")[2]: name for name, ref in BUILT_IN[MECHANISMS.group].items()}


def __getattr__(attr: str):
    if attr in _BY_CLASS:
        return MECHANISMS[_BY_CLASS[attr]]
    raise AttributeError(f"module {__name__!r} has no attribute {attr!r}")


def describe(cls: type[Mechanism]) -> dict:
    """What a study needs to know of a mechanism: parameters, objectives, thresholds, options."""
    options = []
    for name, f in cls.Options.model_fields.items():
        ann = f.annotation
        options.append({"name": name, "type": ann.__name__ if isinstance(ann, type) else str(ann).replace("typing.", ""),
                        "default": "(required)" if f.is_required() else f.get_default(call_default_factory=True),
                        "description": f.description or ""})
    return {
        "name": cls.name,
        "description": cls.description,
        "protocol": cls.protocol,
        "runs": cls.runs,
        "parameters": [{"name": p.name, "unit": p.unit, "description": p.description} for p in cls.parameters],
        "parameters_from_options": cls.parameters_for.__func__ is not Mechanism.parameters_for.__func__,
        "objectives": [{"name": o.name, "sense": o.sense, "unit": o.unit, "description": o.description}
                       for o in cls.objectives.values()],
        "thresholds": [{"name": t.name, "unit": t.unit, "default": t.default, "description": t.description}
                       for t in cls.thresholds],
        "conditionings": list(cls.conditionings),
        "options": options,
        # what it offers beyond evaluate (Capabilities), and "compiled" where it runs compiled
        "capabilities": cls.capabilities.names() + (["compiled"] if cls.runs == "compiled" else []),
        "draws": cls.capabilities.drawing,
    }


def catalogue() -> list[dict]:
    """Every mechanism a study can name without a file: built-in and installed plug-ins."""
    out = []
    for name, origin in sorted(MECHANISMS.available().items()):
        try:
            entry = describe(MECHANISMS.resolve(name))
        except Exception as exc:  # a broken third-party plug-in is listed with its problem, not fatal
            entry = {"name": name, "error": f"{type(exc).__name__}: {exc}"}
        out.append({**entry, "origin": origin})
    return out


__all__ = [
    "catalogue",
    "describe",
    "MECHANISMS",
    "AssemblySettings",
    "Capabilities",
    "Closure",
    "LoopMechanism",
    "Mechanism",
    "MechanismContractError",
    "MechanismOptions",
    "MechanismResult",
    "Objective",
    "Parameter",
    "PlanarEjector",
    "PlanarLinkage",
    "PluginFault",
    "HuntPlatform",
    "Threshold",
    "check_mechanism",
    "describe_reason",
    "reason_code",
    "register",
]
