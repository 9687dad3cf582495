"""The penalised objective (section 3): finite and well defined everywhere.

Feasible X (inside the bounds, loops closed at every configuration the
objective needs, conditioning of J_v at or above ε, design constraints met):
the objective itself. Otherwise the border point B' is found by bisection on
[G, X] and the objective is extended linearly past it,

    f(X) = f(B') + s·d          (minimised objectives; eq. 24)
    f(X) = f(B') − s·d          (maximised objectives)

with d the distance from B' to X, so the extended value is always worse than
the border value. Bounds and the mechanism's own constraints go through the
same test (footnote 9). The alternative discontinuous extension of section
3.2 skips the border search when a value no better than any feasible one is
known.

A whole batch is evaluated at once: ``PenalisedObjective`` assesses it (the
bounds, then the mechanism, its faults contained per design), hands the
infeasible rows to the strategy (strategies.py; the border penalty's search of
B' is border.py, all infeasible rows of a batch in lockstep, one batched
mechanism call per step) and returns the records.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from .border import Bracket, CheapMargin, PerConfigurationMargin, RegulaFalsi, search
from .errors import AssemblyError
from .mechanisms.base import Mechanism, MechanismResult, PluginFault
from .records import EvaluationBatch
from .strategies import make_strategy


_BIG = np.finfo(float).max
# what a mechanism may raise for some designs of a batch without stopping the run: numerical
# faults of its evaluate, and anything a plug-in's own method raised or returned wrongly
_CONTAINED = (ArithmeticError, ValueError, np.linalg.LinAlgError, PluginFault)


def fault_reason(exc: Exception) -> str:
    """The reason of a design whose evaluation raised ``exc`` (one of _CONTAINED):
    model_error@method:fault for a plug-in's method, model_error@ExceptionClass otherwise."""
    return exc.reason if isinstance(exc, PluginFault) else f"model_error@{type(exc).__name__}"


@dataclass(frozen=True)
class PenaltySettings:
    reference: np.ndarray  # G, in the parameters' units
    slope: float = 100.0
    extension: Literal["linear", "discontinuous"] = "linear"
    bound: float | None = None  # discontinuous: a value no better than any feasible design's
    distance: Literal["scaled", "raw"] = "scaled"
    bisection_tol: float = 1e-6  # stop when the bracket on [G, X] is this short (in the distance metric)
    max_bisections: int = 60
    strategy: Literal["border", "death", "static", "deb", "banded"] = "border"  # strategies.py; border is the method's
    # the border search's steps ask the objective too (every_step), so that B' needs no call of its own
    border_values: Literal["at_border", "every_step"] = "at_border"


def _unpenalised(designs: np.ndarray, res: MechanismResult) -> EvaluationBatch:
    """The records of an assessed batch before the strategy values its infeasible rows (their
    value NaN, no border, distance 0, one model call each); cost is set after the strategy."""
    n, dim = designs.shape
    return EvaluationBatch(designs=designs, value=res.value.copy(), cost=np.full(n, np.nan), raw_value=res.raw_value,
                           feasible=res.feasible, reason=res.reason, border=np.full((n, dim), np.nan),
                           border_value=np.full(n, np.nan), distance=np.zeros(n), nr_iterations=res.nr_iterations,
                           model_calls=np.ones(n, dtype=np.int64), margin_calls=np.zeros(n, dtype=np.int64))


class PenalisedObjective:
    """Wraps a mechanism, its bounds and a penalty into a function of a batch of designs."""

    def __init__(self, mechanism: Mechanism, lower: np.ndarray, upper: np.ndarray, settings: PenaltySettings):
        self.mechanism = mechanism
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.settings = settings
        self.sense = 1.0 if mechanism.objective.sense == "min" else -1.0
        self.reference = np.asarray(settings.reference, dtype=float)
        self._reference_value: float | None = None
        self.strategy = make_strategy(settings, self.sense)
        self._reference_margin = np.nan  # the mechanism's margin at G, once G is assessed,
        self._margin_at: np.ndarray | None = None  # … and the G it was measured at (G may move)

    # -- pieces --------------------------------------------------------------------
    def metric(self, delta: np.ndarray) -> np.ndarray:
        """Distance of displacement rows: Euclidean, raw or per bound range."""
        if self.settings.distance == "scaled":
            delta = delta / (self.upper - self.lower)
        # scaled by the largest component first: squaring 1e200 would overflow to inf
        big = np.max(np.abs(delta), axis=-1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            unit = np.where(big > 0, delta / np.where(big > 0, big, 1.0), 0.0)
        return np.minimum(big[..., 0] * np.linalg.norm(unit, axis=-1), np.finfo(float).max)

    def bounds_reason(self, designs: np.ndarray) -> np.ndarray:
        names = self.mechanism.parameter_names
        reason = np.full(designs.shape[0], "", dtype=object)
        below = designs < self.lower
        above = designs > self.upper
        bad = below | above | ~np.isfinite(designs)
        for i in np.flatnonzero(bad.any(axis=1)):
            j = int(np.argmax(bad[i]))
            if not np.isfinite(designs[i, j]):
                reason[i] = f"non_finite_design@{names[j]}"
            else:
                reason[i] = f"{'below_lower' if below[i, j] else 'above_upper'}@{names[j]}"
        return reason

    def assess(self, designs: np.ndarray, need_value: bool = True, probe: np.ndarray | None = None, *,
               contain_plugin_faults: bool = True) -> MechanismResult:
        """Bounds, then the mechanism, with model faults contained per design.

        ``need_value=False`` asks only whether each design is feasible (the
        bisection's question); reasons and values may then be incomplete.
        ``contain_plugin_faults=False`` lets a plug-in's fault (PluginFault) raise instead:
        at G it is the user's to fix, not a design to mark infeasible.
        """
        designs = np.atleast_2d(designs)
        res = self._safe_evaluate(designs, need_value, probe, contain_plugin_faults)
        breason = self.bounds_reason(designs)
        out_of_bounds = breason != ""
        res.feasible = res.feasible & ~out_of_bounds
        res.reason = np.where(out_of_bounds, breason, res.reason)
        bad_value = res.feasible & ~np.isfinite(res.value) if need_value else np.zeros(len(designs), bool)
        if bad_value.any():
            res.feasible = res.feasible & ~bad_value
            res.reason = np.where(bad_value, "non_finite_value", res.reason)
            res.value = np.where(bad_value, np.nan, res.value)
        res.value = np.where(res.feasible, res.value, np.nan)
        return res

    def _safe_evaluate(self, designs: np.ndarray, need_value: bool = True, probe: np.ndarray | None = None,
                       contain_plugin_faults: bool = True) -> MechanismResult:
        extra = {"probe": probe} if probe is not None and self.mechanism.capabilities.probe else {}
        try:
            res = self.mechanism.evaluate(designs, need_value=need_value, **extra)
        except _CONTAINED as exc:
            if isinstance(exc, PluginFault) and not contain_plugin_faults:
                raise
            # one bad design must not take its batch down: retry one by one
            res = MechanismResult.empty(designs.shape[0])
            for i in range(designs.shape[0]):
                try:
                    one = self.mechanism.evaluate(designs[i : i + 1], need_value=need_value)
                except _CONTAINED as exc:
                    res.reason[i] = fault_reason(exc)
                    continue
                for name in ("feasible", "value", "raw_value", "reason", "nr_iterations", "conditioning", "margin",
                             "fail_index"):
                    getattr(res, name)[i] = getattr(one, name)[0]
        res.raw_value = np.where(np.isfinite(res.raw_value), res.raw_value, np.nan)
        return res

    def reference_value(self) -> float:
        """f(G); raises AssemblyError naming the failed test if G is not feasible (a PluginFault
        if a plug-in's method fails there)."""
        if self._reference_value is None:
            res = self.assess(self.reference[None, :], contain_plugin_faults=False)
            if not res.feasible[0]:
                raise AssemblyError(f"the reference point G is not feasible: {self.mechanism.describe_reason(res.reason[0])}")
            self._reference_value = float(res.value[0])
            self._reference_margin = float(res.margin[0]) if res.margin[0] >= 0 else np.nan
            self._margin_at = self.reference.copy()
        return self._reference_value

    def set_reference(self, reference: np.ndarray, value: float) -> None:
        """Move G to another feasible design of known value f(G) (penalty.reference_update)."""
        self.reference = np.array(reference, dtype=float)
        self._reference_value = float(value)

    # -- the penalised function ----------------------------------------------------
    def __call__(self, designs: np.ndarray) -> EvaluationBatch:
        """Assess the batch, let the strategy value its infeasible rows, return the records."""
        x = np.array(np.atleast_2d(designs), dtype=float)
        res = self.assess(x)
        batch = _unpenalised(x, res)
        bad = np.flatnonzero(~res.feasible)
        if bad.size:
            self.strategy.penalise(self, x, res, bad, batch)
        batch.cost = self.sense * batch.value
        return batch

    def cost(self, designs: np.ndarray) -> np.ndarray:
        return self(designs).cost

    def find_border(self, x: np.ndarray, f_g: float, margin_x: np.ndarray | None = None,
                    fail_x: np.ndarray | None = None) -> Bracket:
        """The border search on [G, X] for the rows of x (border.py), with the searches the
        mechanism's capabilities allow. ``margin_x``/``fail_x``: the model's margin and failed
        configuration at X, if known. Its ``lo`` is B' (as t on [G, X]), ``value`` f(B')."""
        g = self.reference
        delta = x - g
        known = self._margin_at is not None and np.array_equal(self._margin_at, g)
        # a moved G: its margin is not known (the midpoint until lo moves)
        b = Bracket.on_rays(g, delta, self.metric(delta), self.settings.bisection_tol, f_g,
                            self._reference_margin if known else np.nan, margin_x, fail_x)
        caps = self.mechanism.capabilities
        rounds = 2 * self.settings.max_bisections
        cheap = PerConfigurationMargin(rounds) if caps.margin_at else CheapMargin(rounds) if caps.margin else None
        return search(self, b, cheap, RegulaFalsi, self.settings.max_bisections,
                      with_value=self.settings.border_values == "every_step")

    def safe_margin(self, designs: np.ndarray, at: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Mechanism.margin for a batch (``at``: one configuration per design, where the mechanism
        declares margin_at), with NaN (no margin: the model search instead) where it fails or gives
        nothing usable, as a model fault is contained in ``assess``."""
        n = designs.shape[0]
        none = np.full(n, np.nan), np.full(n, -1, dtype=np.int64)
        try:
            out = self.mechanism.call("margin", designs, **({} if at is None else {"at": at}))
        except _CONTAINED:
            return none
        try:
            margin, index = out
            return np.asarray(margin, dtype=float).reshape(n), np.asarray(index, dtype=np.int64).reshape(n)
        except (TypeError, ValueError):  # not a pair of n numbers each
            return none
