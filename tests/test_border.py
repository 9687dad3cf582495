"""Unit tests of penalopt/border.py on a toy model with known borders.

The toy model lives on the plane: a design x is feasible where every configuration's margin
φ_k(x) ≥ 0 (and x is inside the bounds); it reports the least margin as its margin and the
configuration where it is least as the one that failed. Along a ray G + t·(X − G) the border is
the root of t ↦ min_k φ_k(G + t(X − G)), which scipy.optimize.brentq finds independently.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from penalopt.border import (Bisection, Bracket, CheapMargin, PerConfigurationMargin, RegulaFalsi, Verdict, box_exit,
                             cheap_search, model_search, search, try_box_exit, value_at_border)
from penalopt.mechanisms.base import MechanismResult

G = np.zeros(2)
LOWER, UPPER = np.full(2, -3.0), np.full(2, 3.0)
TOL = 1e-9  # the bracket's length on [G, X] in the (Euclidean) distance of the toy


class Toy:
    """What the border search asks of a penalised objective: assess, safe_margin, the bounds.

    ``phi(x) -> (n, K)`` margins per configuration; ``cheap``: the margin ``safe_margin`` gives
    (default: phi itself); ``report_margin=False``: assess reports no margin (NaN)."""

    def __init__(self, phi, cheap=None, report_margin=True, fault_at_value=None):
        self.phi, self.cheap = phi, cheap or phi
        self.report_margin = report_margin
        self.fault_at_value = fault_at_value  # rows asked with their value where this is True are infeasible
        self.lower, self.upper = LOWER, UPPER
        self.calls: list[tuple[str, int, bool]] = []

    def assess(self, designs, need_value=True, probe=None):
        self.calls.append(("assess", len(designs), need_value))
        m = self.phi(designs)
        least = m.min(axis=1)
        inside = np.all((designs >= LOWER) & (designs <= UPPER), axis=1)
        ok = (least >= 0) & inside
        if need_value and self.fault_at_value is not None:
            ok &= ~self.fault_at_value(designs)
        value = np.where(ok, designs.sum(axis=1), np.nan)  # f(x) = x₁ + x₂
        out = MechanismResult.empty(len(designs))
        out.feasible, out.value, out.raw_value = ok, value, value
        out.margin = least if self.report_margin else np.full(len(designs), np.nan)
        out.fail_index = np.where(ok, -1, np.argmin(m, axis=1))
        return out

    def safe_margin(self, designs, at=None):
        self.calls.append(("margin", len(designs), at is not None))
        m = self.cheap(designs)
        if at is not None:
            return m[np.arange(len(designs)), at], np.asarray(at)
        return m.min(axis=1), np.argmin(m, axis=1)

    def model_calls(self) -> int:
        return sum(n for kind, n, _ in self.calls if kind == "assess")


def disc(x):  # the unit disc: t* = 1/|X| exactly
    return (1.0 - np.sum(x**2, axis=1))[:, None]


def cubic(x):
    return (1.0 - (x[:, 0] + 0.5 * x[:, 1]) ** 3)[:, None]


def exponential(x):
    return (np.exp(-x[:, 0]) - 0.3 - 0.2 * x[:, 1])[:, None]


def curved(x):  # steep at G, flat at the border: a chord from G lands far short of the root
    return (np.exp(-8.0 * np.sqrt(np.sum(x**2, axis=1))) - math.exp(-8.0))[:, None]


FUNCTIONS = {"disc": disc, "cubic": cubic, "exponential": exponential, "curved": curved}
# infeasible ends X inside the bounds, each ray crossing each border once
X = np.array([[2.0, 0.5], [1.5, 1.5], [0.3, 2.5], [2.9, -0.4], [1.2, 2.0]])


def true_roots(phi, x):
    """t* of each ray by brentq on the least margin (xtol 1e-14: far below TOL)."""
    return np.array([brentq(lambda t: phi((G + t * (xi - G))[None, :]).min(), 0.0, 1.0, xtol=1e-14) for xi in x])


def bracket(x, toy=None, m_g=np.nan, margin_x=None):
    delta = x - G
    return Bracket.on_rays(G, delta, np.linalg.norm(delta, axis=1), TOL, 0.0, m_g, margin_x)


def assert_brackets_root(b, t_star):
    # lo feasible and hi infeasible for the model, so the root lies between them (brentq's own
    # error, 1e-14 plus 4 ulp, is the slack); closed to TOL in the distance
    assert np.all(b.lo <= t_star + 1e-13) and np.all(b.hi >= t_star - 1e-13), (b.lo, t_star, b.hi)
    assert np.all((b.hi - b.lo) * b.length <= TOL * (1 + 1e-12))


@pytest.mark.parametrize("name", sorted(FUNCTIONS))
@pytest.mark.parametrize("strategy", [Bisection, RegulaFalsi])
def test_model_search_brackets_the_brentq_root(name, strategy):
    phi = FUNCTIONS[name]
    toy = Toy(phi)
    b = bracket(X, m_g=phi(G[None, :])[0, 0], margin_x=phi(X).min(axis=1))
    model_search(toy, b, strategy(len(X)), 200)
    assert_brackets_root(b, true_roots(phi, X))
    if name == "disc":  # and the root known in closed form
        assert np.all(np.abs(b.lo - 1.0 / np.linalg.norm(X, axis=1)) <= TOL / np.linalg.norm(X, axis=1) + 1e-15)


def test_bisection_halves_the_bracket_each_call():
    # a bracket of length |X| halved n times is |X|·2⁻ⁿ: the search stops at the first n with
    # |X|·2⁻ⁿ ≤ TOL, the same n on every ray whatever the function
    toy = Toy(cubic)
    b = bracket(X)
    model_search(toy, b, Bisection(len(X)), 200)
    expected = np.ceil(np.log2(np.linalg.norm(X, axis=1) / TOL))
    assert np.array_equal(b.steps, expected.astype(np.int64))


def search_steps(phi, strategy):
    b = bracket(X, m_g=phi(G[None, :])[0, 0], margin_x=phi(X).min(axis=1))
    model_search(Toy(phi), b, strategy(len(X)), 200)
    return b.steps


@pytest.mark.parametrize("name", sorted(FUNCTIONS))
def test_regula_falsi_needs_fewer_calls_than_bisection(name):
    # bisection needs ⌈log2(|X|/TOL)⌉ = 31–32 calls on these rays; the chord on a margin that is
    # smooth near the root needs fewer, on every ray
    assert np.all(search_steps(FUNCTIONS[name], RegulaFalsi) < search_steps(FUNCTIONS[name], Bisection))


def test_anderson_bjorck_unsticks_the_chord_on_a_convex_margin():
    # on the cubic the margin is convex past its root, so plain regula falsi keeps one end and
    # converges linearly (the forced midpoints then take over: 88 calls over the five rays, 0.56
    # of bisection's 158); scaling the kept end's margin gives superlinear convergence (58 calls,
    # 0.37). Half of bisection's calls separates the two with room for a call more or less on
    # another CPU's rounding.
    assert search_steps(cubic, RegulaFalsi).sum() <= 0.5 * search_steps(cubic, Bisection).sum()


def test_regula_falsi_without_margins_is_bisection():
    toy = Toy(exponential, report_margin=False)
    b_rf, b_bi = bracket(X), bracket(X)
    model_search(toy, b_rf, RegulaFalsi(len(X)), 200)
    model_search(Toy(exponential), b_bi, Bisection(len(X)), 200)
    assert np.array_equal(b_rf.lo, b_bi.lo) and np.array_equal(b_rf.steps, b_bi.steps)


def test_a_verdict_moves_only_the_end_it_speaks_of():
    b = bracket(X[:2])
    res = MechanismResult.empty(2)
    res.feasible = np.array([True, False])
    res.margin = np.array([-0.5, -0.25])  # row 0: feasible with a negative margin: that margin is none
    res.fail_index = np.array([-1, 3])
    res.value = np.array([7.0, np.nan])
    ok = b.move(np.arange(2), np.array([0.25, 0.75]), Verdict.of(res, with_value=True))
    assert ok.tolist() == [True, False]
    assert b.lo.tolist() == [0.25, 0.0] and b.hi.tolist() == [1.0, 0.75]
    assert np.isnan(b.m_lo[0]) and b.m_hi[1] == -0.25 and b.probe[1] == 3
    assert b.value[0] == 7.0 and b.valued.tolist() == [True, False] and b.steps.tolist() == [1, 1]
    # feasible again without the value: lo moves and its value is no longer known
    res.feasible = np.array([True, True])
    res.margin = np.array([0.125, 0.5])
    b.move(np.arange(2), np.array([0.5, 0.5]), Verdict.of(res, with_value=False))
    assert b.lo.tolist() == [0.5, 0.5] and b.valued.tolist() == [False, False] and b.m_lo.tolist() == [0.125, 0.5]


def test_box_exit_is_where_the_ray_leaves_the_bounds():
    # from G = 0 to (6, 1.5): x₁ = 3 at t = ½; to (−1, −12): x₂ = −3 at t = ¼; (1, 1) stays inside
    x = np.array([[6.0, 1.5], [-1.0, -12.0], [1.0, 1.0]])
    assert box_exit(G, x - G, LOWER, UPPER).tolist() == [0.5, 0.25, 1.0]
    toy = Toy(lambda d: (100.0 - np.sum(d**2, axis=1))[:, None])  # feasible far beyond the box
    b = bracket(x)
    try_box_exit(toy, b)
    # the exit point is feasible: it is B', with its value, in one call; the third ray is untouched
    assert b.lo.tolist() == [0.5, 0.25, 0.0] and b.hi.tolist() == [0.5, 0.25, 1.0]
    assert b.valued.tolist() == [True, True, False] and b.value[:2].tolist() == [3.75, -3.25]
    assert toy.calls == [("assess", 2, True)]


def test_cheap_margin_search_is_verified_by_two_model_calls():
    toy = Toy(exponential)
    b = bracket(X)
    cheap_search(toy, b, CheapMargin(120))
    assert_brackets_root(b, true_roots(exponential, X))
    # the model is asked twice per ray (the inner end with its value, the outer one without);
    # the margins at both ends and the root finding are margin-only calls
    assert toy.model_calls() == 2 * len(X) and np.all(b.steps == 2) and np.all(b.margin_calls > 2)
    assert np.all(b.valued)


@pytest.mark.parametrize("shift", [0.05, -0.05])
def test_a_lying_cheap_margin_costs_calls_not_the_border(shift):
    toy = Toy(exponential, cheap=lambda d: exponential(d) + shift)  # its root off the border, either side
    b = bracket(X)
    search(toy, b, CheapMargin(120), RegulaFalsi, 200)
    assert_brackets_root(b, true_roots(exponential, X))
    assert np.all(b.steps > 2)  # the verification disagreed: the model search went on


def two_configurations(x):
    """Along each ray (t = x₁/2 on the rays below) configuration 0 is the least at X but
    configuration 1 crosses first: φ₀ = 0.9 − 1.9t, φ₁ = 0.3 − 0.75t, border t* = 0.4."""
    t = x[:, 0] / 2.0
    return np.stack([0.9 - 1.9 * t, 0.3 - 0.75 * t], axis=1)


def test_per_configuration_margin_moves_to_the_configuration_that_crosses_first():
    x = np.array([[2.0, 0.0], [2.0, 1.0], [2.0, -2.0]])
    toy = Toy(two_configurations)
    b = bracket(x, margin_x=two_configurations(x).min(axis=1))
    b.probe[:] = 0  # the model said configuration 0 failed at X
    cheap_search(toy, b, PerConfigurationMargin(120))
    assert_brackets_root(b, np.full(len(x), 0.4))
    assert np.allclose(true_roots(two_configurations, x), 0.4, atol=1e-13)  # brentq agrees with the hand value
    # found on the cheap margins alone: the model's two verifying calls per ray
    assert np.all(b.steps == 2)
    assert any(kind == "margin" and at for kind, _, at in toy.calls)  # one configuration at a time


def test_value_at_border_is_asked_once_and_falls_back_on_g_if_it_fails():
    x = np.array([[2.0, 0.0], [0.0, 2.0]])
    toy = Toy(disc, fault_at_value=lambda d: d[:, 1] > 0.1)  # the second ray's B' fails when its value is asked
    b = bracket(x)
    model_search(toy, b, Bisection(2), 200)
    steps = b.steps.copy()
    value_at_border(toy, b)
    assert b.lo[0] == pytest.approx(0.5, abs=TOL) and b.value[0] == pytest.approx(2 * b.lo[0], rel=1e-15)
    assert b.lo[1] == 0.0 and b.value[1] == 0.0  # G and f(G)
    assert np.array_equal(b.steps, steps + 1)


def test_search_runs_box_exit_cheap_margin_model_search_in_that_order():
    toy = Toy(exponential)
    x = np.vstack([X, [[6.0, 0.5]]])  # the last ray leaves the box first (t = ½, outside the border)
    b = bracket(x)
    search(toy, b, CheapMargin(120), RegulaFalsi, 200)
    assert toy.calls[0] == ("assess", 1, True)  # the box exit
    assert_brackets_root(b, true_roots(exponential, x))
    assert np.all(b.valued)
