"""The planar ejector of section 4 against geometry and dynamics computed here from scratch.

The oracles below do not use the model's formulas: the arm angle comes from a
textbook circle–circle intersection, the Jacobians from the geometry of that
intersection (or finite differences), and the final speed from a time
integration with scipy.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from conftest import EJECTOR_G, EJECTOR_TORQUE_OPT, EJECTOR_VELOCITY_OPT
from penalopt.mechanisms import AssemblySettings, PlanarEjector

R = 0.07  # ball radius, m
M = 0.3  # ball mass, kg
L = 0.2  # stroke, m
GRAV = 9.81
CM = 0.01
EPS = {"jv": 6e-3, "ju": 1e-3}  # the shipped configs' thresholds

# designs (cm) whose loops close over the whole stroke (checked in the first test)
CLOSING_DESIGNS = [
    EJECTOR_G,
    EJECTOR_TORQUE_OPT,
    EJECTOR_VELOCITY_OPT,
    np.array([-4.23, 11.72, 11.97]),
    np.array([-0.28, 17.79, 18.81]),
    np.array([-7.51, 13.41, 13.65]),
]


def ejector(objective: str = "max_torque", eps=EPS, **options) -> PlanarEjector:
    return PlanarEjector(objective, AssemblySettings(eps=dict(eps)), options)


def wrap(a):
    """Angle difference folded into (−π, π]."""
    return np.angle(np.exp(1j * np.asarray(a)))


# -- an independent oracle of the loop -------------------------------------------------------
def intersections(u, x, z, l):
    """Both arm tips Y = l(cos v, sin v) with |W + Y| = R, W = (u√3/2 + x, u/2 − z).

    Y lies on the circle of radius l about the origin and on the circle of
    radius R about −W: the chord construction (distance a along the line of
    centres, half-chord k across it). Returns the two angles and, for each,
    ∂h/∂v and ∂h/∂u from the geometry: h = |W + Y|², so ∂h/∂v = 2(W+Y)·∂Y/∂v
    and ∂h/∂u = 2(W+Y)·∂W/∂u with ∂W/∂u = (√3/2, 1/2).
    """
    w = np.array([u * np.sqrt(3) / 2 + x, u / 2 - z])
    centre = -w
    dist = np.linalg.norm(centre)
    a = (l**2 - R**2 + dist**2) / (2 * dist)
    with np.errstate(invalid="ignore"):
        k = np.sqrt(l**2 - a**2)  # NaN where the circles do not meet
    e = centre / dist
    perp = np.array([-e[1], e[0]])
    out = []
    for sign in (+1, -1):
        y = a * e + sign * k * perp
        v = np.arctan2(y[1], y[0])
        dy_dv = np.array([-y[1], y[0]])
        out.append((v, 2 * (w + y) @ dy_dv, 2 * (w + y) @ np.array([np.sqrt(3) / 2, 0.5])))
    return out


def pushing_branch(x, z, l, us):
    """v(u) on the branch the method follows, with ∂h/∂v and ∂h/∂u there.

    At u = 0 the root with the larger ∂h/∂u (the arm behind the ball); after
    that, the root with the same sign of ∂h/∂v (the two roots have opposite
    signs, and a branch cannot change sign without passing J_v = 0).
    """
    roots = intersections(us[0], x, z, l)
    start = max(roots, key=lambda r: r[2])
    sign = np.sign(start[1])
    v, jv, ju = [], [], []
    for u in us:
        r = [r for r in intersections(u, x, z, l) if np.sign(r[1]) == sign][0]
        v.append(r[0])
        jv.append(r[1])
        ju.append(r[2])
    return np.array(v), np.array(jv), np.array(ju)


# -- the loop ------------------------------------------------------------------------------
@pytest.mark.parametrize("kernel", ["compiled", "numpy"])
@pytest.mark.parametrize("design", CLOSING_DESIGNS, ids=lambda d: ",".join(f"{c:g}" for c in d))
def test_newton_raphson_follows_the_closed_form_along_the_stroke(design, kernel):
    mech = ejector(kernel=kernel)
    v, ju, jv, converged, _ = mech.solve_stroke(design[None, :] * CM)
    assert converged.all()
    x, z, l = design * CM
    v_ref, _, _ = pushing_branch(x, z, l, mech.stroke)
    # NR stops at |h|/R² ≤ 1e-10, so |δv| ≲ 1e-10·R²/|J_v| ≈ 1e-10 rad for |J_v| ≥ 5e-3 m²
    np.testing.assert_allclose(wrap(v[0] - v_ref), 0.0, atol=1e-8)
    # and the model's own closed form (PlanarEjector.closed_form) holds the same root at every u
    v1, v2, exists = mech.closed_form(mech.stroke, x, z, l)
    assert exists.all()
    nearest = np.minimum(np.abs(wrap(v[0] - v1)), np.abs(wrap(v[0] - v2)))
    np.testing.assert_allclose(nearest, 0.0, atol=1e-8)  # same NR tolerance as above


def test_closed_form_roots_close_the_loop_and_match_the_chord_construction():
    mech = ejector()
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(300):
        u = rng.uniform(0, L)
        x, z, l = rng.uniform([-0.1, 0.0, 0.02], [0.1, 0.2, 0.2])
        v1, v2, exists = mech.closed_form(u, x, z, l)
        ref = intersections(u, x, z, l)
        meet = np.isfinite(ref[0][0])
        assert bool(exists) == meet
        if not meet:
            continue
        checked += 1
        # h is O(l²) ≈ 0.04 m²: 1e-15 m² is round-off on terms of that size
        assert abs(mech.h(u, v1, x, z, l)) < 1e-15 and abs(mech.h(u, v2, x, z, l)) < 1e-15
        got = sorted(wrap([v1, v2]))
        want = sorted(wrap([ref[0][0], ref[1][0]]))
        # 1e-7 rad: the arccos of the closed form loses digits near tangency (|ratio| → 1)
        np.testing.assert_allclose(got, want, atol=1e-7)
    assert checked > 30


def test_jacobians_match_central_differences_of_h():
    mech = ejector()
    rng = np.random.default_rng(3)
    n = 200
    u = rng.uniform(0, L, n)
    v = rng.uniform(-np.pi, np.pi, n)
    x, z, l = rng.uniform([-0.1, 0.0, 0.02], [0.1, 0.2, 0.2], (n, 3)).T
    ju, jv = mech.jacobian_pair(u, v, x, z, l)
    step = 1e-6
    fd_u = (mech.h(u + step, v, x, z, l) - mech.h(u - step, v, x, z, l)) / (2 * step)
    fd_v = (mech.h(u, v + step, x, z, l) - mech.h(u, v - step, x, z, l)) / (2 * step)
    # h is a quadratic in u (exact central difference up to round-off) and trigonometric in v
    # (truncation step²·|h'''|/6 ≈ 1e-14); round-off of h ≈ 1e-17 m² over 2·step ≈ 1e-11
    np.testing.assert_allclose(ju, fd_u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(jv, fd_v, rtol=0, atol=1e-9)
    # eqs. (16)–(17) also agree with the geometric derivatives of the chord construction
    x0, z0, l0 = EJECTOR_G * CM
    for uu in (0.0, 0.1, 0.2):
        for root_v, root_jv, root_ju in intersections(uu, x0, z0, l0):
            ju_m, jv_m = mech.jacobian_pair(uu, root_v, x0, z0, l0)
            assert ju_m == pytest.approx(root_ju, abs=1e-12)  # O(0.1 m) terms, round-off only
            assert jv_m == pytest.approx(root_jv, abs=1e-12)


@pytest.mark.parametrize("design", CLOSING_DESIGNS[:4], ids=lambda d: ",".join(f"{c:g}" for c in d))
def test_coupling_matrix_is_the_slope_of_the_closed_form_arm_angle(design):
    mech = ejector()
    x, z, l = design * CM
    us = np.linspace(0.01, 0.19, 7)
    v, jv, ju = pushing_branch(x, z, l, us)
    bvu = -np.array([np.divide(*mech.jacobian_pair(uu, vv, x, z, l)) for uu, vv in zip(us, v)])  # −J_u/J_v
    step = 1e-6
    vp, _, _ = pushing_branch(x, z, l, us + step)
    vm, _, _ = pushing_branch(x, z, l, us - step)
    fd = wrap(vp - vm) / (2 * step)
    # B_vu is O(1–10 rad/m); central differences carry step²·|v'''| ≲ 1e-9 and 1e-16/step ≈ 1e-10
    np.testing.assert_allclose(bvu, fd, rtol=1e-6, atol=1e-8)


def engine_sample() -> np.ndarray:
    """Designs over the shipped box and around it, with every outcome: feasible, Newton–Raphson
    failing, |J_v| and J_u below ε, the ball stalling (final velocity), l ≤ 0 and a NaN."""
    rng = np.random.default_rng(11)
    extra = [[-7.51, 13.41, 13.65], [-2.84, 11.43, 7.79], [5.0, 5.0, 5.0], [-2.0, 12.0, 2.0],
             [-2.0, 12.0, 0.0], [-2.0, 12.0, -3.0], [np.nan, 12.0, 12.0]]
    return np.vstack([rng.uniform([-10, 0, 2], [10, 20, 20], (400, 3)), CLOSING_DESIGNS, extra])


@pytest.mark.parametrize("conditioning", ["partitioned", "scaled", "global"])
@pytest.mark.parametrize("objective", ["max_torque", "final_velocity"])
def test_the_engine_gives_the_numpy_references_verdicts_reasons_and_values(objective, conditioning):
    designs = engine_sample()
    # ε of the scaled measure (dimensionless) set where some designs of the sample fail it
    settings = AssemblySettings(eps={**EPS, "det_scaled": 0.1}, conditioning=conditioning)
    engine = PlanarEjector(objective, settings)  # kernel: compiled, the default
    reference = PlanarEjector(objective, settings, {"kernel": "numpy"})
    assert engine.reference is None and reference.reference is not None
    a, b = engine.evaluate(designs), reference.evaluate(designs)
    codes = {r.split("@")[0] for r in a.reason}
    # the sample holds every outcome, so that the comparison is not vacuous
    # (global: one equation gives one unit row, whose σ is 1: that test cannot fail here)
    want = {"", "nr_not_converged", "ju_below_eps", "invalid_design", "non_finite_design"}
    want |= set() if conditioning == "global" else {"det_jv_below_eps"}
    assert want | ({"ball_stalls"} if objective == "final_velocity" else set()) <= codes
    np.testing.assert_array_equal(a.feasible, b.feasible)
    np.testing.assert_array_equal(a.reason, b.reason)
    np.testing.assert_array_equal(a.nr_iterations, b.nr_iterations)
    # the same updates (eq. 11 on h/R²), predictor (eq. 8), torque peak and trapezoidal rule in the
    # same order: equal to the last bit on the machine they were written on; 1e-12 leaves room for
    # numpy's vectorised sin/cos against libm's in compiled code, which differ in the last ulp
    np.testing.assert_allclose(a.raw_value, b.raw_value, rtol=1e-12)
    np.testing.assert_allclose(a.value, b.value, rtol=1e-12)
    # |det| of a 1×1 J_v on both; the scaled and global measures by np.linalg (norm, SVD) against
    # the engine's own sums and SVD: a few ulps of numbers of size 1e-3 … 1
    np.testing.assert_allclose(a.conditioning, b.conditioning, rtol=1e-10)
    # the engine's margin: ≥ 0 exactly where the design is feasible (the reference has none)
    closed = np.isfinite(a.margin)
    assert closed.sum() > 100 and np.all(np.isnan(b.margin))
    np.testing.assert_array_equal(a.margin[closed] >= 0, a.feasible[closed])
    assert a.feasible.sum() > 20 and (~a.feasible).sum() > 20  # both outcomes are exercised


def test_the_engines_margin_is_the_least_of_its_tests_in_units_of_their_eps():
    # at a feasible design, recomputed from the oracle's J's: the least over the stroke of
    # (|J_v| − ε_jv)/ε_jv, (J_u − ε_ju)/ε_ju and, for the final velocity, u̇²/2 (the running integral)
    design = EJECTOR_G
    for objective in ("max_torque", "final_velocity"):
        mech = ejector(objective)
        res = mech.evaluate(design[None, :])
        assert res.feasible[0]
        _, jv, ju = pushing_branch(*(design * CM), mech.stroke)
        expected = min(np.min((np.abs(jv) - EPS["jv"]) / EPS["jv"]), np.min((ju - EPS["ju"]) / EPS["ju"]))
        if objective == "final_velocity":
            accel = 1.4 * np.abs(ju / jv) / M - GRAV / 2
            half_v2 = np.cumsum(0.5 * (accel[1:] + accel[:-1]) * np.diff(mech.stroke))
            expected = min(expected, half_v2.min())
        # the roots agree to Newton–Raphson's tolerance (~1e-10 rad): the margins to 1e-7 relative
        assert res.margin[0] == pytest.approx(expected, rel=1e-7)


# -- the objectives ----# -- the objectives ------------------------------------------------------------------------
FORCE = M * (0.4**2 / (2 * L) + GRAV / 2)  # M(a + g/2), a = 0.4²/(2·0.2) = 0.4 m/s²


def independent_max_torque(design_cm, us) -> float:
    """max over us of |J_v/J_u|·M(a + g/2), J's from the chord construction."""
    x, z, l = design_cm * CM
    _, jv, ju = pushing_branch(x, z, l, us)
    return float(np.max(np.abs(jv / ju)) * FORCE)


def test_max_torque_at_the_papers_optimum():
    mech = ejector("max_torque")
    res = mech.evaluate(EJECTOR_TORQUE_OPT[None, :])
    assert res.feasible[0]
    value = res.value[0]
    # on the model's own 101-point stroke grid the only difference is the NR tolerance (~1e-10)
    assert value == pytest.approx(independent_max_torque(EJECTOR_TORQUE_OPT, mech.stroke), rel=1e-8)
    # on a 20001-point grid the true maximum (interior, at u ≈ 0.139 m) is found to ~1e-9; the
    # 2 mm grid of the model misses it by ½|Q''|(h/2)² — measured 3.8e-5 relative, bound 2e-4
    fine = independent_max_torque(EJECTOR_TORQUE_OPT, np.linspace(0, L, 20001))
    assert value == pytest.approx(fine, rel=2e-4)
    # with a 2001-point stroke the model converges onto the fine-grid value (h² → 400× smaller)
    refined = ejector("max_torque", stroke_points=2001).evaluate(EJECTOR_TORQUE_OPT[None, :]).value[0]
    assert refined == pytest.approx(fine, rel=1e-6)
    # Table I gives 0.168 N·m at this design; our model says 0.1747 (+4.0 %). Rounding of the
    # published design cannot explain it (±0.005 cm moves the value by < 0.1 %), so the paper's
    # model differs from eqs. (15)–(20) in some unstated detail; 5 % bounds that gap.
    assert value == pytest.approx(0.168, rel=0.05)


def independent_final_speed(design_cm, torque=1.4) -> float:
    """Integrate M ü = Q_P |dv/du| − M g/2 in time until u = L; return u̇ there.

    dv/du comes from central differences of the closed-form arm angle, so
    neither eq. (16)–(17) nor the model's trapezoidal rule is involved.
    """
    x, z, l = design_cm * CM
    sign = np.sign(max(intersections(0.0, x, z, l), key=lambda r: r[2])[1])

    def angle(u):
        return [r for r in intersections(u, x, z, l) if np.sign(r[1]) == sign][0][0]

    def rhs(t, y):
        du = 1e-7
        dvdu = wrap(angle(y[0] + du) - angle(y[0] - du)) / (2 * du)
        return [y[1], torque * abs(dvdu) / M - GRAV / 2]

    def reach_end(t, y):
        return y[0] - L

    reach_end.terminal = True
    reach_end.direction = 1
    sol = solve_ivp(rhs, (0.0, 2.0), [0.0, 0.0], method="DOP853", events=reach_end, rtol=1e-11, atol=1e-13)
    assert sol.status == 1  # stopped by the event: the ball reached the end of the stroke
    return float(sol.y_events[0][0, 1])


def test_final_velocity_against_a_time_integration():
    speed = independent_final_speed(EJECTOR_VELOCITY_OPT)
    # Table I: 5.03 m/s; the integration gives 5.0326 (0.05 % off, within the paper's 3 digits)
    assert speed == pytest.approx(5.03, abs=0.005)
    shipped = ejector("final_velocity").evaluate(EJECTOR_VELOCITY_OPT[None, :])
    # with the shipped ε_jv = 6e-3 m² the paper's design is just outside: min |J_v| = 5.8e-3 m²
    assert not shipped.feasible[0] and shipped.reason[0].startswith("det_jv_below_eps@")
    assert 5.7e-3 < shipped.conditioning[0] < 6e-3
    # the raw value (the loops close) is the speed all the same; the trapezoidal rule on the
    # 101-point stroke errs by O(h²): measured 9.4e-5 relative, bound 2e-4
    assert shipped.raw_value[0] == pytest.approx(speed, rel=2e-4)
    relaxed = ejector("final_velocity", eps={"jv": 5e-3, "ju": 1e-3}).evaluate(EJECTOR_VELOCITY_OPT[None, :])
    assert relaxed.feasible[0]
    assert relaxed.value[0] == pytest.approx(speed, rel=2e-4)  # same bound as above
    # 2001 points: the O(h²) error drops 400× (measured 2.4e-7); 1e-6 also covers the integrator
    fine = ejector("final_velocity", eps={"jv": 5e-3, "ju": 1e-3}, stroke_points=2001)
    assert fine.evaluate(EJECTOR_VELOCITY_OPT[None, :]).value[0] == pytest.approx(speed, rel=1e-6)


# -- the constraints (22)–(23) -----------------------------------------------------------------
def test_arm_too_short_to_reach_the_ball_does_not_assemble():
    design = np.array([-2.0, 12.0, 2.0])
    x, z, l = design * CM
    # at u = 0 the pivot is |(x, −z)| = 12.2 cm from the ball centre, more than l + R = 9 cm
    assert np.hypot(x, z) > l + R
    for kernel in ("compiled", "numpy"):
        res = ejector(kernel=kernel).evaluate(design[None, :])
        assert not res.feasible[0]
        assert res.reason[0] == "nr_not_converged@u=0.0000m"
        assert np.isnan(res.raw_value[0]) and np.isnan(res.value[0])


def first_index(label: str, stroke: np.ndarray) -> int:
    u = float(label.split("@u=")[1].rstrip("m"))
    return int(np.argmin(np.abs(stroke - u)))


def test_jv_below_eps_is_reported_where_the_conditioning_first_fails():
    design = np.array([5.0, 5.0, 5.0])
    mech = ejector()
    res = mech.evaluate(design[None, :])
    assert res.reason[0].startswith("det_jv_below_eps@u=")
    i = first_index(res.reason[0], mech.stroke)
    _, jv, ju = pushing_branch(*(design * CM), mech.stroke[: i + 1])
    # with the oracle's J's: both tests pass at every earlier stroke point, |J_v| fails at this one
    assert np.all(np.abs(jv[:i]) >= EPS["jv"]) and np.all(ju[:i] >= EPS["ju"])
    assert abs(jv[i]) < EPS["jv"]
    # a looser ε moves the failure further along (or away): the test really reads ε_jv
    looser = ejector(eps={"jv": 1e-4, "ju": 1e-3}).evaluate(design[None, :])
    assert looser.feasible[0] or first_index(looser.reason[0], mech.stroke) > i


def test_ju_below_eps_when_the_arm_would_pull():
    design = np.array([-2.84, 11.43, 7.79])
    mech = ejector()
    res = mech.evaluate(design[None, :])
    assert res.reason[0] == "ju_below_eps@u=0.0000m"
    x, z, l = design * CM
    roots = intersections(0.0, x, z, l)
    # even the better of the two branches has J_u below 1e-3 m at the start, and it is well conditioned
    best = max(roots, key=lambda r: r[2])
    assert best[2] < EPS["ju"] and abs(best[1]) >= EPS["jv"]
    assert np.isfinite(res.raw_value[0])  # the loops do close: only eq. (23) fails


def test_ball_stalls_when_the_torque_cannot_lift_it():
    design = np.array([-7.51, 13.41, 13.65])
    mech = ejector("final_velocity")
    res = mech.evaluate(design[None, :])
    assert res.reason[0] == "ball_stalls@u=0.0020m"
    x, z, l = design * CM
    _, jv, ju = pushing_branch(x, z, l, mech.stroke[:2])
    accel = 1.4 * np.abs(ju / jv) / M - GRAV / 2
    # u̇² after the first step is (a0 + a1)·Δu (trapezoid): not positive, so the ball does not go
    assert accel[0] + accel[1] <= 0
    assert ejector("max_torque").evaluate(design[None, :]).feasible[0]  # the loop itself is fine


def test_non_physical_arm_length_is_invalid():
    res = ejector().evaluate(np.array([[-2.0, 12.0, 0.0], [-2.0, 12.0, -3.0], [np.nan, 12.0, 12.0]]))
    assert not res.feasible.any()
    # l ≤ 0 is the ejector's own design constraint; a NaN coordinate is caught by the protocol first
    assert list(res.reason) == ["invalid_design@l<=0", "invalid_design@l<=0", "non_finite_design"]


@pytest.mark.parametrize("kernel", ["compiled", "numpy"])
def test_iteration_cap_along_the_stroke(kernel):
    # iter < iter_M: with the cap at the largest per-point count the solve fails, one more passes
    design = EJECTOR_G[None, :]
    _, _, _, converged, iterations = ejector(kernel=kernel).solve_stroke(design * CM)
    assert converged.all()
    worst = int(iterations.max())
    assert worst >= 1
    tight = PlanarEjector("max_torque", AssemblySettings(iter_max=worst, eps=EPS), {"kernel": kernel})
    enough = PlanarEjector("max_torque", AssemblySettings(iter_max=worst + 1, eps=EPS), {"kernel": kernel})
    r_tight = tight.evaluate(design)
    assert r_tight.reason[0].startswith("nr_not_converged@")
    first = int(np.argmax(iterations[0] == worst))
    assert r_tight.reason[0] == f"nr_not_converged@{tight.labels[first]}"
    assert enough.evaluate(design).feasible[0]


def test_options_are_checked():
    with pytest.raises(ValueError, match="unknown option"):
        ejector(stroke_point=10)
    with pytest.raises(ValueError, match="slope_deg"):
        ejector(slope_deg=45.0)
    with pytest.raises(ValueError, match="kernel"):
        ejector(kernel="fortran")
