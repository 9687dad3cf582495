"""What a mechanism offers the penalty layer: parameters, objectives, a batched evaluation.

A mechanism knows nothing of penalties or optimisers. It takes a batch of
designs (rows, in the units its parameters declare) and says, for each, whether
the loops close at every configuration the objective needs, how well
conditioned J_v is there, whether its own design constraints hold, and the
objective's value where all of that is true.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np

Sense = Literal["min", "max"]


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


@dataclass
class MechanismResult:
    """Per-design outcome of one batched evaluation (arrays of length n)."""

    feasible: np.ndarray  # bool
    value: np.ndarray  # objective value, NaN where not feasible
    raw_value: np.ndarray  # objective where the loops close (NaN where they do not)
    reason: np.ndarray  # object array of str, "" where feasible
    nr_iterations: np.ndarray  # int, Newton–Raphson updates summed over configurations
    conditioning: np.ndarray  # smallest conditioning measure met (the ε-tested quantity)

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


class Mechanism:
    """Base class: subclasses set the class attributes and implement ``evaluate``."""

    name: ClassVar[str]
    description: ClassVar[str]
    parameters: ClassVar[tuple[Parameter, ...]]
    objectives: ClassVar[dict[str, Objective]]
    thresholds: ClassVar[tuple[Threshold, ...]]
    default_options: ClassVar[dict[str, Any]] = {}

    def __init__(self, objective: str, settings: AssemblySettings, options: dict[str, Any] | None = None):
        if objective not in self.objectives:
            raise KeyError(objective)
        self.objective = self.objectives[objective]
        self.settings = settings
        self.eps = {t.name: float(settings.eps.get(t.name, t.default)) for t in self.thresholds}
        unknown = set(options or {}) - set(self.default_options)
        if unknown:
            raise ValueError(f"unknown option(s) {sorted(unknown)}; allowed: {sorted(self.default_options)}")
        self.options = {**self.default_options, **(options or {})}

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

    def resolved_options(self) -> dict[str, Any]:
        """The mechanism options after defaults, as written to summary.json."""
        return dict(self.options)


def first_failure(tests: list[tuple[str, np.ndarray]], labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Combine per-configuration pass/fail tests into a per-design verdict and reason.

    ``tests`` holds (code, ok) with ok of shape (n, K) over the K configurations,
    checked in the order given at each configuration. The reason names the
    first configuration, in order, where any test fails, and the first test
    failing there: "code@label".
    """
    n, k = tests[0][1].shape
    ok_all = np.ones((n, k), dtype=bool)
    for _, ok in tests:
        ok_all &= ok
    feasible = ok_all.all(axis=1)
    reason = np.full(n, "", dtype=object)
    for i in np.flatnonzero(~feasible):
        j = int(np.argmin(ok_all[i]))
        for code, ok in tests:
            if not ok[i, j]:
                reason[i] = f"{code}@{labels[j]}"
                break
    return feasible, reason
