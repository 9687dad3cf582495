"""The options of the peer optimisers (cma, de, lbfgsb, bfgs) reach their library and have their effect.

As in test_option_wiring.py, every test goes through the optimiser (a Problem with a plain numpy
cost, or the study file with ``--set``-style overrides) and reads what the objective was handed:
the batches, in design coordinates. The expected values come from each option's documented
meaning and from pycma's / scipy's documented conventions, not from a previous run. Sampling
tolerances are quantiles of the statistic's own distribution (χ², binomial), given beside each.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from penalopt.config import load_study
from penalopt.optimizers import OPTIMIZERS
from penalopt.optimizers.base import Problem, Termination
from penalopt.optimizers.cmaes import CMA
from penalopt.study import build_study
from test_option_wiring import Recorder

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
# unequal ranges: an option read in design units instead of unit coordinates shows
LOWER, UPPER = np.array([0.0, -5.0, 10.0]), np.array([1.0, 5.0, 30.0])
CENTRE = (LOWER + UPPER) / 2


def unit(x, lower=LOWER, upper=UPPER):
    return (np.asarray(x) - lower) / (upper - lower)


def design(z, lower=LOWER, upper=UPPER):
    return lower + np.asarray(z) * (upper - lower)


def bowl(c, lower=LOWER, upper=UPPER):
    """Sum of squares about the unit point c: its minimum is c (inside the box or not)."""
    return lambda x: np.sum((unit(x, lower, upper) - c) ** 2, axis=1)


def run(name, cost, termination, x0=CENTRE, lower=LOWER, upper=UPPER, seed=4, **options):
    cls = OPTIMIZERS[name]
    rec = Recorder(cost)
    p = Problem(rec, lower, upper, x0, termination)
    out = cls(cls.Options(**options)).run(p, np.random.default_rng(seed))
    return p, out, rec


def inside(rec, lower=LOWER, upper=UPPER):
    d = rec.designs
    return bool(np.all(d >= lower) and np.all(d <= upper))


def chi_band(n, p=1e-6):
    """Two-sided band of sqrt(χ²_n / n): the ratio of an rms over n squares of N(0, s²) to s."""
    return math.sqrt(stats.chi2.ppf(p, n) / n), math.sqrt(stats.chi2.ppf(1 - p, n) / n)


# -- cma -----------------------------------------------------------------------------------
# the constrained optimum of this cost is the corner (0, 1, 0.4) in unit coordinates: it falls
# without end along −z0 and +z1
def tilted(lower=LOWER, upper=UPPER):
    def f(x):
        z = unit(x, lower, upper)
        return z[:, 0] - z[:, 1] + (z[:, 2] - 0.4) ** 2
    return f


@pytest.mark.parametrize("shift", [0.0, 0.37])
def test_cma_transform_keeps_every_sample_in_the_box_and_reaches_its_corner(shift):
    lower, upper = LOWER + shift * (UPPER - LOWER), UPPER + shift * (UPPER - LOWER)
    p, _, rec = run("cma", tilted(lower, upper), Termination(max_evaluations=3000), x0=(lower + upper) / 2,
                    lower=lower, upper=upper, sigma0=0.2, bounds="transform")
    assert inside(rec, lower, upper)
    # the box pycma maps into is the study's: the best design reaches its corner (the transform is
    # exact at the bound; 1e-3 of a range is far looser than 3000 evaluations leave, far tighter
    # than a box shifted or shrunk by a percent)
    np.testing.assert_allclose(unit(p.best_x, lower, upper), [0.0, 1.0, 0.4], atol=1e-3)


def test_cma_bounds_none_lets_samples_leave_the_box():
    # the penalised objective handles the box: pycma hands the samples unchanged, and on a cost
    # falling without end outside the box they leave it
    p, _, rec = run("cma", tilted(), Termination(max_evaluations=600), sigma0=0.2, bounds="none")
    z = unit(rec.designs)
    assert z[:, 0].min() < -0.5 and z[:, 1].max() > 1.5
    assert unit(p.best_x)[0] < -0.5


@pytest.mark.parametrize("bounds", ["none", "transform"])
def test_cma_sigma0_is_the_first_generation_spread(bounds):
    """pycma's first generation is x0 + σ0·N(0, I) in unit coordinates (C = I at the start)."""
    lam = 400
    rms = {}
    for sigma0 in (0.02, 0.05):
        _, _, rec = run("cma", bowl(0.3), Termination(max_generations=1), sigma0=sigma0, popsize=lam, bounds=bounds)
        d = unit(rec.batches[0]) - 0.5  # x0 is the centre: 9 σ0 or more from the bounds, where the
        assert d.shape == (lam, 3)      # transform is the identity (pycma's 5 % margins)
        lo, hi = chi_band(lam)  # per coordinate: rms of 400 N(0, σ0²) about the known mean
        for j in range(3):
            assert lo < np.sqrt(np.mean(d[:, j] ** 2)) / sigma0 < hi, (sigma0, j)
        np.testing.assert_array_less(np.abs(d.mean(axis=0)), 5 * sigma0 / np.sqrt(lam))  # centred on x0: 5 s.e.
        rms[sigma0] = np.sqrt(np.mean(d**2))
    lo, hi = chi_band(3 * lam)
    assert lo / hi < (rms[0.05] / rms[0.02]) / 2.5 < hi / lo


@pytest.mark.parametrize("dim, popsize, expected", [
    (3, None, 7),    # pycma's default 4 + ⌊3 ln n⌋: 3 ln 3 = 3.30
    (20, None, 12),  # 3 ln 20 = 8.99: floor, not round
    (3, 5, 5),
    (3, 13, 13),
])
def test_cma_popsize_is_every_batch(dim, popsize, expected):
    lower, upper = np.zeros(dim), np.ones(dim)
    _, _, rec = run("cma", lambda x: np.sum((x - 0.3) ** 2, axis=1), Termination(max_generations=5),
                    x0=np.full(dim, 0.5), lower=lower, upper=upper, popsize=popsize)
    assert [len(b) for b in rec.batches] == [expected] * 5


def _runs_by_size(rec):
    """Group consecutive batches of one size: one group per CMA-ES run when sizes grow (IPOP)."""
    groups = []
    for b in rec.batches:
        if groups and len(groups[-1][-1]) == len(b):
            groups[-1].append(b)
        else:
            groups.append([b])
    return groups


@pytest.mark.parametrize("restarts, incpopsize, restart_from", [(2, 2.0, "start"), (3, 1.5, "best"), (2, 3.0, "best")])
def test_cma_ipop_restarts_grow_the_population_and_are_capped(restarts, incpopsize, restart_from):
    # a loose tolfun ends each run after a few dozen generations on the bowl: every restart is made
    sigma0, lam0, x0 = 0.05, 6, design(np.full(3, 0.6))
    p, out, rec = run("cma", bowl(0.3), Termination(max_evaluations=50000), x0=x0, sigma0=sigma0, popsize=lam0,
                      restarts=restarts, incpopsize=incpopsize, restart_from=restart_from, tolfun=1e-4)
    assert p.n_evaluations < 50000 and out.stop_reason == "converged"
    groups = _runs_by_size(rec)
    expected, lam = [lam0], lam0
    for _ in range(restarts):
        lam = math.ceil(lam * incpopsize)  # Auger & Hansen: λ multiplied at each restart
        expected.append(lam)
    assert [len(g[0]) for g in groups] == expected  # restarts + 1 runs, no more
    assert out.restarts == restarts
    seen = []
    for g in groups:
        first = unit(g[0])
        if restart_from == "start" or not seen:
            mean = unit(x0)
        else:
            all_before = np.concatenate(seen)
            mean = unit(all_before[np.argmin(bowl(0.3)(all_before))])
        # each run's first generation is centred on its start: 5 standard errors of the mean
        np.testing.assert_array_less(np.abs(first.mean(axis=0) - mean), 5 * sigma0 / np.sqrt(len(first)))
        seen.extend(g)
    if restart_from == "best":
        assert np.all(np.abs(unit(groups[1][0]).mean(axis=0) - 0.6) > 0.2)  # not from x0: runs end near 0.3


def test_cma_bipop_follows_its_regime_rule():
    """Hansen 2009, as documented: a restart is small (λ0 ≤ λ ≤ λ_large, σ0·0.01 ≤ σ ≤ σ0) while the
    small runs have used fewer evaluations than the large ones, else large (λ_large doubled, σ0)."""
    sigma0, lam0 = 0.05, 6
    _, out, rec = run("cma", bowl(0.3), Termination(max_evaluations=100000), x0=design(np.full(3, 0.6)), seed=2,
                      sigma0=sigma0, popsize=lam0, restarts=7, restart_strategy="bipop", tolfun=1e-4)
    runs = out.extra["runs"]
    assert len(runs) == 8
    # the runs' records agree with what the objective saw: run k is a block of batches of its λ
    batches = iter(rec.batches)
    firsts = []
    for r in runs:
        block = [next(batches) for _ in range(r["evaluations"] // r["popsize"])]
        assert {len(b) for b in block} == {r["popsize"]} and sum(map(len, block)) == r["evaluations"]
        firsts.append(unit(block[0]))
    assert next(batches, None) is None
    small = large = 0
    lam_large = lam0
    for k, r in enumerate(runs):
        if k == 0:
            regime, lo_lam, hi_lam, lo_sig, hi_sig = "small", lam0, lam0, sigma0, sigma0
        elif small < large:
            regime, lo_lam, hi_lam, lo_sig, hi_sig = "small", lam0, lam_large, 0.01 * sigma0, sigma0
        else:
            lam_large *= 2
            regime, lo_lam, hi_lam, lo_sig, hi_sig = "large", lam_large, lam_large, sigma0, sigma0
        assert r["regime"] == regime, k
        assert lo_lam <= r["popsize"] <= hi_lam and lo_sig * (1 - 1e-12) <= r["sigma0"] <= hi_sig * (1 + 1e-12)
        # the σ recorded is the one pycma sampled with: the first generation's rms about its mean
        # (the start, 0.6) over 3λ squares lies in the χ² band
        lo, hi = chi_band(firsts[k].size)
        assert lo < np.sqrt(np.mean((firsts[k] - 0.6) ** 2)) / r["sigma0"] < hi, k
        if regime == "small":
            small += r["evaluations"]
        else:
            large += r["evaluations"]
    regimes = [r["regime"] for r in runs]
    assert regimes.count("large") >= 2 and regimes.count("small") >= 3  # both regimes exercised
    assert min(r["sigma0"] for r in runs[1:] if r["regime"] == "small") < 0.5 * sigma0


def test_cma_tolfun_and_tolx_are_pycma_stopping_tests():
    """tolfun (pycma's rule): the current generation's costs and the best costs of the last
    L = ⌊10 + 30n/λ⌋ generations each span less than tolfun; the run stops at the first
    generation where both hold."""
    lam = 7  # pycma's default for n = 3
    window = math.floor(10 + 30 * 3 / lam)
    used = {}
    for tolfun in (1e-3, 1e-6):
        p, out, rec = run("cma", bowl(0.3), Termination(max_evaluations=50000), tolfun=tolfun, tolx=0.0)
        used[tolfun] = p.n_evaluations
        assert "tolfun" in out.extra["runs"][0]["stop"]
        costs = [bowl(0.3)(b) for b in rec.batches]
        best = [c.min() for c in costs]

        def met(g):
            return np.ptp(costs[g]) < tolfun and np.ptp(best[max(0, g - window + 1):g + 1]) < tolfun

        assert met(len(costs) - 1) and not any(met(g) for g in range(len(costs) - 1))
    assert used[1e-3] < used[1e-6]
    # tolx: pycma stops once σ·max(p_c, √C_ii) < tolx in every coordinate (unit coordinates), so
    # the last generation's spread per coordinate (7 samples about their mean: 6 degrees of
    # freedom) lies below tolx times the χ² band's upper end
    for tolx in (1e-2, 1e-4):
        _, out, rec = run("cma", bowl(0.3), Termination(max_evaluations=50000), tolfun=0.0, tolx=tolx)
        assert "tolx" in out.extra["runs"][0]["stop"]
        spread = np.sqrt(np.mean((unit(rec.batches[-1]) - unit(rec.batches[-1]).mean(axis=0)) ** 2, axis=0))
        assert np.all(spread < tolx * chi_band(6)[1])
        # and it stopped as σ crossed tolx, not long after: σ changes by a small factor per
        # generation, and the band's lower end for 6 degrees of freedom is 0.07
        assert np.any(spread > tolx / 100)


def test_cma_active_reaches_pycma(monkeypatch):
    made = []
    real = CMA._es

    def spy(self, *args):
        es = real(self, *args)
        made.append(es)
        return es

    monkeypatch.setattr(CMA, "_es", spy)
    recs = {}
    for active in (True, False):
        made.clear()
        _, _, recs[active] = run("cma", bowl(0.3), Termination(max_generations=6), active=active)
        # pycma keeps the negative recombination weights (the active update) only when CMA_active
        weights = np.asarray(made[0].sp.weights)
        assert (weights.min() < 0) == active
    # same Generator: the first generation is the same; the covariance update after it is not
    np.testing.assert_array_equal(recs[True].batches[0], recs[False].batches[0])
    assert not np.array_equal(np.concatenate(recs[True].batches[2:]), np.concatenate(recs[False].batches[2:]))


# -- lbfgsb, bfgs --------------------------------------------------------------------------
QN = ["lbfgsb", "bfgs"]
SCALES = np.array([1.0, 10.0, 100.0])  # an ill-scaled bowl: several iterations for either method


def rosen(x):
    """Rosenbrock's valley on [−2, 2]³ mapped onto the box; minimum 0 at z = 0.75."""
    z = 4 * unit(x) - 2
    return np.sum(100 * (z[:, 1:] - z[:, :-1] ** 2) ** 2 + (1 - z[:, :-1]) ** 2, axis=1)


def ill_bowl(x):
    return np.sum(SCALES * (unit(x) - 0.3) ** 2, axis=1)


class MinimizeSpy:
    """Wraps scipy's minimize as the wrapper calls it: each run's start and the iterates scipy
    accepts (the ``x`` of its callback), in unit coordinates."""

    def __init__(self, monkeypatch, rec):
        from penalopt.optimizers import gradient as module

        self.runs: list[dict] = []
        real = module.minimize

        def spy(fun, x0, callback=None, **kwargs):
            record = {"x0": np.array(x0, copy=True), "batches_before": len(rec.batches), "iterates": []}
            self.runs.append(record)

            def cb(intermediate_result):
                record["iterates"].append(np.array(intermediate_result.x, copy=True))
                return callback(intermediate_result)

            out = real(fun, x0, callback=cb, **kwargs)
            record["message"] = str(out.message)
            return out

        monkeypatch.setattr(module, "minimize", spy)


def fd_gradient_at(rec, z):
    """The forward-difference gradient of the recorded stencil whose first row is z (unit coordinates),
    computed from the batch's own designs and costs."""
    for b in rec.batches:
        u = unit(b)
        if np.allclose(u[0], z, rtol=0, atol=1e-13):  # the design's rounding; stencil rows are ≥ h apart
            c = rec.cost(b)
            steps = np.diag(u[1:] - u[0])
            return (c[1:] - c[0]) / steps
    raise AssertionError(f"no stencil at {z}")


def projected(g, z, bounded):
    """L-BFGS-B's projected gradient on [0, 1] (zero where a bound stops the descent), or g."""
    if not bounded:
        return g
    return np.where(g < 0, np.maximum(z - 1.0, g), np.minimum(z, g))


def run_spied(monkeypatch, name, cost, termination, x0=CENTRE, **options):
    rec = Recorder(cost)
    spy = MinimizeSpy(monkeypatch, rec)
    cls = OPTIMIZERS[name]
    p = Problem(rec, LOWER, UPPER, x0, termination)
    out = cls(cls.Options(**options)).run(p, np.random.default_rng(0))
    return p, out, rec, spy.runs


def expected_offsets(z0, h, scheme, keep_inside):
    """The documented stencil, worked out per coordinate: (n,) offsets for forward, (2, n) for central."""
    if scheme == "forward":
        return np.array([-h if keep_inside and z + h > 1 else h for z in z0])
    pairs = []
    for z in z0:
        if keep_inside and z + h > 1:
            pairs.append((-h, -2 * h))
        elif keep_inside and z - h < 0:
            pairs.append((h, 2 * h))
        else:
            pairs.append((h, -h))
    return np.array(pairs).T


@pytest.mark.parametrize("name", QN)
@pytest.mark.parametrize("scheme", ["forward", "central"])
@pytest.mark.parametrize("fd_step", [1e-3, 1e-4])
@pytest.mark.parametrize("c", [0.3, (-0.5, 1.5, 0.4)], ids=["inside", "outside"])
def test_quasi_newton_stencil_is_the_documented_one_at_fd_step(name, scheme, fd_step, c):
    """Every batch is z then z + h·e_i (forward, n + 1 designs) or z + h·e_i and z − h·e_i (central,
    2n + 1); where L-BFGS-B keeps the box, a step leaving [0, 1] turns inwards (forward), and a
    central pair becomes z ∓ h, z ∓ 2h."""
    keep_inside = name == "lbfgsb"
    _, _, rec = run(name, bowl(np.array(c)), Termination(max_evaluations=400), fd_step=fd_step, fd_scheme=scheme)
    size = 4 if scheme == "forward" else 7
    assert {len(b) for b in rec.batches} == {size}
    at_bound = 0
    for b in rec.batches:
        u = unit(b)
        off = expected_offsets(u[0], fd_step, scheme, keep_inside)
        at_bound += np.any(off < 0) if scheme == "forward" else np.any(off[1] != -fd_step)  # not the plain stencil
        # rounding of lower + z·span (|x| ≤ 30) is below 1e-14 in unit coordinates
        if scheme == "forward":
            np.testing.assert_allclose(u[1:] - u[0], np.diag(off), rtol=0, atol=1e-12)
        else:
            np.testing.assert_allclose(u[1:4] - u[0], np.diag(off[0]), rtol=0, atol=1e-12)
            np.testing.assert_allclose(u[4:] - u[0], np.diag(off[1]), rtol=0, atol=1e-12)
    if keep_inside:
        assert inside(rec)
        assert (at_bound > 0) == (c != 0.3)  # the optimum outside the box puts L-BFGS-B on its faces


def test_central_stencil_at_the_box_is_second_order():
    """The one-sided three-point formula that replaces a central pair at a bound is exact, as the
    central one is, for a quadratic: at the lower and the upper bound and just inside them."""
    from penalopt.optimizers.gradient import gradient, stencil

    z = np.array([0.0, 1.0, 0.99995, 0.00004, 0.5])
    w = np.array([1.0, -2.0, 3.0, 0.5, 4.0])
    f = lambda Z: np.sum(w * (Z - 0.3) ** 2, axis=1) + 0.7 * Z[:, 0] * Z[:, 1]  # noqa: E731
    exact = 2 * w * (z - 0.3) + 0.7 * np.array([z[1], z[0], 0, 0, 0])
    rows, step = stencil(z, 1e-4, "central", keep_inside=True)
    assert rows.shape == (11, 5) and np.all((rows >= 0) & (rows <= 1))
    # exact for a quadratic up to rounding: eps·|f|/h ≈ 1e-11
    np.testing.assert_allclose(gradient(f(rows), step, "central"), exact, rtol=0, atol=1e-9)


@pytest.mark.parametrize("scheme", ["forward", "central"])
@pytest.mark.parametrize("shift", [0.0, -0.21])
def test_lbfgsb_keeps_to_the_study_box_and_bfgs_does_not(scheme, shift):
    lower, upper = LOWER + shift * (UPPER - LOWER), UPPER + shift * (UPPER - LOWER)
    c = np.array([-0.5, 1.5, 0.4])
    p, out, rec = run("lbfgsb", bowl(c, lower, upper), Termination(max_evaluations=2000), x0=(lower + upper) / 2,
                      lower=lower, upper=upper, fd_scheme=scheme)
    assert out.stop_reason == "converged"
    assert inside(rec, lower, upper)
    # the box L-BFGS-B projects onto is the study's: on its faces exactly, and the free coordinate at
    # 0.4 within the gradient test (|2(z − 0.4)| ≤ gtol 1e-5) plus the forward difference's bias h/2
    z = unit(p.best_x, lower, upper)
    assert z[0] == 0.0 and z[1] == pytest.approx(1.0, abs=1e-15)
    assert z[2] == pytest.approx(0.4, abs=2e-5)
    for name, options in (("lbfgsb", {"bounds": False}), ("bfgs", {})):
        p, _, rec = run(name, bowl(c, lower, upper), Termination(max_evaluations=2000), x0=(lower + upper) / 2,
                        lower=lower, upper=upper, fd_scheme=scheme, **options)
        # unconstrained, the plain bowl's minimum outside the box is found: the penalty would
        # otherwise be what keeps the designs in
        np.testing.assert_allclose(unit(p.best_x, lower, upper), c, atol=1e-4)
        assert not inside(rec, lower, upper)


@pytest.mark.parametrize("name", QN)
def test_quasi_newton_gtol_stops_at_the_first_small_gradient(monkeypatch, name):
    """scipy's rule: stop at the first iterate (the start included) whose projected gradient
    (L-BFGS-B) or gradient (BFGS) has its largest component ≤ gtol. ftol 0 leaves gtol alone.
    Rosenbrock's valley takes either method through many iterates between the two gtol."""
    options = {"ftol": 0.0} if name == "lbfgsb" else {}
    used = {}
    for gtol in (1e-1, 1e-2):  # above the forward difference's noise at h = 1e-7
        p, out, rec, runs = run_spied(monkeypatch, name, rosen, Termination(max_evaluations=20000), gtol=gtol,
                                      fd_scheme="forward", fd_step=1e-7, x0=design(np.array([0.2, 0.75, 0.3])),
                                      **options)
        assert len(runs) == 1 and out.stop_reason == "converged"
        assert ("PROJECTED GRADIENT" if name == "lbfgsb" else "terminated successfully") in runs[0]["message"]
        points = [runs[0]["x0"]] + runs[0]["iterates"]
        # the gradient scipy tested is this forward difference of the batch (recomputed here from the
        # rounded designs: a relative change below 1e-6, far from deciding any comparison below)
        norms = [np.max(np.abs(projected(fd_gradient_at(rec, z), z, name == "lbfgsb"))) for z in points]
        assert norms[-1] <= gtol and all(n > gtol for n in norms[:-1]), norms
        used[gtol] = p.n_evaluations
    assert used[1e-1] < used[1e-2]


def test_lbfgsb_ftol_stops_at_the_first_small_reduction(monkeypatch):
    """L-BFGS-B's rule: stop once (f_k − f_k+1)/max(|f_k|, |f_k+1|, 1) ≤ ftol at an accepted iterate."""
    used = {}
    for ftol in (1e-3, 1e-9):
        p, out, rec, runs = run_spied(monkeypatch, "lbfgsb", ill_bowl, Termination(max_evaluations=20000), ftol=ftol,
                                      gtol=0.0)
        points = [runs[0]["x0"]] + runs[0]["iterates"]
        f = [ill_bowl(design(z)[None])[0] for z in points]
        rel = [(a - b) / max(abs(a), abs(b), 1.0) for a, b in zip(f, f[1:])]
        assert rel[-1] <= ftol and all(r > ftol for r in rel[:-1]), rel
        assert "RELATIVE REDUCTION OF F" in runs[0]["message"]
        used[ftol] = p.n_evaluations
    assert used[1e-3] < used[1e-9]


def test_lbfgsb_maxcor_is_the_memory_of_the_model():
    # on a 10-D quadratic with condition number 1e3 one correction pair is a poor Hessian model,
    # ten of them (the dimension) a good one: more memory, fewer iterations to the same gradient.
    # Unbounded, so that no face of the box does the model's work
    a = np.logspace(0, 3, 10)
    lower, upper = np.zeros(10), np.ones(10)

    def cost(x):
        return np.sum(a * (x - 0.3) ** 2, axis=1)

    iterations = {}
    for maxcor in (1, 10):
        p, out, _ = run("lbfgsb", cost, Termination(max_evaluations=100000), x0=np.full(10, 0.9), lower=lower,
                        upper=upper, maxcor=maxcor, gtol=1e-4, ftol=0.0, fd_scheme="central", bounds=False)
        assert out.stop_reason == "converged" and "PROJECTED GRADIENT" in out.extra["scipy"][0]
        iterations[maxcor] = p.iteration
    assert iterations[1] > 2 * iterations[10]


def test_bfgs_xrtol_stops_at_the_first_small_step(monkeypatch):
    """scipy's BFGS rule: stop once the step ‖z_k+1 − z_k‖ ≤ xrtol·(xrtol + ‖z_k+1‖) (unit coordinates)."""
    used = {}
    for xrtol in (1e-2, 1e-3):  # 1e-5 would be reached only past the forward difference's precision
        p, out, rec, runs = run_spied(monkeypatch, "bfgs", rosen, Termination(max_evaluations=20000), xrtol=xrtol,
                                      gtol=0.0, x0=design(np.array([0.2, 0.75, 0.3])))
        points = [runs[0]["x0"]] + runs[0]["iterates"]
        small = [np.linalg.norm(b - a) <= xrtol * (xrtol + np.linalg.norm(b)) for a, b in zip(points, points[1:])]
        assert small[-1] and not any(small[:-1]), small
        assert "terminated successfully" in runs[0]["message"]
        used[xrtol] = p.n_evaluations
    assert used[1e-2] < used[1e-3]


@pytest.mark.parametrize("name", QN)
@pytest.mark.parametrize("restarts, restart_tol", [(4, 0.0), (4, 1e-3), (3, 1e9), (0, 0.0)])
def test_quasi_newton_restarts_start_from_the_best_and_follow_restart_tol(monkeypatch, name, restarts, restart_tol):
    """A restart is a fresh run from the best design so far; the first is always made, and a restart
    gaining less than restart_tol·max(1, |cost before|) ends the run; never more than ``restarts``."""
    # Rosenbrock's valley with a loose ftol / xrtol: each run stops short
    loose = {"ftol": 1e-3} if name == "lbfgsb" else {"xrtol": 3e-2}
    p, out, rec, runs = run_spied(monkeypatch, name, rosen, Termination(max_evaluations=50000),
                                  x0=design(np.array([0.2, 0.75, 0.3])), restarts=restarts, restart_tol=restart_tol,
                                  gtol=0.0, **loose)
    assert len(runs) == out.restarts + 1 <= restarts + 1
    assert len(out.extra["scipy"]) == len(runs)
    best_before = []
    for r in runs:
        seen = np.concatenate(rec.batches[: r["batches_before"]]) if r["batches_before"] else None
        best_before.append(np.inf if seen is None else rosen(seen).min())
        if seen is not None:  # a restart: from the best design so far, exactly
            np.testing.assert_allclose(r["x0"], unit(seen[np.argmin(rosen(seen))]), rtol=0, atol=1e-15)
    best_before.append(p.best_cost)
    for j in range(len(runs)):
        # run j is followed by another iff restarts remain and (j = 0, or run j gained enough)
        gain = best_before[j] - best_before[j + 1]
        enough = j == 0 or gain > restart_tol * max(1.0, abs(best_before[j]))
        assert (j + 1 < len(runs)) == (j < restarts and enough), j
    if restart_tol == 1e9:
        assert len(runs) == 2
    if restarts == 4 and restart_tol == 0.0:
        assert len(runs) >= 3  # the valley leaves room: restarts gain


# -- de ------------------------------------------------------------------------------------
def de_generations(rec, cost, lower=LOWER, upper=UPPER):
    """Replay scipy's deferred bookkeeping on the recorded batches, in unit coordinates.

    scipy: the initial population is the first batch; the best member is swapped to index 0; each
    generation's batch holds trial k for member k, which takes its place if its cost is no worse,
    and the best is swapped to index 0 again. Yields (population, costs, trials) per generation."""
    pop, e = unit(rec.batches[0], lower, upper), cost(rec.batches[0])

    def promote(pop, e):
        i = int(np.argmin(e))
        pop[[0, i]], e[[0, i]] = pop[[i, 0]], e[[i, 0]]

    promote(pop, e)
    for b in rec.batches[1:]:
        trials, te = unit(b, lower, upper), cost(b)
        yield pop.copy(), e.copy(), trials
        better = te <= e
        pop, e = np.where(better[:, None], trials, pop), np.where(better, te, e)
        promote(pop, e)


TIE = 1e-10  # unit coordinates: scipy's rescaling and ours move a value by a few ulps, no more


def mutated(pop, trials):
    """Which coordinates of each trial came from the mutant (differ from the member they replace)."""
    return np.abs(trials - pop) > TIE


def pair_differences(pop):
    a, b = np.array([(i, j) for i in range(len(pop)) for j in range(len(pop)) if i != j]).T
    return a, b, pop[a] - pop[b]


def explained(pop, trials, base, F):
    """For each trial k: is there a pair a ≠ b (both ≠ k) such that every mutated coordinate equals
    base + F·(pop[a] − pop[b]), or that value left [0, 1] (scipy then draws it anew), with one
    equality at least? base is (n,) for the best member or (S, n) for a per-trial base. A trial
    whose every mutated coordinate was drawn anew is not explained."""
    a, b, d = pair_differences(pop)
    m = mutated(pop, trials)
    base = np.broadcast_to(base, trials.shape)
    out = np.zeros(len(trials), bool)
    for k in range(len(trials)):
        guess = base[k] + F * d
        hit = (np.abs(guess - trials[k]) < TIE) & m[k]
        ok = hit | (guess < 0) | (guess > 1) | ~m[k]
        out[k] = np.any(ok.all(axis=1) & hit.any(axis=1) & (a != k) & (b != k))
    return out


def recover_F(pop, trials):
    """The F of a best1 generation: the ratio (trial − best)/(pop[a] − pop[b]) shared by most trials."""
    _, _, d = pair_differences(pop)
    m = mutated(pop, trials)
    j = np.argmax(m, axis=1)  # one mutated coordinate per trial
    with np.errstate(divide="ignore", invalid="ignore"):
        ratios = (trials[np.arange(len(trials)), j][:, None] - pop[0, j][:, None]) / d[:, j].T
    keys = np.round(ratios, 9)
    valid = np.isfinite(ratios) & (ratios > 0)  # F > 0: (a, b) and (b, a) give ±F
    per_trial = np.concatenate([np.unique(keys[k][valid[k]]) for k in range(len(trials))])
    values, counts = np.unique(per_trial, return_counts=True)
    mode = values[np.argmax(counts)]
    return float(np.median(ratios[valid & (keys == mode)]))


@pytest.mark.parametrize("popsize, init, expected", [
    (1, "latinhypercube", 5),   # scipy: at least 5 members (best2bin needs them)
    (4, "latinhypercube", 12),  # popsize × n
    (4, "halton", 12),
    (4, "random", 12),
    (4, "sobol", 16),           # Sobol' needs 2^m points: the next power of two
    (6, "sobol", 32),
])
def test_de_popsize_and_init_set_every_batch(popsize, init, expected):
    _, _, rec = run("de", bowl(0.3), Termination(max_generations=4), popsize=popsize, init=init)
    assert [len(b) for b in rec.batches] == [expected] * 5  # the initial population, then 4 generations
    assert inside(rec)


def _strata(values, k):
    return sorted(np.floor(values * k).astype(int).tolist()) == list(range(k))


def test_de_init_is_the_documented_design():
    """The first batch (16 members, n = 2, no start point) has the defining property of each design:
    Latin hypercube: one member per sixteenth of each coordinate; Sobol': a (0, 4, 2)-net, one
    member in each box of 1/4 × 1/4 (and 1/2 × 1/8, 1/8 × 1/2); Halton: base 2 in coordinate 0
    (sixteenths), base 3 in coordinate 1 (its first 9 points in distinct ninths); random: none."""
    lower, upper = np.zeros(2), np.ones(2)
    first = {}
    for init in ("latinhypercube", "sobol", "halton", "random"):
        _, _, rec = run("de", lambda x: np.sum((x - 0.3) ** 2, axis=1), Termination(max_generations=1),
                        x0=np.full(2, 0.5), lower=lower, upper=upper, popsize=8, init=init, include_start=False)
        first[init] = rec.batches[0]
        assert len(first[init]) == 16

    def net(z, kx, ky):
        cells = np.floor(z[:, 0] * kx).astype(int) * ky + np.floor(z[:, 1] * ky).astype(int)
        return sorted(cells.tolist()) == list(range(kx * ky))

    lhs, sob, hal, rnd = first["latinhypercube"], first["sobol"], first["halton"], first["random"]
    assert _strata(lhs[:, 0], 16) and _strata(lhs[:, 1], 16)
    assert all(net(sob, kx, 16 // kx) for kx in (1, 2, 4, 8, 16))
    assert _strata(hal[:, 0], 16) and _strata(hal[:9, 1], 9)
    # 16 uniform points fill 16 strata with probability 16!/16^16 ≈ 1e-6
    assert not _strata(rnd[:, 0], 16) and not _strata(rnd[:, 1], 16)


def test_de_include_start_is_the_first_member():
    x0 = design(np.array([0.8, 0.7, 0.75]))
    _, _, on = run("de", bowl(0.3), Termination(max_generations=1), x0=x0, include_start=True)
    _, _, off = run("de", bowl(0.3), Termination(max_generations=1), x0=x0, include_start=False)
    np.testing.assert_allclose(unit(on.batches[0][0]), unit(x0), rtol=0, atol=TIE)
    assert np.min(np.max(np.abs(unit(off.batches[0]) - unit(x0)), axis=1)) > 1e-3


@pytest.mark.parametrize("recombination", [0.0, 0.3, 0.7, 1.0])
def test_de_recombination_is_the_binomial_crossover_rate(recombination):
    """best1bin: each coordinate comes from the mutant with probability CR, one chosen coordinate
    always; so a trial keeps its member's value at a coordinate with probability (1 − CR)(n − 1)/n."""
    n = 3
    _, _, rec = run("de", bowl(0.3), Termination(max_generations=8), popsize=20, recombination=recombination,
                    mutation=0.6, strategy="best1bin")
    kept = [~mutated(pop, trials) for pop, _, trials in de_generations(rec, bowl(0.3))]
    share, count = np.mean(kept), np.size(kept)
    p = (1 - recombination) * (n - 1) / n
    sd = np.sqrt(max(p * (1 - p), 1e-4) / count)  # binomial share over 8·60·3 coordinates
    assert abs(share - p) < 5 * sd + 1e-12, (share, p)
    assert all(m.any(axis=1).all() for m in (~np.array(kept)))  # the forced coordinate: never a copy


@pytest.mark.parametrize("mutation", [0.4, 0.85, [0.3, 0.9]])
def test_de_mutation_is_the_difference_weight(mutation):
    """best1bin: the mutant is best + F·(pop[a] − pop[b]). With a fixed F every trial is explained
    by that F; dithering draws one F per generation, uniformly in [min, max)."""
    _, _, rec = run("de", bowl(0.3), Termination(max_generations=30), popsize=8, recombination=1.0, mutation=mutation,
                    strategy="best1bin", tol=0.0, seed=5)
    assert len(rec.batches) == 31
    Fs = []
    for pop, _, trials in de_generations(rec, bowl(0.3)):
        F = recover_F(pop, trials)
        # all but the trials whose every coordinate left [0, 1] (a few at most: F·|a − b| is small)
        assert np.mean(explained(pop, trials, pop[0], F)) >= 0.9
        Fs.append(F)
    if isinstance(mutation, float):
        np.testing.assert_allclose(Fs, mutation, rtol=0, atol=1e-8)
    else:
        lo, hi = mutation
        assert lo <= min(Fs) and max(Fs) < hi
        # uniform on [lo, hi): mean (lo + hi)/2, standard error (hi − lo)/sqrt(12·30)
        assert abs(np.mean(Fs) - (lo + hi) / 2) < 5 * (hi - lo) / np.sqrt(12 * len(Fs))
        assert np.std(Fs) > 0.5 * (hi - lo) / np.sqrt(12)


@pytest.mark.parametrize("strategy", ["best1bin", "best1exp", "rand1bin", "rand1exp"])
def test_de_strategy_sets_base_vector_and_crossover(strategy):
    """best…: mutants around the best member; rand…: around a random one. …bin: each coordinate
    from the mutant with probability CR (one always), 1 + (n − 1)·CR on average; …exp: a cyclic run
    of coordinates from a random start, of length m with P(length ≥ m) = CR^(m−1)."""
    n, cr, F = 5, 0.5, 0.6
    lower, upper = np.zeros(n), np.ones(n)
    cost = lambda x: np.sum((x - 0.3) ** 2, axis=1)  # noqa: E731
    _, _, rec = run("de", cost, Termination(max_generations=6), x0=np.full(n, 0.5), lower=lower, upper=upper,
                    popsize=4, recombination=cr, mutation=F, strategy=strategy)
    from_best, lengths, contiguous = [], [], []
    for pop, _, trials in de_generations(rec, cost, lower, upper):
        from_best.append(explained(pop, trials, pop[0], F))
        if strategy.startswith("rand"):  # some member is the base: every trial explained by one
            by_member = [explained(pop, trials, pop[r], F) & (np.arange(len(pop)) != r) for r in range(len(pop))]
            assert np.mean(np.any(by_member, axis=0)) >= 0.9
        for m in mutated(pop, trials):
            lengths.append(m.sum())
            # a cyclic run: the mask changes value at most twice going round
            contiguous.append(np.count_nonzero(m != np.roll(m, 1)) <= 2)
    share_best = np.mean(from_best)
    # explained unless every mutated coordinate was drawn anew (rare: the bowl keeps members central)
    if strategy.startswith("best"):
        assert share_best >= 0.9
    else:
        assert share_best < 0.15  # the best member is the base of 1/(S − 1) of them (S = 20)
    exp = strategy.endswith("exp")
    mean = (1 - cr**n) / (1 - cr) if exp else 1 + (n - 1) * cr
    var = (sum((2 * m - 1) * cr ** (m - 1) for m in range(1, n + 1)) - mean**2) if exp else (n - 1) * cr * (1 - cr)
    assert abs(np.mean(lengths) - mean) < 5 * np.sqrt(var / len(lengths)), (np.mean(lengths), mean)
    if exp:
        assert all(contiguous)
    else:
        assert not all(contiguous)


@pytest.mark.parametrize("tol, atol", [(0.05, 0.0), (1e-4, 0.0), (0.0, 1e-3)])
def test_de_tol_and_atol_are_scipys_convergence_test(tol, atol):
    """scipy stops after the first generation whose population costs have
    std ≤ atol + tol·|mean| (the initial population is not tested)."""
    cost = lambda x: bowl(0.3)(x) + 1.0  # noqa: E731  (a mean away from 0, for the relative test)
    _, out, rec = run("de", cost, Termination(max_generations=2000), popsize=6, tol=tol, atol=atol)
    assert out.stop_reason == "converged"
    met = []
    for _, e, _ in itertools.islice(de_generations(rec, cost), 1, None):
        met.append(np.std(e) <= atol + tol * abs(np.mean(e)))
    # the population after the last generation: replay one more step
    gens = list(de_generations(rec, cost))
    pop, e, trials = gens[-1]
    te = cost(rec.batches[-1])
    e = np.where(te <= e, te, e)
    met.append(np.std(e) <= atol + tol * abs(np.mean(e)))
    assert met[-1] and not any(met[:-1]), met
    assert len(met) >= 3


def test_de_polish_is_ours_and_scipys_is_off():
    term = Termination(max_generations=5)
    p0, out0, rec0 = run("de", bowl(0.3), term, popsize=5)
    assert {len(b) for b in rec0.batches} == {15}  # no single-design L-BFGS-B calls after the last generation
    assert "polish" not in out0.stop_reason
    p1, out1, rec1 = run("de", bowl(0.3), term, popsize=5, polish=True, polish_evaluations=40, polish_step=0.05)
    assert out1.stop_reason == "max_generations+polish:max_evaluations"
    n0 = p0.n_evaluations
    np.testing.assert_array_equal(rec1.designs[:n0], rec0.designs)  # the main run is unchanged
    assert p1.n_evaluations - n0 == 40
    polish = unit(rec1.designs[n0:])
    best = unit(rec0.designs[np.argmin(bowl(0.3)(rec0.designs))])
    np.testing.assert_allclose(polish[0], best, rtol=0, atol=1e-12)  # Nelder–Mead from the best design,
    np.testing.assert_allclose(np.abs(polish[1:4] - polish[0]), 0.05 * np.eye(3), rtol=0, atol=1e-12)  # edge polish_step
    assert p1.best_cost <= p0.best_cost


# -- from the study file -------------------------------------------------------------------
@pytest.mark.parametrize("name, overrides, size", [
    ("cma", ["optimizer.popsize=9", "optimizer.sigma0=0.3", "optimizer.bounds=transform"], 9),
    ("de", ["optimizer.popsize=3", "optimizer.init=sobol", "optimizer.include_start=false"], 16),  # 3·3 → 2^4
    ("lbfgsb", ["optimizer.fd_step=1e-3", "optimizer.fd_scheme=central"], 7),
    ("bfgs", ["optimizer.fd_step=2e-4"], 4),
])
def test_study_overrides_reach_the_optimizer_and_its_box(name, overrides, size):
    """``--set`` overrides of a shipped study reach the options, and the parameters' bounds (here
    moved) are the box the optimiser keeps to; a cheap cost stands in for the ejector."""
    box = ["parameters.x.lower=-4", "parameters.x.upper=1", "parameters.l.lower=8"]
    study = build_study(load_study(CONFIGS / f"ejector-torque-{name}.yaml", overrides + box), file="x")
    lower, upper = study.lower, study.upper
    np.testing.assert_array_equal(lower, [-4.0, 0.0, 8.0])
    np.testing.assert_array_equal(upper, [1.0, 20.0, 20.0])
    c = np.array([-0.3, 0.4, 1.2])  # outside the box in x and l: the box's faces are where it ends
    cost = bowl(c, lower, upper)
    rec = Recorder(cost)
    p = Problem(rec, lower, upper, study.x0, Termination(max_evaluations=300))
    study.optimizer_class(study.optimizer_options).run(p, np.random.default_rng(study.spec.seed))
    assert len(rec.batches[0]) == size
    if name != "bfgs":  # the bounded ones keep to the study's box
        assert inside(rec, lower, upper)
    else:
        assert not inside(rec, lower, upper)
    if name in ("lbfgsb", "bfgs"):
        h = study.optimizer_options.fd_step
        u = unit(rec.batches[0], lower, upper)
        np.testing.assert_allclose(np.abs(u[1:4] - u[0]), h * np.eye(3), rtol=0, atol=1e-12)
