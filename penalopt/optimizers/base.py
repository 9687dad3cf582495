"""What an optimiser sees, and the registry optimisers are found in.

An optimiser knows only a *Problem*: the bounds, a start point, a batched cost
function (to minimise) and a termination test. It never sees mechanisms or
penalties. Every random number it draws comes from the generator it is given.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from ..records import BestSoFar
from ..registry import Registry


class OptimizerOptions(BaseModel):
    """Base of each optimiser's own options (unknown keys are refused)."""

    model_config = ConfigDict(extra="forbid")


class PolishOptions(OptimizerOptions):
    """A local finish for population methods (as scipy's differential_evolution polishes)."""

    polish: bool = Field(False, description="after the run, a Nelder–Mead simplex from the best design found")
    polish_evaluations: int = Field(3000, ge=1, description="evaluation budget of the polish (within max_evaluations)")
    polish_step: float = Field(0.02, gt=0, le=1, description="edge of the polish simplex, as a fraction of each range")


class Termination(BaseModel):
    """Stopping tests shared by every optimiser; any that is set can end the run."""

    model_config = ConfigDict(extra="forbid")

    max_evaluations: int | None = Field(None, description="stop after this many evaluations")
    max_generations: int | None = Field(None, description="stop after this many iterations (simplex) or generations (GA, ES)")
    target: float | None = Field(None, description="stop once the objective (in its own sense) is this good")
    stall_generations: int | None = Field(None, description="stop after this many iterations without improvement")
    stall_tol: float = Field(0.0, description="an improvement smaller than this does not count for stall_generations")
    max_wall_seconds: float | None = Field(None, description="stop after this much wall time")
    max_model_calls: int | None = Field(
        None, description="stop after the iteration in which the mechanism's evaluations (border searches included) reach this")


# stops that spend the budget: no polish follows them
BUDGET_STOPS = ("target", "max_evaluations", "max_wall_seconds", "max_model_calls")


@dataclass
class IterationRecord:
    iteration: int
    evaluations: int
    best_cost: float
    wall_s: float


class Problem:
    """A batched cost function with bookkeeping of the best point and the stopping tests.

    ``on_iteration(record)`` is the journal's hook; it sees every iteration. The best point
    is ``best`` (a BestSoFar): the problem keeps its own, unless it is handed the one the
    journal keeps as it records the batches its cost function returns (then it only reads it).
    """

    def __init__(
        self,
        cost: Callable[[np.ndarray], np.ndarray],
        lower: np.ndarray,
        upper: np.ndarray,
        x0: np.ndarray,
        termination: Termination,
        *,
        sense: float = 1.0,
        on_iteration: Callable[[IterationRecord], None] | None = None,
        clock: Callable[[], float] = time.perf_counter,
        best: BestSoFar | None = None,
        model_calls: Callable[[], int] | None = None,
    ):
        self._cost = cost
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.x0 = np.asarray(x0, dtype=float)
        self.termination = termination
        self.sense = sense
        self.on_iteration = on_iteration
        self._clock = clock
        self._model_calls = model_calls  # the mechanism's evaluations so far (the journal counts them)
        self._t0 = clock()
        self.n_evaluations = 0
        self.iteration = 0
        self._keeps_best = best is None
        self.best = BestSoFar() if best is None else best
        self._stall = 0
        self._best_at_last_iteration = np.inf
        self.stop_reason: str | None = None

    @property
    def best_x(self) -> np.ndarray | None:
        return self.best.design

    @property
    def best_cost(self) -> float:
        return self.best.cost

    @best_cost.setter
    def best_cost(self, cost: float) -> None:  # a multi-objective problem's best is its front's −hypervolume
        self.best.cost = cost

    @property
    def best_evaluation(self) -> int:
        return self.best.evaluation

    @property
    def dim(self) -> int:
        return self.lower.size

    @property
    def span(self) -> np.ndarray:
        return self.upper - self.lower

    def to_unit(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, float) - self.lower) / self.span

    def from_unit(self, z: np.ndarray) -> np.ndarray:
        z = np.asarray(z, float)
        x = self.lower + z * self.span
        # lower + 1·span can round one ulp past upper: a point of [0, 1] stays in the box
        return np.where((z >= 0.0) & (z <= 1.0), np.clip(x, self.lower, self.upper), x)

    def remaining_evaluations(self) -> int | None:
        if self.termination.max_evaluations is None:
            return None
        return max(0, self.termination.max_evaluations - self.n_evaluations)

    def evaluate(self, designs: np.ndarray) -> np.ndarray:
        """Costs of a batch of designs (rows), in order; updates the best point."""
        designs = np.atleast_2d(np.asarray(designs, dtype=float))
        costs = np.asarray(self._cost(designs), dtype=float)
        costs = np.where(np.isfinite(costs), costs, np.inf)
        if self._keeps_best:
            self.best.offer(designs, costs, self.n_evaluations)
        self.n_evaluations += designs.shape[0]
        return costs

    def elapsed(self) -> float:
        return self._clock() - self._t0

    def end_iteration(self) -> bool:
        """Close one iteration/generation: log it, and say whether to stop."""
        self.iteration += 1
        if self.on_iteration is not None:
            self.on_iteration(IterationRecord(self.iteration, self.n_evaluations, self.best_cost, self.elapsed()))
        t = self.termination
        if self.best_cost < self._best_at_last_iteration - t.stall_tol:
            self._stall = 0
            self._best_at_last_iteration = self.best_cost
        else:
            self._stall += 1
        if t.max_evaluations is not None and self.n_evaluations >= t.max_evaluations:
            self.stop_reason = "max_evaluations"
        elif t.max_model_calls is not None and self._model_calls is not None and self._model_calls() >= t.max_model_calls:
            self.stop_reason = "max_model_calls"
        elif t.max_generations is not None and self.iteration >= t.max_generations:
            self.stop_reason = "max_generations"
        elif t.target is not None and self._target_met():
            self.stop_reason = "target"
        elif t.stall_generations is not None and self._stall >= t.stall_generations:
            self.stop_reason = "stall"
        elif t.max_wall_seconds is not None and self.elapsed() >= t.max_wall_seconds:
            self.stop_reason = "max_wall_seconds"
        return self.stop_reason is not None

    def _target_met(self) -> bool:
        # best_cost = sense·value; the target is a value: met when cost ≤ sense·target
        return self.best_cost <= self.sense * float(self.termination.target)


@dataclass
class OptimizerOutcome:
    stop_reason: str
    restarts: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


class Optimizer(Protocol):
    name: ClassVar[str]
    Options: ClassVar[type[OptimizerOptions]]

    def __init__(self, options: OptimizerOptions): ...

    def run(self, problem: Problem, rng: np.random.Generator) -> OptimizerOutcome: ...


def check_optimizer(cls: type) -> list[str]:
    """What a class lacks to be used as an optimiser (empty when it is usable)."""
    problems = []
    if not isinstance(getattr(cls, "name", None), str):
        problems.append("it has no name")
    options = getattr(cls, "Options", None)
    if not (isinstance(options, type) and issubclass(options, OptimizerOptions)):
        problems.append("its Options must derive from penalopt.optimizers.OptimizerOptions")
    if not callable(getattr(cls, "run", None)):
        problems.append("it has no run(problem, rng) method")
    return problems


OPTIMIZERS = Registry("optimizer", "penalopt.optimizers", check=check_optimizer)
register = OPTIMIZERS.register
