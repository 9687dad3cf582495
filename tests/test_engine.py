"""The compiled continuation engine (penalopt.engine) against the numpy protocol and closed forms.

The mechanism is examples/slider_stroke: an offset slider-crank (crank r, rod l, offset e)
through a full turn of 72 crank angles, v = (φ, s), written once on the numpy protocol
(SliderStroke, boolean check) and once as compiled scalar functions (SliderStrokeEngine,
margin check).
"""

from __future__ import annotations

import math
import multiprocessing
from pathlib import Path

import numpy as np
import pytest

from penalopt.engine import EngineMechanism, grid_points, grid_tree, jit, sequence_tree, tree_order
from penalopt.engine.linalg import cos_sin
from penalopt.mechanisms.loop import MechanismContractError
from penalopt.mechanisms import MECHANISMS, AssemblySettings

REPO = Path(__file__).resolve().parent.parent
FILE = REPO / "examples" / "slider_stroke" / "slider_stroke.py"
Numpy = MECHANISMS.resolve("SliderStroke", file=FILE)
Engine = MECHANISMS.resolve("SliderStrokeEngine", file=FILE)
MU_MIN = 40.0


def pair(options=None, **settings):
    s = AssemblySettings(**settings)
    return Numpy("stroke", s, options), Engine("stroke", s, options)


def random_designs(n: int, seed: int) -> np.ndarray:
    """Designs on both sides of the assembly border l = r + |e| and of the transmission border
    (r + |e|)/l = cos μ_min: l from 0.7 to 3 times r + |e|."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(10, 60, n)
    e = rng.uniform(-40, 40, n)
    l = (r + np.abs(e)) * rng.uniform(0.7, 3.0, n)
    return np.column_stack([r, l, e])


# -- trees ------------------------------------------------------------------------------------
def test_sequence_tree_and_its_order():
    parent = sequence_tree(5)
    assert parent.tolist() == [-1, 0, 1, 2, 3]
    assert tree_order(parent).tolist() == [0, 1, 2, 3, 4]


def test_grid_tree_is_the_hunt_workspace_tree():
    # an independent implementation: the Hunt platform's workspace (5³ positions × 3² angles,
    # home at the centre) builds its parents from its own centred coordinates
    from penalopt.mechanisms.hunt import make_workspace

    ws = make_workspace(60.0, 5, [-15.0, 0.0, 15.0])
    parent = grid_tree((5, 5, 5, 3, 3), (2, 2, 2, 1, 1))
    home = np.ravel_multi_index((2, 2, 2, 1, 1), (5, 5, 5, 3, 3))
    expected = ws.parent.copy()
    assert expected[home] == home  # the workspace marks its root as its own parent, the engine as −1
    expected[home] = -1
    assert np.array_equal(parent, expected)
    assert np.array_equal(tree_order(parent), ws.order)  # breadth-first from home = ring by ring


@pytest.mark.parametrize("sizes, home", [((4, 3), (0, 2)), ((6,), (5,)), ((3, 4, 2), (1, 3, 0))])
def test_grid_tree_is_rooted_at_home_and_covers_the_grid(sizes, home):
    parent = grid_tree(sizes, home)
    k = int(np.prod(sizes))
    assert parent.shape == (k,)
    order = tree_order(parent)  # raises unless one tree over all K configurations
    assert sorted(order.tolist()) == list(range(k))
    root = np.ravel_multi_index(home, sizes)
    assert order[0] == root and parent[root] == -1
    pos = np.empty(k, dtype=int)
    pos[order] = np.arange(k)
    idx = np.array(np.unravel_index(np.arange(k), sizes)).T
    ring = np.max(np.abs(idx - np.asarray(home)), axis=1)
    for i in range(k):
        if i == root:
            continue
        a = parent[i]
        assert pos[a] < pos[i]  # the parent is solved first
        assert np.max(np.abs(idx[i] - idx[a])) == 1  # a neighbour on the grid …
        assert ring[a] == ring[i] - 1  # … one ring nearer home
    assert np.array_equal(ring[order], np.sort(ring))  # breadth-first
    pts = grid_points([np.arange(s) * 2.0 for s in sizes])
    assert np.array_equal(pts, idx * 2.0)  # grid_points numbers the configurations the same way


@pytest.mark.parametrize("parent", [[-1, 2, 1], [-1, -1, 0], [0, 1, 1], [-1, 5]])
def test_a_parent_array_that_is_not_one_tree_is_refused(parent):
    with pytest.raises(ValueError):
        tree_order(np.array(parent))


# -- the engine against the numpy protocol ----------------------------------------------------
@pytest.mark.parametrize("settings", [{"conditioning": "partitioned"}, {"conditioning": "scaled"},
                                      {"conditioning": "global"}, {"iter_max": 3}])
def test_engine_gives_the_numpy_protocols_feasibility_reasons_and_values(settings):
    # iter_max 3: some crank angles need 3 updates, which iter < iter_M refuses, on both paths
    a, b = pair(**settings)
    x = random_designs(300, seed=1)
    x[:3] = [[np.nan, 100.0, 0.0], [20.0, 8.0, 10.0], [30.0, 150.0, 10.0]]  # non-finite, l < e: no closure at θ = 0, feasible
    ra, rb = a.evaluate(x), b.evaluate(x)
    codes = {r.split("@")[0] for r in ra.reason}
    # the sample holds every outcome, so that the comparison is not vacuous
    assert {"", "non_finite_design", "nr_not_converged"} <= codes
    assert "transmission_below_min" in codes
    assert np.array_equal(ra.feasible, rb.feasible)
    assert np.array_equal(ra.reason, rb.reason)
    assert np.array_equal(ra.nr_iterations, rb.nr_iterations)
    assert np.array_equal(np.isnan(ra.raw_value), np.isnan(rb.raw_value))
    # the same Newton–Raphson to tol 1e-10 mm on h: positions (mm) agree to ~1e-10, the stroke to 1e-8
    np.testing.assert_allclose(rb.raw_value, ra.raw_value, rtol=0, atol=1e-8)
    np.testing.assert_allclose(rb.value, ra.value, rtol=0, atol=1e-8)
    # determinants by our elimination vs LAPACK's LU, an SVD by LAPACK on both: a few ulps of ~1e2
    np.testing.assert_allclose(rb.conditioning, ra.conditioning, rtol=1e-9, atol=1e-12)


def test_engine_newton_raphson_and_predictor_follow_the_numpy_path():
    a, b = pair()
    x = random_designs(200, seed=2)
    closure = a.solve(x)
    r = b.run(x)
    assert np.array_equal(r["iterations_at"], closure.iterations)  # the same updates at every angle
    assert np.array_equal(np.isnan(r["v"]), np.isnan(closure.v))  # NaN where not followed, on both
    ok = closure.converged
    assert ok.any() and np.isnan(closure.v).any()
    # converged to max |h| ≤ 1e-10 mm from the same starting points: the roots agree to ~1e-10 (φ in
    # rad, s in mm). Where Newton–Raphson failed, its last iterates diverge and are not compared.
    np.testing.assert_allclose(r["v"][ok], closure.v[ok], rtol=0, atol=1e-9)


class NumericalJacobians(Engine):
    jac_v = jac_u = None  # the engine differentiates the residual in compiled code


class NumpyNumerical(Numpy):
    jacobian_v = jacobian_u = None


def test_numerical_jacobians_in_compiled_code_match_the_numpy_ones():
    s = AssemblySettings()
    a, b, exact = NumpyNumerical("stroke", s), NumericalJacobians("stroke", s), Engine("stroke", s)
    assert b.numerical_jacobians == ["jac_v", "jac_u"]
    x = random_designs(150, seed=3)
    ra, rb, re = a.evaluate(x), b.evaluate(x), exact.evaluate(x)
    assert np.array_equal(ra.reason, rb.reason) and np.array_equal(re.reason, rb.reason)
    # central differences, step 6e-6: truncation ~1e-11 relative; the roots are the same to NR's tolerance
    np.testing.assert_allclose(rb.raw_value, re.raw_value, rtol=0, atol=1e-8)
    np.testing.assert_allclose(rb.conditioning, ra.conditioning, rtol=1e-8)


# -- closed forms -----------------------------------------------------------------------------
def closed_form_positions(x: np.ndarray, angles: int) -> np.ndarray:
    """s(θ) = r cos θ + sqrt(l² − (e − r sin θ)²) at the sampled crank angles, (n, angles)."""
    r, l, e = (x[:, i : i + 1] for i in range(3))
    th = np.radians(np.arange(angles) * 360.0 / angles)
    return r * np.cos(th) + np.sqrt(l**2 - (e - r * np.sin(th)) ** 2)


def test_stroke_and_margin_match_the_closed_form():
    a, b = pair()
    x = random_designs(300, seed=4)
    res = b.evaluate(x)
    sin_max = (x[:, 0] + np.abs(x[:, 2])) / x[:, 1]  # max |sin φ| over the turn, met at θ = ∓90°, sampled
    assembles = sin_max < 1.0  # l > r + |e|
    assert np.array_equal(np.isfinite(res.raw_value), assembles)
    s = closed_form_positions(x[assembles], 72)
    np.testing.assert_allclose(res.raw_value[assembles], s.max(1) - s.min(1), rtol=0, atol=1e-8)
    # the margin: the least of l·(cos μ_min − |sin φ|) (the check, in mm) and l·|cos φ| − ε (the
    # conditioning, in mm with ε = 1 mm); l·|cos φ| − ε exceeds the check's by ≥ 0.23·l − 1 > 0 here
    l = x[assembles, 1]
    expected = l * (np.cos(np.radians(MU_MIN)) - sin_max[assembles])
    # φ to ~1e-12 rad from Newton–Raphson's tolerance; l ≤ 300 mm: 1e-8 mm is generous
    np.testing.assert_allclose(res.margin[assembles], expected, rtol=0, atol=1e-8)
    assert np.array_equal(res.feasible, assembles & (np.degrees(np.arccos(np.minimum(sin_max, 1))) >= MU_MIN))
    assert np.array_equal(res.margin[assembles] >= 0, res.feasible[assembles])


def test_stroke_against_the_continuous_closed_form():
    # 3600 angles: each extreme is missed by at most ½·|s''|·(Δθ/2)² with |s''| ≲ 4r here and
    # Δθ/2 = 8.7e-4 rad: < 1e-4 mm for r ≤ 60 mm; the tolerance is 1e-3 mm
    _, b = pair(options={"angles": 3600})
    x = np.array([[30.0, 150.0, 10.0], [50.0, 200.0, -30.0], [20.0, 90.0, 35.0], [60.0, 240.0, 0.0]])
    res = b.evaluate(x)
    r, l, e = x.T
    stroke = np.sqrt((l + r) ** 2 - e**2) - np.sqrt((l - r) ** 2 - e**2)
    assert res.feasible.all()
    np.testing.assert_allclose(res.value, stroke, rtol=0, atol=1e-3)
    assert np.all(res.value <= stroke + 1e-9)  # sampled extremes never exceed the true ones


class FromHalfTurn(Engine):
    """The same mechanism followed from θ = 180° both ways round (a tree, not a sequence)."""

    def tree(self):
        k = self.u.shape[0]
        return grid_tree((k,), (k // 2,))


def test_a_tree_gives_the_same_closure_and_the_first_failure_in_tree_order():
    s = AssemblySettings()
    seq, tree = Engine("stroke", s), FromHalfTurn("stroke", s)
    assert tree.order[:5].tolist() == [36, 35, 37, 34, 38]  # breadth-first from home, both ways round
    x = random_designs(300, seed=8)
    x = x[x[:, 1] > x[:, 0] + np.abs(x[:, 2])]  # designs that assemble: the same branch from either root
    ra, rb = seq.evaluate(x), tree.evaluate(x)
    assert np.array_equal(ra.feasible, rb.feasible) and 0 < ra.feasible.sum() < len(x)
    # the same loop closed from another root: roots agree to Newton–Raphson's tolerance
    np.testing.assert_allclose(rb.raw_value, ra.raw_value, rtol=0, atol=1e-8)
    np.testing.assert_allclose(rb.margin, ra.margin, rtol=0, atol=1e-8)
    # where the transmission check fails, the reason names the first failing crank angle in the
    # tree's order, from the closed form sin φ = (e − r sin θ)/l
    th = np.radians(tree.u[:, 0])
    fails = np.abs(x[:, 2:3] - x[:, :1] * np.sin(th)) / x[:, 1:2] > np.cos(np.radians(MU_MIN))  # (n, K)
    for i in np.flatnonzero(~rb.feasible):
        first = tree.order[np.argmax(fails[i, tree.order])]
        assert rb.reason[i] == f"transmission_below_min@{tree.labels[first]}"
        assert rb.fail_index[i] == first


class Integrals(Engine):
    """The slider-crank with the integral reducer and a path check: ∫ (s − l + r) dθ over the turn
    (trapezoidal rule, θ in degrees) is the value, and its running integral from the root must stay
    ≥ 0 (s − l + r = r (1 + cos θ) − l (1 − cos φ): negative where the rod leans far)."""

    reducers = ("integral",)
    path_checks = (("area_below_zero", 0),)

    @staticmethod
    def quantities(p, u, v, jv, ju, c, out):
        out[0] = v[1] - p[1] + p[0]

    @staticmethod
    def values(p, r, c, out):
        out[0] = r[0]


class IntegralsFromHalfTurn(Integrals):
    def tree(self):
        k = self.u.shape[0]
        return grid_tree((k,), (k // 2,))


def test_the_integral_reducer_and_the_path_check_follow_the_closed_form():
    s = AssemblySettings()
    seq, tree = Integrals("stroke", s), IntegralsFromHalfTurn("stroke", s)
    x = random_designs(300, seed=9)
    x = x[x[:, 1] > x[:, 0] + np.abs(x[:, 2])]  # designs that assemble over the whole turn
    th = seq.u[:, 0]
    q = closed_form_positions(x, 72) - x[:, 1:2] + x[:, :1]  # s − l + r at each crank angle
    pieces = 0.5 * (q[:, 1:] + q[:, :-1]) * np.diff(th)  # the trapezoidal rule, Δθ = 5°
    running = np.concatenate([np.zeros((len(x), 1)), np.cumsum(pieces, axis=1)], axis=1)
    fails_t = np.abs(x[:, 2:3] - x[:, :1] * np.sin(np.radians(th))) / x[:, 1:2] > np.cos(np.radians(MU_MIN))
    fails_p = running < 0
    fails_p[:, 0] = False  # the root is not tested
    both = fails_t | fails_p
    res = seq.evaluate(x)
    assert {"area_below_zero", "transmission_below_min", ""} <= {r.split("@")[0] for r in res.reason}
    # positions from Newton–Raphson to ~1e-10 mm, 72 pieces of 5°: the integral to 1e-7 mm·deg
    np.testing.assert_allclose(res.raw_value, running[:, -1], rtol=0, atol=1e-7)
    for i in range(len(x)):
        if not both[i].any():
            assert res.feasible[i]
            continue
        j = int(np.argmax(both[i]))  # the first failing angle; the transmission check comes first there
        code = "transmission_below_min" if fails_t[i, j] else "area_below_zero"
        assert res.reason[i] == f"{code}@{seq.labels[j]}"
    # the margin includes the running integral: ≥ 0 exactly where feasible
    closed = np.isfinite(res.margin)
    np.testing.assert_array_equal(res.margin[closed] >= 0, res.feasible[closed])
    # from θ = 180° both ways round, the edges are the same intervals (|Δθ| = 5°): the same integral
    np.testing.assert_allclose(tree.evaluate(x).raw_value, res.raw_value, rtol=0, atol=1e-7)


class NotAnIntegral(Engine):
    path_checks = (("x", 0),)  # the stroke's quantities are a max and a min, not integrals


def test_a_path_check_on_a_quantity_that_is_not_an_integral_is_refused():
    from penalopt.mechanisms import MechanismContractError

    with pytest.raises(MechanismContractError, match="not integrals"):
        NotAnIntegral("stroke", AssemblySettings())


# -- the penalised objective on the engine ----------------------------------------------------
def test_the_penalised_objective_is_the_same_on_both_and_the_margin_saves_model_calls():
    from penalopt.config import load_study
    from penalopt.study import build_study

    folder = REPO / "examples" / "slider_stroke"
    sa = build_study(load_study(folder / "study.yaml"), file=str(folder / "study.yaml"))
    sb = build_study(load_study(folder / "study-engine.yaml"), file=str(folder / "study-engine.yaml"))
    x = sa.lower + (sa.upper - sa.lower) * np.random.default_rng(5).uniform(size=(60, 3))
    ea, eb = sa.objective(x), sb.objective(x)
    bad = ~ea.feasible
    assert bad.sum() > 10 and np.array_equal(ea.feasible, eb.feasible)
    assert np.array_equal(ea.reason, eb.reason)
    # both border points are within bisection_tol = 1e-6 (in bound ranges) of the border, and the
    # value moves with slope 100 per unit: values agree to ~1e-4 plus f's change over 1e-6 of a range
    np.testing.assert_allclose(eb.value, ea.value, rtol=0, atol=1e-3)
    assert eb.model_calls[bad].mean() < 0.5 * ea.model_calls[bad].mean()  # regula falsi on the margin


# -- compiled code rules ----------------------------------------------------------------------
def test_fastmath_is_refused():
    with pytest.raises(ValueError, match="fastmath"):
        jit(lambda x: x, fastmath=True)


class NaNResidual(Engine):
    """A residual that returns NaN instead of raising where the rod cannot reach the slide."""

    @staticmethod
    def residual(p, u, v, c, out):
        th = u[0] * math.pi / 180.0
        out[0] = p[0] * math.cos(th) + p[1] * math.cos(v[0]) - v[1]
        out[1] = p[0] * math.sin(th) + p[1] * math.sin(v[0]) - p[2] + math.sqrt(p[1] - 100.0) * 0.0


def test_a_nan_in_compiled_code_is_a_loop_that_does_not_close():
    m = NaNResidual("stroke", AssemblySettings())
    res = m.evaluate(np.array([[30.0, 150.0, 10.0], [30.0, 90.0, 10.0]]))  # l < 100: sqrt of a negative
    assert res.feasible.tolist() == [True, False]
    assert res.reason[1] == "nr_not_converged@theta=0deg"
    assert np.isnan(res.margin[1])


class MissingValues(EngineMechanism):
    name = "incomplete"
    parameters = Engine.parameters
    objectives = Engine.objectives
    n_dependent = 2
    residual = Engine.residual
    initial_guess = Engine.initial_guess

    def inputs(self):
        return np.zeros(3)


def test_a_mechanism_without_its_required_functions_is_refused():
    from penalopt.mechanisms import MechanismContractError

    with pytest.raises(MechanismContractError, match="quantities, values"):
        MissingValues("stroke", AssemblySettings())


def test_a_copy_of_the_plug_in_file_runs_in_a_new_process(request, tmp_path_factory):
    # a copy is another module; numba's cached kernel of the original imports the original's module
    # when it is loaded, so the copy must get its own kernel (a fixed folder: compiled once, then cached)
    import shutil
    import subprocess
    import sys

    cache = getattr(request.config, "cache", None)  # None under -p no:cacheprovider: compile afresh then
    folder = cache.mkdir("engine-plugin-copy") if cache is not None else tmp_path_factory.mktemp("engine-plugin-copy")
    shutil.copy(FILE, folder / FILE.name)
    here = Engine("stroke", AssemblySettings()).evaluate(np.array([[30.0, 150.0, 10.0]]))  # the original's kernel
    code = ("import sys, numpy as np; from penalopt.mechanisms import MECHANISMS, AssemblySettings; "
            "m = MECHANISMS.resolve('SliderStrokeEngine', file=sys.argv[1])('stroke', AssemblySettings()); "
            "print(repr(float(m.evaluate(np.array([[30.0, 150.0, 10.0]])).value[0])))")
    done = subprocess.run([sys.executable, "-c", code, str(folder / FILE.name)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert float(done.stdout.strip().splitlines()[-1]) == here.value[0]  # the same code on the same machine


def _worker_evaluate(x):
    m = Engine("stroke", AssemblySettings())
    res = m.evaluate(x)
    k = m.kernel()
    stats = k.run_parallel.stats
    return res.raw_value, res.reason, sum(stats.cache_hits.values()), sum(stats.cache_misses.values())


def test_a_spawned_worker_loads_the_kernel_from_the_cache_and_agrees():
    x = random_designs(40, seed=6)
    here = Engine("stroke", AssemblySettings()).evaluate(x)  # compiles (or loads) the kernel in this process
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(1) as pool:
        raw, reason, hits, misses = pool.apply(_worker_evaluate, (x,))
    assert (hits, misses) == (1, 0)
    assert np.array_equal(reason, here.reason)
    assert np.array_equal(raw, here.raw_value, equal_nan=True)  # same machine, same code: bit for bit


def test_penalopt_mechanisms_says_how_each_mechanism_runs():
    # declared on each class (Mechanism.runs, Mechanism.protocol), read by `penalopt mechanisms`
    from penalopt.mechanisms import describe

    seen = {name: (describe(MECHANISMS.resolve(name))["runs"], describe(MECHANISMS.resolve(name))["protocol"])
            for name in ("ejector", "hunt", "planar")}
    # the three shipped mechanisms run compiled by default (kernel: compiled): the ejector and the
    # planar linkages on the engine, the Hunt platform on its own kernel
    assert seen == {"ejector": ("compiled", "engine"), "hunt": ("compiled", "custom"), "planar": ("compiled", "engine")}
    assert (describe(Engine)["runs"], describe(Engine)["protocol"]) == ("compiled", "engine")
    assert (describe(Numpy)["runs"], describe(Numpy)["protocol"]) == ("numpy", "loop")


def test_configuration_data_reaches_the_functions_and_not_the_engines_arithmetic():
    """configuration_data's columns are appended to u for the compiled functions; the predictor,
    the integrals and the labels read only the k input coordinates, so numbers there change
    nothing (the slider example reads only u[0])."""

    class WithData(Engine):
        def configuration_data(self):
            return np.random.default_rng(0).normal(size=(self.u.shape[0], 3)) * 1e3

    s = AssemblySettings()
    plain, extra = Engine("stroke", s), WithData("stroke", s)
    assert extra.u_kernel.shape == (plain.u.shape[0], plain.u.shape[1] + 3)
    x = random_designs(60, seed=4)
    a, b = plain.run(x), extra.run(x)
    for key in ("feasible", "code", "where", "iterations", "iterations_at"):
        assert np.array_equal(a[key], b[key]), key
    for key in ("conditioning", "margin", "raw", "v"):
        assert np.array_equal(a[key], b[key], equal_nan=True), key


# -- numbers carried beside v: a mechanism's own step and begin --------------------------------
class Carried(Engine):
    """The slider example carrying numbers of its own beside v = (φ, s): (cos φ, sin φ) at v[2:4],
    turned by its step (the Hunt platform's legs do the same), and (cos θ, sin θ) of the crank
    angle at v[4:6], written by begin once per configuration."""
    carried_size = 4

    @staticmethod
    def initial_guess(p, u, c, out):
        ph = math.asin(min(1.0, max(-1.0, p[2] / p[1])))
        out[0], out[1], out[2], out[3] = ph, p[0] + p[1] * math.cos(ph), math.cos(ph), math.sin(ph)

    @staticmethod
    def step(p, u, v, dv, c):
        v[0] -= dv[0]
        v[1] -= dv[1]
        cs, ss = cos_sin(dv[0])
        cph, sph = v[2], v[3]
        v[2], v[3] = cph * cs + sph * ss, sph * cs - cph * ss

    @staticmethod
    def begin(p, u, v, c):
        th = u[0] * (math.pi / 180.0)
        v[4], v[5] = math.cos(th), math.sin(th)

    @staticmethod
    def residual(p, u, v, c, out):
        out[0] = p[0] * v[4] + p[1] * v[2] - v[1]
        out[1] = p[0] * v[5] + p[1] * v[3] - p[2]

    @staticmethod
    def jac_v(p, u, v, c, out):
        out[0, 0], out[0, 1] = -p[1] * v[3], -1.0
        out[1, 0], out[1, 1] = p[1] * v[2], 0.0

    @staticmethod
    def checks(p, u, v, jv, ju, c, out):
        out[0] = p[1] * (c[0] - abs(v[3]))


def test_numbers_carried_beside_v_follow_the_predictor_and_every_newton_step():
    """With cos and sin carried instead of computed, the engine takes the same path: the same
    verdicts, reasons and updates at every angle, and the same roots. The carried (cos φ, sin φ)
    are turned by the predictor's step too (the slider has one), and (cos θ, sin θ) come from
    begin at each configuration: without either, the residual reads another angle's numbers."""
    s = AssemblySettings()
    plain, carried = Engine("stroke", s), Carried("stroke", s)
    x = random_designs(300, seed=5)
    a, b = plain.run(x), carried.run(x)
    assert a["feasible"].any() and not a["feasible"].all()
    for key in ("feasible", "code", "where", "iterations_at"):
        assert np.array_equal(a[key], b[key]), key
    assert np.array_equal(np.isnan(a["v"]), np.isnan(b["v"]))
    # Where the design is feasible, the carried version's v is a root of the slider's residual computed
    # here in numpy with libm's cos and sin: within the Newton–Raphson tolerance (1e-10 mm) plus
    # the few ulps by which the carried cos and sin drift from libm's over a turn. (The roots
    # themselves may differ by more near the rod's turning points, where J_v is nearly singular
    # and |h| ≤ 1e-10 leaves φ free by ~1e-7: there the two paths round differently.)
    ok = a["feasible"]  # every configuration converged (a failed check may hide a later failure to close)
    assert ok.sum() > 50
    th = np.radians(carried.u[:, 0])[None, :]
    phi, pos = b["v"][ok][..., 0], b["v"][ok][..., 1]
    r, l, e = (x[ok][:, j:j + 1] for j in range(3))
    h = np.stack([r * np.cos(th) + l * np.cos(phi) - pos, r * np.sin(th) + l * np.sin(phi) - e])
    assert np.abs(h).max() <= 1e-9
    # the stroke, max s − min s, is read where the rod is far from its turning points
    np.testing.assert_allclose(b["raw"][ok], a["raw"][ok], rtol=1e-9, atol=0)


@pytest.mark.parametrize("attrs, says", [
    ({"carried_size": 2}, "to write them"),
    ({"carried_size": 2, "step": staticmethod(Carried.step), "jac_v": None}, "central differences"),
    ({"step": staticmethod(Carried.step)}, "need carried_size"),
])
def test_carried_numbers_without_their_writer_or_their_jacobian_are_refused(attrs, says):
    bad = type("Bad", (Engine,), attrs)
    with pytest.raises(MechanismContractError, match=says):
        bad("stroke", AssemblySettings())


def test_a_declared_diagonal_jacobian_gives_the_bits_of_the_one_found_diagonal():
    """diagonal_jv skips looking at J_v's other entries; the division is the same, so a robot
    whose J_v is diagonal (3-RPR: J_v = −I) gives the same outputs to the bit either way."""
    rpr3 = MECHANISMS.resolve("rpr3")
    found = rpr3("gdi", AssemblySettings())
    declared = rpr3("gdi", AssemblySettings())
    declared.diagonal_jv = True
    assert declared.kernel_settings(True)[-4] == 1.0 and found.kernel_settings(True)[-4] == 0.0
    x = np.array([[200.0, 80.0, 10.0], [200.0, 80.0, 60.0], [150.0, 150.0, 0.0], [300.0, 30.0, 40.0]])
    a, b = found.run(x), declared.run(x)
    assert a["feasible"].any()
    for key in a:
        assert np.array_equal(a[key], b[key], equal_nan=True), key
