"""The border search: B' on the segment [G, X] for every infeasible row of a batch (section 3.1).

Each row is a ray G + t·(X − G), t in [0, 1], and its ``Bracket`` [lo, hi] has G + lo·(X − G)
found feasible by the model and G + hi·(X − G) found infeasible (or outside the bounds). Only
the model's verdict moves a bracket (``Bracket.move``); the strategies below choose where to ask:

``box_exit``
    The bounds are a box, so where the ray leaves it is known exactly: that point is asked
    first, with its value (it is B' whenever it is feasible, as it mostly is).
``CheapMargin``, ``PerConfigurationMargin``
    Where the mechanism declares a cheap ``margin`` (Capabilities.margin, .margin_at), the root
    of that margin is bracketed first (Chandrupatla's method, bracket.margin_root), over all
    configurations or one configuration at a time, and the small bracket found is then verified
    with two model calls (``verify``).
``RegulaFalsi``, ``Bisection``
    The model search (``model_search``): feasibility-only calls until the bracket is shorter
    than the tolerance, at the root of the chord through the model's margins at both ends
    (Anderson–Björck), or at the midpoint (the method's halving) where a margin is missing.

``search`` runs them in that order and computes the objective once, at B' (``value_at_border``).
A model here is anything with ``assess(designs, need_value=True, probe=None) -> MechanismResult``,
``safe_margin(designs, at=None) -> (margin, configuration)`` (NaN where there is none),
``lower`` and ``upper``: the penalised objective (penalty.py), or a toy in the tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .bracket import margin_root


def box_exit(origin: np.ndarray, delta: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Largest t ≤ 1 with origin + t·delta inside the bounds, for each row of delta."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t_up = np.where(delta > 0, (upper - origin) / delta, np.inf)
        t_low = np.where(delta < 0, (lower - origin) / delta, np.inf)
    t = np.minimum(np.min(t_up, axis=1), np.min(t_low, axis=1))
    return np.clip(t, 0.0, 1.0)


@dataclass(frozen=True)
class Verdict:
    """The model's answer at one point per row: feasible or not, its margin where the sign of the
    margin agrees with that (NaN otherwise: a margin of the wrong sign is none), the configuration
    that failed, and the objective where it was asked for."""

    ok: np.ndarray
    margin: np.ndarray
    fail: np.ndarray
    value: np.ndarray | None = None

    @classmethod
    def of(cls, result, with_value: bool) -> "Verdict":
        ok = result.feasible
        margin = np.where(ok == (result.margin >= 0), result.margin, np.nan)
        return cls(ok, margin, result.fail_index, result.value if with_value else None)


@dataclass
class Bracket:
    """The brackets [lo, hi] of the border on the rays origin + t·delta, one row per ray.

    lo is a point the model found feasible (0: G itself), hi one it found infeasible or outside
    the bounds (1: X). m_lo, m_hi: the model's margins there (NaN: unknown); probe: the
    configuration that failed at hi (−1: unknown); value: f at lo where ``valued``. steps and
    margin_calls count the model and margin-only calls spent on each row.
    """

    origin: np.ndarray  # G (d,)
    delta: np.ndarray  # X − G (k, d)
    length: np.ndarray  # |X − G| in the distance metric (k,)
    tol: float  # the bracket is closed when (hi − lo)·length ≤ tol
    origin_value: float  # f(G)
    lo: np.ndarray
    hi: np.ndarray
    m_lo: np.ndarray
    m_hi: np.ndarray
    probe: np.ndarray
    value: np.ndarray
    valued: np.ndarray
    steps: np.ndarray
    margin_calls: np.ndarray

    @classmethod
    def on_rays(cls, origin, delta, length, tol, origin_value, origin_margin=np.nan, margin_x=None,
                fail_x=None) -> "Bracket":
        """[0, 1] on each ray origin + t·delta, with what is known at both ends (``origin_margin``:
        the model's margin at G; ``margin_x``, ``fail_x``: its margin and failed configuration at X)."""
        k = delta.shape[0]
        m_hi = np.full(k, np.nan) if margin_x is None else np.asarray(margin_x, dtype=float).copy()
        m_hi[~(m_hi < 0)] = np.nan  # X may be out for a reason of its own (bounds, a bad value): no margin then
        probe = np.full(k, -1, dtype=np.int64) if fail_x is None else np.asarray(fail_x, dtype=np.int64).copy()
        return cls(origin, delta, np.asarray(length, dtype=float), float(tol), float(origin_value),
                   lo=np.zeros(k), hi=np.ones(k), m_lo=np.full(k, float(origin_margin)), m_hi=m_hi, probe=probe,
                   value=np.full(k, float(origin_value)), valued=np.zeros(k, dtype=bool),
                   steps=np.zeros(k, dtype=np.int64), margin_calls=np.zeros(k, dtype=np.int64))

    def points(self, rows: np.ndarray, t: np.ndarray) -> np.ndarray:
        return self.origin + t[:, None] * self.delta[rows]

    def border(self) -> np.ndarray:
        """The point lo of every ray (B' once the search is done), not clipped to the bounds."""
        return self.origin + self.lo[:, None] * self.delta

    def open(self) -> np.ndarray:
        """The rows whose bracket is still longer than the tolerance."""
        return np.flatnonzero((self.hi - self.lo) * self.length > self.tol)

    def move(self, rows: np.ndarray, t: np.ndarray, verdict: Verdict) -> np.ndarray:
        """The model said ``verdict`` at t on rows: a feasible point becomes lo (with its value if
        asked), an infeasible one hi (with the configuration that failed). One model call each."""
        ok = verdict.ok
        self.lo[rows] = np.where(ok, t, self.lo[rows])
        self.m_lo[rows] = np.where(ok, verdict.margin, self.m_lo[rows])
        self.hi[rows] = np.where(ok, self.hi[rows], t)
        self.m_hi[rows] = np.where(ok, self.m_hi[rows], verdict.margin)
        self.probe[rows] = np.where(ok, self.probe[rows], verdict.fail)
        if verdict.value is not None:
            self.value[rows] = np.where(ok, verdict.value, self.value[rows])
        # a feasible point asked without its value: the value at the new lo is not known
        self.valued[rows] = np.where(ok, verdict.value is not None, self.valued[rows])
        self.steps[rows] += 1
        return ok


def verdict_at(model, b: Bracket, rows: np.ndarray, t: np.ndarray, with_value: bool, probe=None) -> Verdict:
    """One model call at t on rows. A point asked with its value is clipped to the bounds
    (round-off must not put B' a hair outside the box); one asked for feasibility alone is not,
    and its configuration ``probe`` is tested first."""
    pts = b.points(rows, t)
    if with_value:
        res = model.assess(np.clip(pts, model.lower, model.upper))
    else:
        res = model.assess(pts, need_value=False, probe=probe)
    return Verdict.of(res, with_value)


def ask(model, b: Bracket, rows: np.ndarray, t: np.ndarray, with_value: bool, probe=None) -> np.ndarray:
    """One model call at t on rows (verdict_at), the bracket moved to its verdict."""
    return b.move(rows, t, verdict_at(model, b, rows, t, with_value, probe))


def try_box_exit(model, b: Bracket) -> None:
    """Ask where each ray leaves the box first, with its value; the bracket becomes [0, t_box]
    where that point is infeasible (everything past it is outside the bounds)."""
    t_box = box_exit(b.origin, b.delta, model.lower, model.upper)
    leaves = np.flatnonzero(t_box < 1.0)
    if leaves.size:
        b.hi[leaves] = t_box[leaves]
        ask(model, b, leaves, t_box[leaves], with_value=True)


def value_at_border(model, b: Bracket) -> None:
    """The objective at lo where the search moved lo without it (one call, with the value); where
    the model faults there after all, the row falls back on G."""
    moved = np.flatnonzero((b.lo > 0) & ~b.valued)
    if moved.size:
        res = model.assess(np.clip(b.points(moved, b.lo[moved]), model.lower, model.upper))
        ok = res.feasible
        b.value[moved] = np.where(ok, res.value, b.origin_value)
        b.lo[moved] = np.where(ok, b.lo[moved], 0.0)
        b.valued[moved] = ok
        b.steps[moved] += 1


# -- the cheap phase: the root of the mechanism's own margin, verified by the model -----------------
@dataclass(frozen=True)
class Roots:
    """Brackets [t_in, t_out] of the roots of a cheap margin on some rows: margin ≥ 0 at t_in and
    < 0 at t_out, the configuration reported at t_out, margin calls per row, whether found."""

    t_in: np.ndarray
    t_out: np.ndarray
    i_out: np.ndarray
    calls: np.ndarray
    found: np.ndarray


@dataclass(frozen=True)
class CheapMargin:
    """The root of the mechanism's margin over all its configurations (Capabilities.margin)."""

    max_steps: int

    def roots(self, model, b: Bracket, rows, m_lo, m_hi, i_hi) -> Roots:
        return Roots(*margin_root(lambda t, r: model.safe_margin(b.points(rows[r], t)), b.lo[rows], b.hi[rows],
                                  m_lo, m_hi, i_hi, b.tol / b.length[rows], self.max_steps))


@dataclass(frozen=True)
class PerConfigurationMargin(CheapMargin):
    """``margin_root`` on the margin of one configuration at a time (Capabilities.margin_at).

    The design's margin is the least over its configurations. Where it is negative at hi, the
    configuration q where it is least is negative there too, and q's own margin is at least the
    design's, so ≥ 0 at lo: q's margin alone has a root in [lo, hi] and costs a fraction of the
    design's (one pose of the Hunt platform's 1125). Its bracket [t_in, t_out] holds a root of
    the design's margin as soon as that is ≥ 0 at t_in (it is < 0 at t_out, as q's is): one pass
    over all configurations checks it. Where it is not, another configuration is the least at
    t_in; the bracket becomes [lo, t_in] and the search goes on with that one, for at most
    ``rounds`` configurations (a row not found goes to the model search).
    """

    rounds: int = 8

    def roots(self, model, b: Bracket, rows, m_lo, m_hi, i_hi) -> Roots:
        k = rows.size
        lo, hi, mh, q = b.lo[rows].copy(), b.hi[rows].copy(), m_hi.copy(), i_hi.copy()
        out = Roots(lo.copy(), hi.copy(), q.copy(), np.zeros(k, dtype=np.int64), np.zeros(k, dtype=bool))
        tol_t = b.tol / b.length[rows]
        live = q >= 0  # the least configuration at hi must be known
        for _ in range(self.rounds):
            r = np.flatnonzero(live)
            if r.size == 0:
                break
            mq_lo, _ = model.safe_margin(b.points(rows[r], lo[r]), at=q[r])  # ≥ the design's ≥ 0
            out.calls[r] += 1
            ti, to, _io, c, f = margin_root(lambda t, rr: model.safe_margin(b.points(rows[r[rr]], t), at=q[r[rr]]),
                                            lo[r], hi[r], mq_lo, mh[r], q[r], tol_t[r], self.max_steps)
            out.calls[r] += c
            f &= mq_lo >= 0
            live[r[~f]] = False
            r, ti, to = r[f], ti[f], to[f]
            full = np.zeros(r.size)  # the design's margin at t_in; t_in = lo: known to be ≥ 0
            where = np.full(r.size, -1, dtype=np.int64)
            inner = ti > lo[r]
            if inner.any():
                full[inner], where[inner] = model.safe_margin(b.points(rows[r[inner]], ti[inner]))
                out.calls[r[inner]] += 1
            ok = full >= 0
            done = r[ok]
            out.t_in[done], out.t_out[done], out.i_out[done] = ti[ok], to[ok], q[done]
            out.found[done] = True
            live[done] = False
            again = ~ok & (full < 0) & (where >= 0)  # another configuration is the least at t_in
            live[r[~ok & ~again]] = False  # no margin there: the model search takes the row
            ra = r[again]
            hi[ra], mh[ra], q[ra] = ti[again], full[again], where[again]
        return out


def cheap_search(model, b: Bracket, finder: CheapMargin) -> None:
    """Shrink the open brackets on the mechanism's cheap margin, then verify with the model.

    The margins at the ends are the model's where it gave one (the same function, by the
    protocol), else asked of the cheap margin; rows without a sign change go straight to the
    model search. ``finder`` brackets the root on the others, and ``verify`` asks the model.
    """
    rows = b.open()
    if rows.size == 0:
        return
    ma, mb, ib = b.m_lo[rows].copy(), b.m_hi[rows].copy(), b.probe[rows].copy()
    for m, t, end in ((ma, b.lo, "lo"), (mb, b.hi, "hi")):
        unknown = np.flatnonzero(~np.isfinite(m))
        if unknown.size:
            got, where = model.safe_margin(b.points(rows[unknown], t[rows[unknown]]))
            m[unknown] = got
            if end == "hi":
                ib[unknown] = where
            b.margin_calls[rows[unknown]] += 1
    usable = (ma >= 0) & (mb < 0)  # NaN compares False: no sign change known, no cheap search
    rows = rows[usable]
    if rows.size == 0:
        return
    roots = finder.roots(model, b, rows, ma[usable], mb[usable], ib[usable])
    b.margin_calls[rows] += roots.calls
    f = roots.found
    verify(model, b, rows[f], roots.t_in[f], roots.t_out[f], roots.i_out[f])


def verify(model, b: Bracket, rows, t_in, t_out, i_out) -> None:
    """Ask the model at both ends of the cheap margin's bracket: the inner point with its value (it
    is B' when feasible), the outer one for feasibility only, its least-margin configuration probed
    first. The bracket moves only to what the model said; where it disagreed with the cheap margin
    (a Newton–Raphson that fails where the closed form closes, a branch jump) the model search
    goes on from what was verified."""
    if rows.size == 0:
        return
    inner = t_in > b.lo[rows]  # not a verified end already
    inner_ok = np.ones(rows.size, dtype=bool)
    if inner.any():
        inner_ok[inner] = ask(model, b, rows[inner], t_in[inner], with_value=True)
    outer = inner_ok & (t_out < b.hi[rows])  # where the inner end held and it is not hi already
    if outer.any():
        ask(model, b, rows[outer], t_out[outer], with_value=False, probe=i_out[outer])


# -- the model search ---------------------------------------------------------------------------
class Bisection:
    """The method's halving: the midpoint of each bracket."""

    def __init__(self, k: int):
        self.k = k

    def points(self, b: Bracket, rows: np.ndarray) -> np.ndarray:
        return 0.5 * (b.lo[rows] + b.hi[rows])

    def observe(self, b: Bracket, rows: np.ndarray, verdict: Verdict) -> None:
        """What the strategy learns of a verdict before the bracket moves to it (nothing here)."""


class RegulaFalsi(Bisection):
    """Regula falsi on the model's margin (the root of the chord through the margins at both ends),
    Anderson–Björck's scaling of the end kept, the midpoint where a margin is missing.

    Each point is kept at least half a tolerance inside the bracket, so that a point next to the
    border closes it in one more call. Where the last two steps did not halve the bracket, the
    midpoint: the search then never needs more than twice the halvings of a bisection, and far
    fewer on a smooth margin.
    """

    def __init__(self, k: int):
        super().__init__(k)
        self.side = np.zeros(k, dtype=np.int8)  # which end the last step moved: +1 lo, −1 hi
        self.width0 = np.full(k, np.inf)
        self.width1 = np.full(k, np.inf)  # bracket widths one and two steps ago

    def points(self, b: Bracket, rows: np.ndarray) -> np.ndarray:
        lo, hi, m_lo, m_hi = b.lo[rows], b.hi[rows], b.m_lo[rows], b.m_hi[rows]
        slow = (b.hi - b.lo)[rows] > 0.5 * self.width1[rows]
        mid = super().points(b, rows)
        usable = np.isfinite(m_lo) & np.isfinite(m_hi) & (m_lo >= 0) & (m_hi < 0) & ~slow
        with np.errstate(divide="ignore", invalid="ignore"):
            chord = lo + (hi - lo) * m_lo / (m_lo - m_hi)
        guard = np.minimum(0.5 * (b.tol / b.length[rows]), 0.25 * (hi - lo))
        chord = np.clip(chord, lo + guard, hi - guard)
        return np.where(usable & np.isfinite(chord), chord, mid)

    def observe(self, b: Bracket, rows: np.ndarray, verdict: Verdict) -> None:
        ok, margin, side = verdict.ok, verdict.margin, self.side[rows]
        self.width1[rows], self.width0[rows] = self.width0[rows], b.hi[rows] - b.lo[rows]
        # Anderson–Björck: the end kept has its margin scaled by 1 − m_new/m_replaced (½ where that
        # is not in (0, 1)), so that a chord stuck on a curved margin moves past it
        with np.errstate(divide="ignore", invalid="ignore"):
            shrink_lo = 1.0 - margin / b.m_hi[rows]
            shrink_hi = 1.0 - margin / b.m_lo[rows]
        shrink_lo = np.where((shrink_lo > 0) & (shrink_lo < 1), shrink_lo, 0.5)
        shrink_hi = np.where((shrink_hi > 0) & (shrink_hi < 1), shrink_hi, 0.5)
        b.m_lo[rows] = np.where(~ok & (side < 0), shrink_lo * b.m_lo[rows], b.m_lo[rows])
        b.m_hi[rows] = np.where(ok & (side > 0), shrink_hi * b.m_hi[rows], b.m_hi[rows])
        self.side[rows] = np.where(ok, 1, -1)


def model_search(model, b: Bracket, strategy: Bisection, max_steps: int, with_value: bool = False) -> None:
    """Model calls until every bracket is closed or ``max_steps`` calls were spent on it:
    feasibility only, each row's configuration that failed last probed first, or, ``with_value``,
    with the objective (the point clipped to the bounds, as every valued call), so that the last
    feasible step is B' with its value and needs no call after the search."""
    for _ in range(max_steps):
        rows = b.open()
        if rows.size == 0:
            break
        t = strategy.points(b, rows)
        verdict = verdict_at(model, b, rows, t, with_value, probe=b.probe[rows])
        strategy.observe(b, rows, verdict)
        b.move(rows, t, verdict)


def search(model, b: Bracket, cheap: CheapMargin | None, step: type[Bisection], max_steps: int,
           with_value: bool = False) -> Bracket:
    """B' on every ray of ``b``: the box exit, the cheap margin (``cheap``, if the mechanism has
    one), the model search (its steps ``with_value`` or not), then the objective at B' where it
    is not known yet. Returns ``b``, lo being B'."""
    try_box_exit(model, b)
    if cheap is not None:
        cheap_search(model, b, cheap)
    model_search(model, b, step(b.lo.size), max_steps, with_value)
    value_at_border(model, b)
    return b
