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

A whole batch is evaluated at once; the bisections of all infeasible rows of a
batch advance in lockstep, one batched mechanism call per halving.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .bracket import margin_root
from .errors import AssemblyError
from .mechanisms.base import Mechanism, MechanismResult, PluginFault
from .strategies import conditioning_eps, make_strategy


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


@dataclass
class EvaluationBatch:
    """Records of a batch of evaluations (arrays over the batch)."""

    designs: np.ndarray  # (n, d)
    value: np.ndarray  # penalised value, in the objective's own sense and unit
    cost: np.ndarray  # what optimisers minimise: value for "min", −value for "max"
    raw_value: np.ndarray  # objective at X where the loops close, else NaN
    feasible: np.ndarray
    reason: np.ndarray  # "" where feasible
    border: np.ndarray  # (n, d) B', NaN where feasible or not searched
    border_value: np.ndarray  # f(B')
    distance: np.ndarray  # d(B', X); 0 where feasible
    nr_iterations: np.ndarray
    model_calls: np.ndarray  # mechanism evaluations spent on this record (1 + bisection steps)
    # margin-only evaluations (Mechanism.margin) spent by the border search on this record; not
    # model calls and not journalled (a journal read back has zeros here)
    margin_calls: np.ndarray | None = None

    def __post_init__(self):
        if self.margin_calls is None:
            self.margin_calls = np.zeros(len(self.designs), dtype=np.int64)

    def __len__(self) -> int:
        return self.designs.shape[0]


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
        self.strategy = make_strategy(settings.strategy, slope=settings.slope, bound=settings.bound, sense=self.sense)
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

    def box_exit(self, delta: np.ndarray) -> np.ndarray:
        """Largest t ≤ 1 with G + t·delta inside the bounds, for each row of delta."""
        g = self.reference
        with np.errstate(divide="ignore", invalid="ignore"):
            t_up = np.where(delta > 0, (self.upper - g) / delta, np.inf)
            t_low = np.where(delta < 0, (self.lower - g) / delta, np.inf)
        t = np.minimum(np.min(t_up, axis=1), np.min(t_low, axis=1))
        return np.clip(t, 0.0, 1.0)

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
        extra = {"probe": probe} if probe is not None and self.mechanism.accepts_probe else {}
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
        x = np.array(np.atleast_2d(designs), dtype=float)
        n, dim = x.shape
        res = self.assess(x)
        value = res.value.copy()
        border = np.full((n, dim), np.nan)
        border_value = np.full(n, np.nan)
        distance = np.zeros(n)
        calls = np.ones(n, dtype=np.int64)
        margin_calls = np.zeros(n, dtype=np.int64)
        bad = np.flatnonzero(~res.feasible)
        if bad.size and self.strategy is not None:  # another strategy than the border penalty
            self.strategy.penalise(x, res, bad, self.lower, self.upper, conditioning_eps(self.mechanism), value, distance)
        elif bad.size:
            g = self.reference
            f_g = self.reference_value()
            s = self.settings.slope
            finite_x = np.where(np.isfinite(x[bad]), x[bad], g)  # a NaN coordinate is measured as if at G
            if self.settings.extension == "discontinuous":
                worst = self.settings.bound
                d = self.metric(finite_x - g)
                value[bad] = np.clip(worst + self.sense * s * d, -_BIG, _BIG)
                distance[bad] = d
            else:
                t, fb, steps, cheap = self._bisect(finite_x, f_g, res.margin[bad], res.fail_index[bad])
                margin_calls[bad] = cheap
                delta = finite_x - g
                border[bad] = np.clip(g + t[:, None] * delta, self.lower, self.upper)
                border_value[bad] = fb
                d = (1.0 - t) * self.metric(delta)
                distance[bad] = d
                value[bad] = np.clip(fb + self.sense * s * d, -_BIG, _BIG)  # finite, even for X near 1e308
                calls[bad] += steps
        return EvaluationBatch(
            designs=x,
            value=value,
            cost=self.sense * value,
            raw_value=res.raw_value,
            feasible=res.feasible,
            reason=res.reason,
            border=border,
            border_value=border_value,
            distance=distance,
            nr_iterations=res.nr_iterations,
            model_calls=calls,
            margin_calls=margin_calls,
        )

    def cost(self, designs: np.ndarray) -> np.ndarray:
        return self(designs).cost

    def _bisect(self, x: np.ndarray, f_g: float, margin_x: np.ndarray | None = None,
                fail_x: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Search of B' on [G, X] for every row at once (section 3.1).

        The bracket [t_lo, t_hi] has G + t_lo(X − G) feasible and G + t_hi(X − G)
        not: converged NR with |det J_v| ≥ ε moves t_lo up, anything else moves
        t_hi down, until the bracket is shorter than ``bisection_tol``. Where the
        mechanism reports a continuous margin (≥ 0 feasible, < 0 not) the next point
        is the Illinois variant of regula falsi on it, else the midpoint; see
        ``_next_points``. ``margin_x``/``fail_x``: the margin and failed configuration
        at X, if known. A mechanism offering a cheap ``margin`` (Mechanism.margin) has the
        bracket shrunk on that first and the result verified by two model calls
        (``_cheap_border``); the search below then only continues where they disagree.
        Returns t_lo, f at t_lo, the number of model calls and of margin-only calls.
        """
        g = self.reference
        delta = x - g
        length = self.metric(delta)
        k = x.shape[0]
        t_lo, t_hi = np.zeros(k), np.ones(k)
        f_lo = np.full(k, f_g)
        have_f = np.zeros(k, dtype=bool)  # f_lo already known at t_lo > 0 (the box exit was feasible)
        known = self._margin_at is not None and np.array_equal(self._margin_at, g)
        m_lo = np.full(k, self._reference_margin if known else np.nan)  # a moved G: midpoint until t_lo moves
        m_hi = np.full(k, np.nan) if margin_x is None else np.asarray(margin_x, dtype=float).copy()
        m_hi[~(m_hi < 0)] = np.nan  # X may be out for a reason of its own (bounds, a bad value): no margin then
        probe = np.full(k, -1, dtype=np.int64) if fail_x is None else np.asarray(fail_x, dtype=np.int64).copy()
        side = np.zeros(k, dtype=np.int8)  # which end the last step moved: +1 lo, −1 hi (Illinois)
        steps = np.zeros(k, dtype=np.int64)
        tol = self.settings.bisection_tol
        # The bounds are a box, so where [G, X] leaves it is known exactly: try that
        # point first, with its value (it is B' whenever it is feasible, as it mostly is;
        # a bisection would only approach it). If not, the bracket shrinks to [0, t_box].
        t_box = self.box_exit(delta)
        leaves = np.flatnonzero(t_box < 1.0)
        if leaves.size:
            # clipped: round-off must not put the exit point a hair outside the box
            res = self.assess(np.clip(g + t_box[leaves, None] * delta[leaves], self.lower, self.upper))
            ok = res.feasible
            t_lo[leaves] = np.where(ok, t_box[leaves], 0.0)
            f_lo[leaves] = np.where(ok, res.value, f_g)
            have_f[leaves] = ok
            t_hi[leaves] = t_box[leaves]
            m_hi[leaves] = np.where(~ok & (res.margin < 0), res.margin, np.nan)
            probe[leaves] = np.where(ok, -1, res.fail_index)
            steps[leaves] += 1
        cheap = np.zeros(k, dtype=np.int64)
        if callable(getattr(self.mechanism, "margin", None)):
            self._cheap_border(delta, length, t_lo, t_hi, f_lo, have_f, m_lo, m_hi, probe, steps, cheap)
        width0 = np.full(k, np.inf)
        width1 = np.full(k, np.inf)  # bracket widths one and two steps ago
        for _ in range(self.settings.max_bisections):
            active = np.flatnonzero((t_hi - t_lo) * length > tol)
            if active.size == 0:
                break
            tm = self._next_points(t_lo[active], t_hi[active], m_lo[active], m_hi[active], side[active],
                                   tol / length[active], (t_hi - t_lo)[active] > 0.5 * width1[active])
            res = self.assess(g + tm[:, None] * delta[active], need_value=False, probe=probe[active])
            ok = res.feasible
            margin = np.where(ok == (res.margin >= 0), res.margin, np.nan)  # a margin of the wrong sign is none
            width1[active], width0[active] = width0[active], t_hi[active] - t_lo[active]
            # Anderson–Björck: the end kept has its margin scaled by 1 − m_new/m_replaced (½ where
            # that is not in (0, 1)), so that a chord stuck on a curved margin moves past it
            with np.errstate(divide="ignore", invalid="ignore"):
                shrink_lo = 1.0 - margin / m_hi[active]
                shrink_hi = 1.0 - margin / m_lo[active]
            shrink_lo = np.where((shrink_lo > 0) & (shrink_lo < 1), shrink_lo, 0.5)
            shrink_hi = np.where((shrink_hi > 0) & (shrink_hi < 1), shrink_hi, 0.5)
            m_lo[active] = np.where(~ok & (side[active] < 0), shrink_lo * m_lo[active], m_lo[active])
            m_hi[active] = np.where(ok & (side[active] > 0), shrink_hi * m_hi[active], m_hi[active])
            t_lo[active] = np.where(ok, tm, t_lo[active])
            m_lo[active] = np.where(ok, margin, m_lo[active])
            have_f[active] &= ~ok
            t_hi[active] = np.where(ok, t_hi[active], tm)
            m_hi[active] = np.where(ok, m_hi[active], margin)
            probe[active] = np.where(ok, probe[active], res.fail_index)
            side[active] = np.where(ok, 1, -1)
            steps[active] += 1
        # the search asked feasibility only; the objective is computed once, at B'
        moved = np.flatnonzero((t_lo > 0) & ~have_f)
        if moved.size:
            res = self.assess(np.clip(g + t_lo[moved, None] * delta[moved], self.lower, self.upper))
            ok = res.feasible
            f_lo[moved] = np.where(ok, res.value, f_g)
            t_lo[moved] = np.where(ok, t_lo[moved], 0.0)  # (a model fault at B': fall back on G)
            steps[moved] += 1
        return t_lo, f_lo, steps, cheap

    def _safe_margin(self, designs: np.ndarray, at: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Mechanism.margin for a batch (``at``: one configuration per design, where the mechanism
        offers that), with NaN (no margin: the model search instead) where it fails or gives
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

    def _cheap_border(self, delta, length, t_lo, t_hi, f_lo, have_f, m_lo, m_hi, probe, steps, cheap) -> None:
        """Shrink the brackets with the mechanism's cheap margin, then verify with the model.

        Phase 1 brackets the root of the cheap margin on [t_lo, t_hi] to ``bisection_tol``
        (``margin_root``). Phase 2 asks the model at both ends of that small bracket: the inner
        point with its value (it is B' when feasible: one call for the point and its value), the
        outer one for feasibility only, its least-margin configuration probed first (a few
        configurations when it fails, as it should). The brackets then move only to what the model
        said, so t_lo stays a point the model found feasible and t_hi one it found infeasible;
        where it disagreed with the cheap margin (a Newton–Raphson that fails where the closed form
        closes, a branch jump) the bracket is whatever the model verified and the model search of
        ``_bisect`` goes on from there. All arrays are updated in place, rows of one batch at once.
        """
        g = self.reference
        tol = self.settings.bisection_tol
        rows = np.flatnonzero((t_hi - t_lo) * length > tol)
        if rows.size == 0:
            return
        # the margins at the ends: the model's where it gave one (the same function, by the
        # protocol), else from the cheap pass
        ma, mb, ib = m_lo[rows].copy(), m_hi[rows].copy(), probe[rows].copy()
        for m, t, end in ((ma, t_lo, "lo"), (mb, t_hi, "hi")):
            ask = np.flatnonzero(~np.isfinite(m))
            if ask.size:
                got, where = self._safe_margin(g + t[rows[ask], None] * delta[rows[ask]])
                m[ask] = got
                if end == "hi":
                    ib[ask] = where
                cheap[rows[ask]] += 1
        usable = (ma >= 0) & (mb < 0)  # NaN compares False: no sign change known, no cheap search
        rows = rows[usable]
        if rows.size == 0:
            return
        if self._margin_takes_a_configuration():
            t_in, t_out, i_out, calls, found = self._root_on_least_configuration(
                delta[rows], t_lo[rows], t_hi[rows], ma[usable], mb[usable], ib[usable], tol / length[rows])
        else:
            t_in, t_out, i_out, calls, found = margin_root(
                lambda t, r: self._safe_margin(g + t[:, None] * delta[rows[r]]),
                t_lo[rows], t_hi[rows], ma[usable], mb[usable], ib[usable], tol / length[rows],
                2 * self.settings.max_bisections)
        cheap[rows] += calls
        rows, t_in, t_out, i_out = rows[found], t_in[found], t_out[found], i_out[found]
        if rows.size == 0:
            return
        # the inner end, with its value, where it is not a verified end already
        ask = t_in > t_lo[rows]
        inner_ok = np.ones(rows.size, dtype=bool)
        if ask.any():
            r = rows[ask]
            res = self.assess(np.clip(g + t_in[ask, None] * delta[r], self.lower, self.upper))
            ok = self._move_to_verdict(r, t_in[ask], res, t_lo, t_hi, m_lo, m_hi, probe)
            inner_ok[ask] = ok
            f_lo[r] = np.where(ok, res.value, f_lo[r])
            have_f[r] |= ok
            steps[r] += 1
        # the outer end, feasibility only, where the inner one held and it is not t_hi already
        ask = inner_ok & (t_out < t_hi[rows])
        if ask.any():
            r = rows[ask]
            res = self.assess(g + t_out[ask, None] * delta[r], need_value=False, probe=i_out[ask])
            ok = self._move_to_verdict(r, t_out[ask], res, t_lo, t_hi, m_lo, m_hi, probe)
            have_f[r] &= ~ok  # feasible after all: the value at the new t_lo is not known
            steps[r] += 1

    def _margin_takes_a_configuration(self) -> bool:
        """Whether the mechanism's margin can be asked of one configuration (``margin(x, at=...)``)."""
        known = getattr(self, "_margin_takes_at", None)
        if known is None:
            try:
                known = "at" in inspect.signature(self.mechanism.margin).parameters
            except (TypeError, ValueError):
                known = False
            self._margin_takes_at = known
        return known

    def _root_on_least_configuration(self, delta, t_lo, t_hi, m_lo, m_hi, i_hi, tol_t, rounds: int = 8):
        """``margin_root`` on the rays G + t·delta, each on the margin of one configuration at a time.

        The design's margin is the least over its configurations. Where it is negative at t_hi,
        the configuration q where it is least is negative there too, and q's own margin is at
        least the design's, so ≥ 0 at t_lo: q's margin alone has a root in [t_lo, t_hi] and costs a
        fraction of the design's (one pose of the Hunt platform's 1125). Its bracket [t_in, t_out]
        holds a root of the design's margin as soon as that is ≥ 0 at t_in (it is < 0 at t_out,
        as q's is): one pass over all configurations checks it. Where it is not, another
        configuration is the least at t_in; the bracket becomes [t_lo, t_in] and the search goes
        on with that one, for at most ``rounds`` configurations. Returns what margin_root returns,
        for the rows given (a row not found goes to the model search).
        """
        g = self.reference
        k = t_lo.size
        lo, hi, mh, q = t_lo.copy(), t_hi.copy(), m_hi.copy(), i_hi.copy()
        t_in, t_out, i_out = lo.copy(), hi.copy(), q.copy()
        calls = np.zeros(k, dtype=np.int64)
        found = np.zeros(k, dtype=bool)
        live = q >= 0  # the least configuration at t_hi must be known
        for _ in range(rounds):
            r = np.flatnonzero(live)
            if r.size == 0:
                break
            mq_lo, _ = self._safe_margin(g + lo[r, None] * delta[r], at=q[r])  # ≥ the design's ≥ 0
            calls[r] += 1
            ti, to, _io, c, f = margin_root(
                lambda t, rr: self._safe_margin(g + t[:, None] * delta[r[rr]], at=q[r[rr]]),
                lo[r], hi[r], mq_lo, mh[r], q[r], tol_t[r], 2 * self.settings.max_bisections)
            calls[r] += c
            f &= mq_lo >= 0
            live[r[~f]] = False
            r, ti, to = r[f], ti[f], to[f]
            full = np.zeros(r.size)  # the design's margin at t_in; t_in = t_lo: known to be ≥ 0
            where = np.full(r.size, -1, dtype=np.int64)
            ask = ti > lo[r]
            if ask.any():
                full[ask], where[ask] = self._safe_margin(g + ti[ask, None] * delta[r[ask]])
                calls[r[ask]] += 1
            ok = full >= 0
            done = r[ok]
            t_in[done], t_out[done], i_out[done] = ti[ok], to[ok], q[done]
            found[done] = True
            live[done] = False
            again = ~ok & (full < 0) & (where >= 0)  # another configuration is the least at t_in
            live[r[~ok & ~again]] = False  # no margin there: the model search takes the row
            ra = r[again]
            hi[ra], mh[ra], q[ra] = ti[again], full[again], where[again]
        return t_in, t_out, i_out, calls, found

    @staticmethod
    def _move_to_verdict(r, t, res, t_lo, t_hi, m_lo, m_hi, probe) -> np.ndarray:
        """Move the brackets of rows r to the model's verdict at t: a feasible point becomes t_lo,
        an infeasible one t_hi with the configuration that failed; each end keeps the margin only
        if its sign agrees. Returns the verdict."""
        ok = res.feasible
        t_lo[r] = np.where(ok, t, t_lo[r])
        m_lo[r] = np.where(ok, np.where(res.margin >= 0, res.margin, np.nan), m_lo[r])
        t_hi[r] = np.where(ok, t_hi[r], t)
        m_hi[r] = np.where(ok, m_hi[r], np.where(res.margin < 0, res.margin, np.nan))
        probe[r] = np.where(ok, probe[r], res.fail_index)
        return ok

    @staticmethod
    def _next_points(t_lo, t_hi, m_lo, m_hi, side, tol_t, slow) -> np.ndarray:
        """The next trial points of the border search, one per active row.

        Regula falsi on the margin (the root of the chord through (t_lo, m_lo) and
        (t_hi, m_hi)), kept at least half a tolerance inside the bracket so that a
        point next to the border closes the bracket in one more call. The midpoint
        instead where either margin is unknown, and where the last two steps did not
        halve the bracket (``slow``): the search then never needs more than twice the
        halvings of a plain bisection, and needs far fewer on a smooth margin.
        """
        mid = 0.5 * (t_lo + t_hi)
        usable = np.isfinite(m_lo) & np.isfinite(m_hi) & (m_lo >= 0) & (m_hi < 0) & ~slow
        with np.errstate(divide="ignore", invalid="ignore"):
            chord = t_lo + (t_hi - t_lo) * m_lo / (m_lo - m_hi)
        guard = np.minimum(0.5 * tol_t, 0.25 * (t_hi - t_lo))
        chord = np.clip(chord, t_lo + guard, t_hi - guard)
        return np.where(usable & np.isfinite(chord), chord, mid)
