"""Constraint strategies: what an infeasible design is worth (``penalty.strategy``).

The penalised objective assesses a batch (bounds, loop closure, conditioning,
design constraints) and hands the infeasible rows to a strategy:

``border`` (default)
    The method's border penalty: f(B') ± s·d past the border point B' on
    [G, X] (eq. 24), B' found by the border search (border.py), or the
    discontinuous extension ``bound`` ± s·d (section 3.2).
``death``
    A constant no better than any feasible value: ``bound`` if given, else
    ±inf (the cost +inf), which only rank-based optimisers accept. What most
    linkage-synthesis tools do.
``static``
    The classic static penalty, no bisection: f(X) + s·v(X) where the model
    still gives an objective (loops closed, a threshold violated), ``bound``
    + s·v(X) where it does not.
``deb``
    Deb's feasibility rules (Deb 2000) as a cost: feasible designs by their
    value, every infeasible one after every feasible one (``bound`` + v),
    infeasible ones by violation. Only the order of the costs carries the
    rules, so only rank-based optimisers may use it (GA, ES, CMA-ES, DE,
    simplex).

The violation v(X) ≥ 0 is dimensionless: the distance outside the box in
bound ranges, plus, for the mechanism, (ε − c)/ε where the loops close but
the conditioning c of J_v is below its ε, and 1 where the loops do not close
or another design constraint fails (the mechanisms report no closure
residual, so a failed closure is a unit violation). Outside the box the
mechanism's part is read from the conditioning alone.

Signs: values are in the objective's own sense; "worse" is +v for a
minimised objective and −v for a maximised one, so costs (what optimisers
minimise) always grow with v.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from .mechanisms.base import MechanismResult

STRATEGY_NAMES = ("border", "death", "static", "deb", "banded")
_BIG = np.finfo(float).max


def violation(designs: np.ndarray, feasible: np.ndarray, conditioning: np.ndarray, lower: np.ndarray,
              upper: np.ndarray, eps: float) -> np.ndarray:
    """v(X) of every row (0 where feasible); see the module docstring."""
    excess = (designs - np.clip(designs, lower, upper)) / (upper - lower)
    box = np.where(np.isfinite(excess).all(axis=1), np.linalg.norm(np.nan_to_num(excess), axis=1), 1.0)
    c = conditioning
    with np.errstate(invalid="ignore"):
        shortfall = np.where(np.isfinite(c) & (c < eps), (eps - c) / eps, 0.0)
    inside = box == 0.0
    # no conditioning shortfall: a unit violation inside the box (something else failed)
    # or where the loops did not close; outside the box with c ≥ ε, the box alone
    mech = np.where(shortfall > 0, shortfall, np.where(inside | ~np.isfinite(c), 1.0, 0.0))
    return np.where(feasible, 0.0, box + mech)


@dataclass(frozen=True)
class Strategy:
    """What the infeasible rows ``bad`` of an assessed batch are worth, written into the batch
    (its value, and its distance, border and call counts where the strategy has them).

    ``objective`` is the PenalisedObjective (its bounds, G, mechanism and border search),
    ``batch`` the EvaluationBatch it is assembling, ``settings`` its PenaltySettings (penalty.py,
    which imports this module).
    """

    name: ClassVar[str]
    slope: float
    bound: float | None
    sense: float  # +1 minimised objective, −1 maximised

    @classmethod
    def from_settings(cls, settings, sense: float) -> "Strategy":
        return cls(slope=settings.slope, bound=settings.bound, sense=sense)

    def penalise(self, objective, designs: np.ndarray, result: "MechanismResult", bad: np.ndarray, batch) -> None:
        raise NotImplementedError  # pragma: no cover

    @staticmethod
    def _violation(objective, designs, result, bad) -> np.ndarray:
        return violation(designs[bad], result.feasible[bad], result.conditioning[bad], objective.lower,
                         objective.upper, objective.mechanism.eps_in_force())

    def _worst(self) -> float:
        return self.bound if self.bound is not None else self.sense * np.inf


@dataclass(frozen=True)
class Border(Strategy):
    """The method's border penalty: f(B') ± s·d, d = |X − B'| (eq. 24), or bound ± s·d, d = |X − G|
    (the discontinuous extension, section 3.2: no search)."""

    name = "border"
    extension: str = "linear"

    @classmethod
    def from_settings(cls, settings, sense: float) -> "Border":
        return cls(slope=settings.slope, bound=settings.bound, sense=sense, extension=settings.extension)

    def penalise(self, objective, designs, result, bad, batch) -> None:
        g = objective.reference
        f_g = objective.reference_value()
        x = np.where(np.isfinite(designs[bad]), designs[bad], g)  # a NaN coordinate is measured as if at G
        if self.extension == "discontinuous":
            d = objective.metric(x - g)
            batch.value[bad] = np.clip(self.bound + self.sense * self.slope * d, -_BIG, _BIG)
            batch.distance[bad] = d
            return
        b = objective.find_border(x, f_g, result.margin[bad], result.fail_index[bad])
        d = (1.0 - b.lo) * b.length
        batch.border[bad] = np.clip(b.border(), objective.lower, objective.upper)
        batch.border_value[bad] = b.value
        batch.distance[bad] = d
        batch.value[bad] = np.clip(b.value + self.sense * self.slope * d, -_BIG, _BIG)  # finite, even for X near 1e308
        batch.model_calls[bad] += b.steps
        batch.margin_calls[bad] = b.margin_calls


class Death(Strategy):
    name = "death"

    def penalise(self, objective, designs, result, bad, batch) -> None:
        batch.value[bad] = self._worst()


class Static(Strategy):
    name = "static"

    def penalise(self, objective, designs, result, bad, batch) -> None:
        v = self._violation(objective, designs, result, bad)
        raw = result.raw_value[bad]
        base = np.where(np.isfinite(raw), raw, self._worst())
        batch.value[bad] = np.clip(base + self.sense * self.slope * v, -_BIG, _BIG)
        batch.distance[bad] = v  # the violation, in the distance column


class Deb(Strategy):
    name = "deb"

    def penalise(self, objective, designs, result, bad, batch) -> None:
        v = self._violation(objective, designs, result, bad)
        batch.value[bad] = np.clip(self._worst() + self.sense * v, -_BIG, _BIG)
        batch.distance[bad] = v


class Banded(Strategy):
    """Fixed penalty bands by what failed, as robsynth-structdimsynth scores its parallel robots.

    An infeasible design costs a decade of its own, graded inside it: outside the box 1e9–1e10,
    a leg that cannot close (Newton–Raphson failed, or nothing computable) 1e8–1e9, a singular
    pose (1/κ₂(J) or J_v's conditioning below ε: unreachable or a parallel singularity) 1e7–1e8,
    a failed check or design constraint 1e6–1e7. The band is read from the reason code; the
    position in it, floor·(1 + 9·(2/π)·atan v), from the violation v: the box excess in bound
    ranges outside the box, else the mechanism's margin, −margin (its least over the poses and
    tests: (1/κ₂ − ε)/ε, (c − ε)/ε, a check's margin in its unit), and 1 where it gives none.
    Values are ``bound`` (0 if none) worsened by the band, so feasible values must stay within
    ±1e6 of it (a GDI in %, say). J_v's conditioning alone would not do here: on a workspace
    mechanism it passes at a parallel singularity, which only the dexterity test sees.
    """

    name = "banded"
    CLOSURE = ("nr_not_converged", "non_finite_design", "model_error", "invalid_design")
    SINGULAR = ("inverse_condition_below_eps", "det_jv_below_eps", "conditioning_below_eps")
    BOX = ("below_lower", "above_upper")

    def penalise(self, objective, designs, result, bad, batch) -> None:
        lower, upper = objective.lower, objective.upper
        codes = np.array([str(r).split("@", 1)[0] for r in result.reason[bad]], dtype=object)
        x = designs[bad]
        excess = (x - np.clip(x, lower, upper)) / (upper - lower)
        box = np.where(np.isfinite(excess).all(axis=1), np.linalg.norm(np.nan_to_num(excess), axis=1), 1.0)
        margin = result.margin[bad]
        v = np.where(np.isin(codes, self.BOX), box, np.where(margin < 0, -margin, 1.0))
        floor = np.select([np.isin(codes, self.BOX), np.isin(codes, self.CLOSURE), np.isin(codes, self.SINGULAR)],
                          [1e9, 1e8, 1e7], 1e6)
        base = self.bound if self.bound is not None else 0.0
        batch.value[bad] = base + self.sense * floor * (1.0 + 9.0 * (2.0 / np.pi) * np.arctan(v))
        batch.distance[bad] = v


STRATEGIES: dict[str, type[Strategy]] = {cls.name: cls for cls in (Border, Death, Static, Deb, Banded)}


def make_strategy(settings, sense: float) -> Strategy:
    """The strategy ``settings.strategy`` names (penalty.strategy)."""
    return STRATEGIES[settings.strategy].from_settings(settings, sense)


def needs_bound(name: str) -> bool:
    """static and deb need a finite worst value; death falls back on ±inf."""
    return name in ("static", "deb")
