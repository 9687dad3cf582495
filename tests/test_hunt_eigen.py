"""The compiled kernel's extreme eigenvalues of the 6×6 matrix B = M Mᵀ (κ = sqrt(λ_max/λ_min)),
held to LAPACK's symmetric eigensolver (numpy.linalg.eigvalsh) on random positive semi-definite
matrices of every awkward kind: equal eigenvalues, near-singular, badly scaled, zero, not finite."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from penalopt.engine.linalg import laguerre_extremes as _laguerre_extremes
from penalopt.engine.linalg import ql_root_free as _ql_root_free
from penalopt.mechanisms import hunt_kernel as hk
from penalopt.mechanisms.hunt_kernel import _sym_eig_extremes, _tridiagonalise

EPS = np.finfo(float).eps


def _with_spectrum(rng, spectra):
    """Q diag(λ) Qᵀ with Q Haar-random orthogonal, one matrix per row of spectra."""
    q, r = np.linalg.qr(rng.standard_normal((len(spectra), 6, 6)))
    q = q * np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]
    b = np.einsum("kij,kj,klj->kil", q, spectra, q)
    return 0.5 * (b + np.swapaxes(b, 1, 2))


def _family(rng, n=400):
    """Matrices of the kinds the platform meets and a few it should never meet."""
    groups = {}
    a = rng.standard_normal((n, 6, 6))
    groups["random M Mᵀ"] = np.einsum("kij,klj->kil", a, a)
    lam = 10.0 ** rng.uniform(-2, 0, (n, 6))
    groups["spread spectrum"] = _with_spectrum(rng, lam)
    rep = lam.copy()
    rep[:, 1] = rep[:, 0]  # a double eigenvalue somewhere in the spectrum
    rep[: n // 2, 2] = rep[: n // 2, 0]  # a triple one in half of them
    groups["equal eigenvalues"] = _with_spectrum(rng, rep)
    ext = lam.copy()
    ext[:, 0] = ext[:, 1] = ext.min(axis=1)  # λ_min double
    ext[:, 4] = ext[:, 5] = ext.max(axis=1) * 1.5  # λ_max double
    groups["equal extremes"] = _with_spectrum(rng, ext)
    near = lam.copy()
    near[:, 0] *= 1e-3 * (1.0 + 1e-9 * rng.standard_normal(n))
    near[:, 1] = near[:, 0] * (1.0 + 1e-9)  # two close small eigenvalues
    groups["clustered"] = _with_spectrum(rng, near)
    sing = lam.copy()
    sing[:, 0] = 10.0 ** rng.uniform(-16, -6, n) * sing.max(axis=1)
    groups["near-singular"] = _with_spectrum(rng, sing)
    d = 10.0 ** rng.uniform(-4, 4, (n, 6))
    groups["badly scaled D B D"] = groups["random M Mᵀ"] * d[:, :, None] * d[:, None, :]
    groups["multiples of I"] = np.eye(6)[None] * 10.0 ** rng.uniform(-100, 100, (n, 1, 1))
    groups["huge and tiny entries"] = groups["spread spectrum"] * 10.0 ** rng.uniform(-150, 150, (n, 1, 1))
    return groups


def _extremes(mats):
    out = np.empty((len(mats), 2))
    z = np.empty((6, 6))
    d = np.empty(6)
    e = np.empty(6)
    for k, b in enumerate(mats):
        z[:] = b
        out[k] = _sym_eig_extremes(z, d, e)
    return out


@pytest.mark.parametrize("kind", list(_family(np.random.default_rng(0), 2)))
def test_extreme_eigenvalues_match_lapack(kind):
    mats = _family(np.random.default_rng(5), 400)[kind]
    got = _extremes(mats)
    ref = np.linalg.eigvalsh(mats)
    norm = np.abs(ref).max(axis=1)
    # both are backward stable: each eigenvalue is exact for a matrix within a few ε‖B‖ of B
    # (Weyl), so they agree to that absolute error; 64 ε covers the 6-term sums of both
    np.testing.assert_array_less(np.abs(got[:, 0] - ref[:, 0]), 64 * EPS * norm + 1e-300)
    np.testing.assert_array_less(np.abs(got[:, 1] - ref[:, -1]), 64 * EPS * norm + 1e-300)
    # λ_max is well conditioned relative to itself: a few ε relative
    np.testing.assert_allclose(got[:, 1], ref[:, -1], rtol=16 * EPS, atol=0)
    kappa = np.sqrt(ref[:, -1] / np.abs(ref[:, 0]))
    well = kappa < 1e3
    # hence 1/κ = sqrt(λ_min/λ_max) to ~ 64 ε κ² relative (the error of λ_min over λ_min)
    inv = np.sqrt(got[well, 0] / got[well, 1])
    np.testing.assert_array_less(np.abs(inv * kappa[well] - 1.0), 64 * EPS * kappa[well] ** 2)


def test_both_paths_agree_with_lapack_on_the_same_tridiagonal():
    # the Laguerre path and the root-free QL fallback, each alone, on the matrices the first one
    # accepts (the QL one on all of them)
    rng = np.random.default_rng(11)
    fam = _family(rng, 200)
    mats = np.concatenate([fam["random M Mᵀ"], fam["spread spectrum"], fam["near-singular"], fam["equal extremes"]])
    ref = np.linalg.eigvalsh(mats)
    z = np.empty((6, 6))
    d = np.empty(6)
    e = np.empty(6)
    n_laguerre = 0
    for b, r in zip(mats, ref):
        z[:] = b
        _tridiagonalise(z, d, e)
        tri = np.diag(d) + np.diag(e[:5], 1) + np.diag(e[:5], -1)
        # the reduction is orthogonal: same spectrum to a few ε‖B‖
        np.testing.assert_allclose(np.linalg.eigvalsh(tri), r, rtol=0, atol=64 * EPS * abs(r).max())
        s = 2.0 ** -np.frexp(np.abs(np.concatenate([d, e])).max())[1]
        upper = np.max(d + np.abs(e) + np.abs(np.r_[0.0, e[:5]])) * s
        lo, hi, ok = _laguerre_extremes(d * s, (e * s) ** 2, upper, 12)
        if ok:
            n_laguerre += 1
            assert abs(lo / s - r[0]) <= 64 * EPS * abs(r).max() and abs(hi / s - r[-1]) <= 16 * EPS * r[-1]
        lo, hi = _ql_root_free(d * s, (e * s) ** 2)
        assert abs(lo / s - r[0]) <= 64 * EPS * abs(r).max() and abs(hi / s - r[-1]) <= 16 * EPS * r[-1]
    # Laguerre serves nearly all generic matrices; the equal extremes (a quarter) mostly go to QL
    assert n_laguerre >= 0.6 * len(mats)


def test_degenerate_inputs_give_the_fallbacks():
    z = np.empty((6, 6))
    d = np.empty(6)
    e = np.empty(6)
    rng = np.random.default_rng(3)
    a = rng.standard_normal((6, 6))
    good = a @ a.T
    z[:] = 0.0
    assert _sym_eig_extremes(z, d, e) == (0.0, 0.0)  # → 1/κ = 0
    for bad in (np.nan, np.inf, -np.inf):
        z[:] = good
        z[2, 4] = z[4, 2] = bad
        lo, hi = _sym_eig_extremes(z, d, e)
        assert np.isnan(lo) and np.isnan(hi)  # → 1/κ = 0 (not finite)
    m = rng.standard_normal((6, 5))  # rank 5: λ_min = 0 up to round-off
    z[:] = m @ m.T
    lo, hi = _sym_eig_extremes(z, d, e)
    assert abs(lo) <= 64 * EPS * hi and hi == pytest.approx(np.linalg.eigvalsh(m @ m.T)[-1], rel=1e-14)
    # indefinite (never from M Mᵀ, but a λ_min below 0 must not pass for a positive one): 0 lies
    # next to the eigenvalue 0.01, which a root finder started at 0 would find
    z[:] = _with_spectrum(rng, np.array([[-0.5, 0.01, 0.3, 0.5, 0.7, 1.0]]))[0]
    lo, hi = _sym_eig_extremes(z, d, e)
    assert lo <= 0.0 and hi == pytest.approx(1.0, rel=1e-14)


def _laguerre_to_a_negligible_step(d, e2, x, n=6, cap=40):
    """One Laguerre chain on det(T − x) (the kernel's recurrence) until the step itself is below
    round-off: the reference the predicted stop of _laguerre_extremes is held to."""
    for _ in range(cap):
        p, p0, dp, dp0, ddp, ddp0 = d[0] - x, 1.0, -1.0, 0.0, 0.0, 0.0
        for i in range(1, n):
            a = d[i] - x
            p, p0, dp, dp0, ddp, ddp0 = a * p - e2[i - 1] * p0, p, a * dp - p - e2[i - 1] * dp0, dp, \
                a * ddp - 2.0 * dp - e2[i - 1] * ddp0, ddp
        if p == 0.0:  # x is the root
            return x
        g = dp / p
        h = g * g - ddp / p
        rad = np.sqrt(max(0.0, (n - 1) * (n * h - g * g)))
        step = n / (g + rad if g >= 0.0 else g - rad)
        x -= step
        if not (abs(step) > 2.0 * EPS * abs(x) and abs(step) > 8.0 * EPS):
            return x
    return np.nan


def test_predicted_stop_gives_the_extremes_of_a_run_to_a_negligible_step():
    # the kernel stops a chain where the next step is predicted (cubic rate) to be below
    # round-off; the chain run on until the step itself is that small must land within a few ε
    # of it (T scaled to ‖T‖ ~ 1 as _sym_eig_extremes does: 4 ε absolute, λ_max 4 ε relative)
    rng = np.random.default_rng(23)
    fam = _family(rng, 300)
    mats = np.concatenate([fam["random M Mᵀ"], fam["spread spectrum"], fam["near-singular"]])
    z = np.empty((6, 6))
    d = np.empty(6)
    e = np.empty(6)
    checked = 0
    for b in mats:
        z[:] = b
        _tridiagonalise(z, d, e)
        s = 2.0 ** -np.frexp(np.abs(np.concatenate([d, e])).max())[1]
        ds, e2 = d * s, (e * s) ** 2
        upper = np.max(d + np.abs(e) + np.abs(np.r_[0.0, e[:5]])) * s
        lo, hi, ok = _laguerre_extremes(ds, e2, upper, 12)
        if not ok or lo == 0.0:
            continue
        checked += 1
        assert abs(lo - _laguerre_to_a_negligible_step(ds, e2, 0.0)) <= 4 * EPS
        assert abs(hi - _laguerre_to_a_negligible_step(ds, e2, upper)) <= 4 * EPS * hi
    assert checked >= 0.9 * len(mats) - len(fam["near-singular"])


# -- 1/κ of several poses at once (hunt_kernel._lane_flush) ----------------------------------------


@njit(cache=False)
def _lanes_against_scalar(S, R, T, lc, counts):
    """1/κ of each pose's rows (S, R, T) by _inv_kappa alone and by the lanes, flushed after
    counts[k] poses in turn (a partial flush included); both arrays returned."""
    n = S.shape[0]
    alone = np.empty(n)
    together = np.full(n, -1.0)
    m = np.empty((6, 6)); b = np.empty((6, 6)); wd = np.empty(6); we = np.empty(6)  # noqa: E702
    sv = np.empty((6, 3)); rv = np.empty((6, 3)); tr = np.empty(6)  # noqa: E702
    for p in range(n):
        sv[:, :] = S[p]
        rv[:, :] = R[p]
        tr[:] = T[p]
        alone[p] = hk._inv_kappa(lc, sv, rv, tr, m, b, wd, we)
    lanes = hk._lane_arrays()
    nl = 0
    k = 0
    for p in range(n):
        nl = hk._lane_put(lanes, nl, p, S[p], R[p], T[p])
        if nl == counts[k % counts.size]:
            nl = hk._lane_flush(lanes, nl, lc, together, m, b, wd, we)
            k += 1
    if nl:
        hk._lane_flush(lanes, nl, lc, together, m, b, wd, we)
    return alone, together


def test_poses_in_lanes_give_each_pose_its_own_inverse_condition_number_bit_for_bit():
    """The lanes run _inv_kappa's operations in its order, pose by pose: the same 1/κ to the bit,
    on rows of every kind, the marked ones (a row the reduction would scale: tiny or huge entries)
    recomputed alone, and whatever the number of poses in a flush."""
    rng = np.random.default_rng(7)
    n = 600
    S = rng.standard_normal((n, 6, 3)) * 100.0
    R = rng.standard_normal((n, 6, 3)) * 80.0
    T = rng.uniform(2e3, 8e3, (n, 6)) * rng.choice([-1.0, 1.0], (n, 6))
    S[100:150] *= 1e-90  # h below 1e-150: the scaled-row branch
    S[150:200] *= 1e80  # and above 1e150
    S[200:210, 2, 1] = np.nan  # not a number: 1/κ = 0
    T[210:220, 3] = 0.0  # a division by zero: an infinite row
    S[220:230] = S[220:221]  # equal poses side by side
    R[230:240] = 0.0  # r = 0: M has rank 3, λ_min = 0
    counts = np.array([8, 3, 1, 8, 5, 8, 7, 2])
    alone, together = _lanes_against_scalar(S, R, T, 0.01, counts)
    assert np.all(together >= 0.0)  # every pose was flushed
    assert np.array_equal(alone, together)  # bit for bit, NaN-free (0 where not finite)
    assert np.all(alone[200:220] == 0.0)
    # rank 3: λ_min is round-off, at most a few ε‖B‖, so 1/κ ≤ ~sqrt(ε) ≈ 1.5e-8
    assert alone[230:240].max() < 1e-7
    assert 0.0 < alone[100:200].min()  # the scaled rows still have a condition number


def test_platform_poses_in_lanes_match_the_scalar_routine_at_every_pose():
    """On real designs (G, whose symmetric poses split the tridiagonal, and designs around it) the
    kernel's per-pose 1/κ equal _inv_kappa's, recomputed here pose by pose from the same closure."""
    from penalopt.mechanisms.base import AssemblySettings
    from penalopt.mechanisms.hunt import HuntPlatform

    plat = HuntPlatform("gdi", AssemblySettings(eps={"det": 1e-3}))
    ws = plat.workspace
    g = np.array([300.0, 200, 200, 100, 100, 50, 10, 10, 10, 0.01])
    rng = np.random.default_rng(3)
    designs = np.vstack([g, g * (1.0 + 0.03 * rng.standard_normal((5, g.size)))])
    for dz in designs:
        kappa_lanes, kappa_alone = _per_pose_both_ways(dz, ws.offsets, ws.rotations, ws.order, ws.parent,
                                                       int(plat.settings.iter_max), float(plat.settings.nr_tol))
        assert np.array_equal(kappa_lanes, kappa_alone)
        assert np.count_nonzero(kappa_alone) > 1000  # the designs close at (nearly) every pose


@njit(cache=False)
def _per_pose_both_ways(dz, offsets, rotations, order, parent, iter_max, tol):
    npose = offsets.shape[0]
    ax, ux, wx, pv, pj, cphi, sphi, conv, det_norm, inv_kappa, iters, cf_margin = hk._design_arrays(dz, npose)
    home = order[0]
    hk._poses(0, npose, order, home, dz, ax, ux, wx, pv, pj, offsets, rotations, parent, cphi, sphi, True, iter_max,
              tol, 1e-3, True, conv, det_norm, inv_kappa, iters, cf_margin, 0)
    alone = np.zeros(npose)
    m = np.empty((6, 6)); b = np.empty((6, 6)); wd = np.empty(6); we = np.empty(6)  # noqa: E702
    sv = np.empty((6, 3)); rv = np.empty((6, 3)); tr = np.empty(6)  # noqa: E702
    for oi in range(npose):
        q = order[oi]
        ok = hk._pose(q, q == home, dz, ax, ux, wx, pv, pj, offsets, rotations, parent, cphi, sphi, True, iter_max,
                      tol, conv, det_norm, iters, cf_margin, b, wd, we, sv, rv, tr)
        if ok:
            alone[q] = hk._inv_kappa(dz[9], sv, rv, tr, m, b, wd, we)
    lanes = np.where(conv, inv_kappa, 0.0)
    return lanes, alone
