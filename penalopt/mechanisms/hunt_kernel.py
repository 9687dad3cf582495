"""Compiled evaluation of Hunt-platform designs: closure, conditioning and 1/κ per pose.

The same algorithm as the numpy path of hunt.py (Newton–Raphson continued from
the home pose ring by ring, the knee-out closed form as its seed, the
normalised |det J_v| test, κ of the normalised inverse Jacobian), fused into one
loop per design so that no (designs × poses × legs × 3) temporaries are built.
Designs run in parallel threads (numba prange); a single design (the simplex's
trial points, a border search's steps) has its poses shared among the threads
instead, whole subtrees of the continuation tree each (evaluate_design_split).
Each pose's arithmetic is the same either way, so results do not depend on the
thread count, bit for bit.

Per pose the six legs' Newton–Raphson updates run in lockstep (_close_legs_in_lockstep:
one round updates every unfinished leg, so the six dependency chains overlap; each leg's
iterates, count and verdict are bit for bit those of a leg solved alone).

κ comes from the extreme eigenvalues of the symmetric 6×6 matrix M Mᵀ: κ = sqrt(λ_max/λ_min)
(_sym_eig_extremes, engine/linalg.py: Householder tridiagonalisation, then Laguerre's method from both ends of
the spectrum, the root-free QL iteration where the tridiagonal splits or the extremes are
clustered). The sweep gathers eight solved poses at a time and reduces their matrices side
by side (_lane_flush), the same operations per pose, so that the CPU overlaps eight chains. Squaring loses digits only where κ is huge (above ~1e7), where 1/κ contributes
nothing visible to the GDI; tests hold the result to the SVD of the numpy path within 1e-9
(absolute, in %), and the eigenvalues to LAPACK's within a few ε‖M Mᵀ‖.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..engine import threads
from ..engine.linalg import LANES, cos_sin, householder_row, lane_householder_row, tridiagonal_extremes

LAYER = threads.LAYER  # chosen when engine.threads is imported, before any kernel is launched
forked = threads.forked


# failure codes per design (first failing pose, in pose index order)
OK, NR_FAIL, DET_FAIL = 0, 1, 2


@njit(cache=True, nogil=True, error_model="numpy")
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


# the extreme eigenvalues of B (engine/linalg.py, shared with the engine's dexterity index); the
# 6×6 reduction is unrolled here (each Householder row inlined with its index a constant)


@njit(cache=True, nogil=True, error_model="numpy")
def _tridiagonalise(z, d, e):
    """linalg.tridiagonalise for the 6×6 z, its five Householder rows unrolled."""
    n = 6
    householder_row(z, e, 5)
    householder_row(z, e, 4)
    householder_row(z, e, 3)
    householder_row(z, e, 2)
    householder_row(z, e, 1)
    for i in range(n):
        d[i] = z[i, i]
    for i in range(1, n):
        e[i - 1] = e[i]
    e[n - 1] = 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def _sym_eig_extremes(z, d, e):
    """linalg.sym_extremes of the 6×6 z (overwritten; d, e work arrays)."""
    _tridiagonalise(z, d, e)
    return tridiagonal_extremes(d, e)


@njit(cache=True, nogil=True, error_model="numpy")
def _geometry(dz, theta, side, ax, ux, wx, pv, pj):
    """Leg geometry of one design: actuator axes e, crank-plane basis û, ŵ, pivots A, joints p."""
    rb, rp, hh = dz[3], dz[4], dz[5]
    alpha, beta, psi = math.radians(dz[6]), math.radians(dz[7]), math.radians(dz[8])
    for i in range(6):
        th, j = theta[i], side[i]
        r0, r1 = math.cos(th), math.sin(th)
        t0, t1 = -math.sin(th), math.cos(th)
        pv[i, 0] = rb * r0 + j * hh / 2 * t0
        pv[i, 1] = rb * r1 + j * hh / 2 * t1
        pv[i, 2] = 0.0
        ca, sa = math.cos(j * alpha), math.sin(j * alpha)
        n0, n1 = ca * t0 - sa * r0, ca * t1 - sa * r1
        cb, sb = math.cos(j * beta), math.sin(j * beta)
        e0, e1, e2 = cb * n0, cb * n1, -sb
        ne = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        e0, e1, e2 = e0 / ne, e1 / ne, e2 / ne
        ax[i, 0], ax[i, 1], ax[i, 2] = e0, e1, e2
        u0, u1, u2 = _cross(e0, e1, e2, 0.0, 0.0, 1.0)
        nu = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        u0, u1, u2 = u0 / nu, u1 / nu, u2 / nu
        ux[i, 0], ux[i, 1], ux[i, 2] = u0, u1, u2
        w0, w1, w2 = _cross(e0, e1, e2, u0, u1, u2)
        wx[i, 0], wx[i, 1], wx[i, 2] = w0, w1, w2
        g = th + j * (math.pi / 3 - psi)
        pj[i, 0], pj[i, 1], pj[i, 2] = rp * math.cos(g), rp * math.sin(g), 0.0


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _cos2_transmission(kk, rho, ls2):
    """cos²γ of a leg at its closed-form root, (ρ² − k²)/LS²; negative (−∞ if not finite) where it cannot close."""
    tau2 = (rho - kk) * (rho + kk) / ls2
    return tau2 if math.isfinite(tau2) else -math.inf


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _leg_reach(q, i, zc, li, ls2, rot, pj, pv, ux, wx, offsets):
    """Leg i at pose q: r = R p_i, d = P_i − A_i, its crank-plane components (du, dw), ρ = |(du, dw)|
    and k = (|d|² + LI² − LS²)/(2 LI): the leg closes where |k| ≤ ρ."""
    r0 = rot[0, 0] * pj[i, 0] + rot[0, 1] * pj[i, 1] + rot[0, 2] * pj[i, 2]
    r1 = rot[1, 0] * pj[i, 0] + rot[1, 1] * pj[i, 1] + rot[1, 2] * pj[i, 2]
    r2 = rot[2, 0] * pj[i, 0] + rot[2, 1] * pj[i, 1] + rot[2, 2] * pj[i, 2]
    d0 = offsets[q, 0] + r0 - pv[i, 0]
    d1 = offsets[q, 1] + r1 - pv[i, 1]
    d2 = zc + offsets[q, 2] + r2 - pv[i, 2]
    du = d0 * ux[i, 0] + d1 * ux[i, 1] + d2 * ux[i, 2]
    dw = d0 * wx[i, 0] + d1 * wx[i, 1] + d2 * wx[i, 2]
    kk = (d0 * d0 + d1 * d1 + d2 * d2 + li * li - ls2) / (2 * li)
    rho = math.sqrt(du * du + dw * dw)
    if not math.isfinite(rho):
        rho = math.hypot(du, dw)
    return r0, r1, r2, d0, d1, d2, du, dw, kk, rho


# a leg's state during the closure of a pose (see _close_legs_in_lockstep)
_ACTIVE, _CLOSED, _FAILED = 0.0, 1.0, 2.0


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _close_legs_in_lockstep(leg, count, state, li, ls2, iter_max, tol):
    """Newton–Raphson on the six legs' closure equations (eq. (11); J_v is diagonal, so each leg
    is a scalar equation) in lockstep: one update of every unfinished leg per round, so that the
    CPU overlaps six independent dependency chains instead of running them one after another.
    Each leg does exactly what it would alone (same operations in the same order: bit-identical
    iterates and counts); a finished leg is frozen. leg[i] = (k, ρ, cos a, sin a, cos x, sin x)
    with (cos x, sin x) the start, overwritten by the root; count[i] its updates; state[i] becomes
    _CLOSED (|h| ≤ tol within iter_max updates) or _FAILED."""
    h_scale = 2.0 * li / ls2
    for _round in range(iter_max + 1):
        busy = False
        for i in range(6):
            if state[i] != _ACTIVE:
                continue
            kk, rho, cx, sx = leg[i, 0], leg[i, 1], leg[i, 4], leg[i, 5]
            it = count[i]
            h = h_scale * (kk - rho * cx)
            if not math.isfinite(h):
                state[i] = _FAILED
                continue
            if abs(h) <= tol:
                state[i] = _CLOSED if it < iter_max else _FAILED
                continue
            if it >= iter_max:
                state[i] = _FAILED
                continue
            step = (kk - rho * cx) / (rho * sx)
            if not math.isfinite(step):
                state[i] = _FAILED
                continue
            cs, ss = cos_sin(step)
            leg[i, 4], leg[i, 5] = cx * cs + sx * ss, sx * cs - cx * ss
            count[i] = it + 1.0
            busy = True
        if not busy:
            return


@njit(cache=True, nogil=True, error_model="numpy")
def _pose(q, home, dz, ax, ux, wx, pv, pj, offsets, rotations, parent, cphi, sphi, use_newton, iter_max, tol,
          conv, det_norm, iters, cf_margin, b, wd, we, sv, rv, tr):
    """Close the six legs at pose q (NR from the parent's solution, or the closed form at home),
    then the normalised det J_v there. Writes cos/sin φ[q] and the pose arrays, and leaves the
    rows 1/κ is computed from in sv (s_i), rv (r_i) and tr (s_i·(e_i×c_i)); returns whether
    every leg closed.

    Each leg is solved in its crank plane: with d = P − A, (du, dw) its components on û, ŵ,
    ρ = |(du, dw)|, φ = a + x and a = atan2(dw, du), the closure residual of eq. (11) is
    h = 2·LI·(k − ρ cos x)/LS² with k = (|d|² + LI² − LS²)/(2 LI), so the Newton update of φ
    is x ← x − (k/ρ − cos x)/sin x: the same iterates as the 3-D residual, carried as (cos x,
    sin x) so that no angle (atan2, acos) is ever formed. The transmission term follows as
    s·(e×c) = −LI·ρ·sin x, and |cos γ| = ρ|sin x|/|s|.
    """
    zc, li, ls = dz[0], dz[1], dz[2]
    ls2 = ls * ls
    rot = rotations[q]
    tau_prod = 1.0  # ∏ cos²γ of the knee-out closed form, negated if a leg cannot close
    closes_cf = True
    pq = parent[q]
    # the six legs' state in the work arrays the value fills later: leg[i] = (k, ρ, cos a, sin a,
    # cos x, sin x), count[i] = updates so far, state[i] = _ACTIVE, _CLOSED or _FAILED
    leg, count, state = b, wd, we
    for i in range(6):
        r0, r1, r2, d0, d1, d2, du, dw, kk, rho = _leg_reach(q, i, zc, li, ls2, rot, pj, pv, ux, wx, offsets)
        if rho > 0:
            ca, sa = du / rho, dw / rho
            ratio = kk / rho
        else:
            ca, sa = math.nan, math.nan
            ratio = math.inf
        # its squared transmission cos²γ = ρ² sin²x / LS² = (ρ² − k²)/LS²: smooth in the design, and
        # negative by the reach missed where the leg cannot close (a margin that crosses zero there)
        tau2 = _cos2_transmission(kk, rho, ls2)
        closes_cf = closes_cf and tau2 >= 0.0
        tau_prod *= abs(tau2)
        if use_newton and not home:  # NR from the parent's solution
            cp, sp = cphi[pq, i], sphi[pq, i]
            cx = cp * ca + sp * sa
            sx = sp * ca - cp * sa
        else:  # the knee-out closed form: cos x = k/ρ, sin x ≥ 0 (x = acos(k/ρ), clipped to [0, π])
            cx = min(1.0, max(-1.0, ratio))
            sx = math.sqrt(1.0 - cx * cx)
        if not use_newton:
            state[i] = _CLOSED if abs(ratio) <= 1.0 else _FAILED
        else:
            state[i] = _ACTIVE
        count[i] = 0.0
        leg[i, 0], leg[i, 1], leg[i, 2], leg[i, 3], leg[i, 4], leg[i, 5] = kk, rho, ca, sa, cx, sx
        sv[i, 0], sv[i, 1], sv[i, 2] = d0, d1, d2  # d = P − A for now; s = d − c below
        rv[i, 0], rv[i, 1], rv[i, 2] = r0, r1, r2
    if use_newton:
        _close_legs_in_lockstep(leg, count, state, li, ls2, iter_max, tol)
    ok_pose = True
    dprod = 1.0
    worst = 0
    for i in range(6):
        rho, ca, sa, cx, sx = leg[i, 1], leg[i, 2], leg[i, 3], leg[i, 4], leg[i, 5]
        cf = cx * ca - sx * sa
        sf = sx * ca + cx * sa
        cphi[q, i] = cf
        sphi[q, i] = sf
        # the six legs form one NR system with a diagonal J_v: its count is the slowest leg's
        it = int(count[i])
        if it > worst:
            worst = it
        if state[i] != _CLOSED:
            ok_pose = False
        s0 = sv[i, 0] - li * (cf * ux[i, 0] + sf * wx[i, 0])
        s1 = sv[i, 1] - li * (cf * ux[i, 1] + sf * wx[i, 1])
        s2 = sv[i, 2] - li * (cf * ux[i, 2] + sf * wx[i, 2])
        t = -li * rho * sx  # s·(e×c)
        ns = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
        cosv = rho * abs(sx) / ns if ns > 0 else 0.0
        if not math.isfinite(cosv):
            cosv = 0.0
        dprod *= cosv  # normalised det J_v = ∏ |cos| of the transmission angles
        sv[i, 0], sv[i, 1], sv[i, 2] = s0, s1, s2
        tr[i] = t
    iters[q] = worst
    conv[q] = ok_pose
    det_norm[q] = dprod
    cf_margin[q] = tau_prod if closes_cf else -tau_prod
    return ok_pose


@njit(cache=True, nogil=True, error_model="numpy")
def _inv_kappa(lc, sv, rv, tr, m, b, wd, we):
    """1/κ at a solved pose from its rows s_i (sv), r_i (rv) and s_i·(e_i×c_i) (tr), one pose at a
    time (m, b, wd, we: work arrays); _lane_flush does the same for several poses at once."""
    # row i of A_inv·diag(1/LC ×3, 1 ×3): [s_i/LC, r_i × s_i] / (s_i·(e_i×c_i))
    for i in range(6):
        ti = tr[i]
        m[i, 0] = sv[i, 0] / (ti * lc)
        m[i, 1] = sv[i, 1] / (ti * lc)
        m[i, 2] = sv[i, 2] / (ti * lc)
        x0, x1, x2 = _cross(rv[i, 0], rv[i, 1], rv[i, 2], sv[i, 0], sv[i, 1], sv[i, 2])
        m[i, 3] = x0 / ti
        m[i, 4] = x1 / ti
        m[i, 5] = x2 / ti
    for a in range(6):
        for c in range(a, 6):
            acc = 0.0
            for k in range(6):
                acc += m[a, k] * m[c, k]
            b[a, c] = acc
            b[c, a] = acc
    lo, hi = _sym_eig_extremes(b, wd, we)
    return _ratio(lo, hi)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ratio(lo, hi):
    """1/κ = sqrt(λ_min/λ_max); 0 where that is not a finite number."""
    v = math.sqrt(lo / hi) if (hi > 0 and lo > 0 and math.isfinite(hi)) else 0.0
    return v if math.isfinite(v) else 0.0

# -- 1/κ of several poses at once ----------------------------------------------------------
# The poses of a design are solved one after another (each from its parent's solution), but
# 1/κ at a pose depends on that pose alone. So the solved rows of _LANES poses are gathered
# and M, M Mᵀ and its Householder reduction computed for all of them together, each step a
# loop over the poses innermost: the same operations in the same order as _inv_kappa for
# each pose (bit for bit its result), but _LANES independent dependency chains side by side
# where one pose alone is a chain of square roots, divisions and dot products, each waiting
# for the last; the CPU overlaps them. (The loops are fully unrolled, not put in SIMD
# registers: with the lane count read at run time LLVM vectorises them, and it was slower.)
# Each tridiagonal form is then finished alone (its Laguerre steps vary in number). A pose
# whose reduction would scale a row against under- or overflow is recomputed by _inv_kappa.
_LANES = LANES  # engine/linalg.py's: lane_householder_row is shared


@njit(cache=True, nogil=True, error_model="numpy")
def _lane_arrays():
    """Buffers of the gathered poses (rows s, r, t and pose indices) and the lanes' work arrays."""
    n = _LANES
    return (np.empty((6, 3, n)), np.empty((6, 3, n)), np.empty((6, n)), np.zeros(n, dtype=np.int64),
            np.empty((6, 6, n)), np.empty((6, 6, n)), np.empty((6, n)), np.empty((6, n)),
            np.empty((6, 3)), np.empty((6, 3)), np.empty(6))


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _lane_put(lanes, nl, q, sv, rv, tr):
    """Gather pose q's rows into lane nl; returns the number of lanes filled."""
    S, R, T, Q = lanes[0], lanes[1], lanes[2], lanes[3]
    for i in range(6):
        for k in range(3):
            S[i, k, nl] = sv[i, k]
            R[i, k, nl] = rv[i, k]
        T[i, nl] = tr[i]
    Q[nl] = q
    return nl + 1


@njit(cache=True, nogil=True, error_model="numpy")
def _lane_flush(lanes, nl, lc, inv_kappa, m, b, wd, we):
    """1/κ of the nl gathered poses into inv_kappa (see the comment above _LANES); returns 0 (the
    lanes are free again). w holds linalg.lane_householder_row's work rows, w[5] the marks."""
    S, R, T, Q, mm, z, e, w, sv, rv, tr = lanes
    n = _LANES
    for ln in range(nl, n):  # unused lanes: a copy of lane 0 (their results are dropped)
        for i in range(6):
            for k in range(3):
                S[i, k, ln] = S[i, k, 0]
                R[i, k, ln] = R[i, k, 0]
            T[i, ln] = T[i, 0]
    # M: rows [s_i/LC, r_i × s_i]/t_i, as in _inv_kappa
    for i in range(6):
        for ln in range(n):
            ti = T[i, ln]
            s0, s1, s2 = S[i, 0, ln], S[i, 1, ln], S[i, 2, ln]
            x0, x1, x2 = _cross(R[i, 0, ln], R[i, 1, ln], R[i, 2, ln], s0, s1, s2)
            mm[i, 0, ln] = s0 / (ti * lc)
            mm[i, 1, ln] = s1 / (ti * lc)
            mm[i, 2, ln] = s2 / (ti * lc)
            mm[i, 3, ln] = x0 / ti
            mm[i, 4, ln] = x1 / ti
            mm[i, 5, ln] = x2 / ti
    # B = M Mᵀ: its lower triangle and diagonal, all the reduction reads (a product's factors
    # commute exactly, so B[c, a] = Σ M[a, k] M[c, k] is _inv_kappa's b[c, a])
    for a in range(6):
        for c in range(a, 6):
            for ln in range(n):
                w[0, ln] = 0.0
            for k in range(6):
                for ln in range(n):
                    w[0, ln] += mm[a, k, ln] * mm[c, k, ln]
            for ln in range(n):
                z[c, a, ln] = w[0, ln]
    for ln in range(n):
        w[5, ln] = 0.0
    lane_householder_row(z, e, w, 5)
    lane_householder_row(z, e, w, 4)
    lane_householder_row(z, e, w, 3)
    lane_householder_row(z, e, w, 2)
    lane_householder_row(z, e, w, 1)
    # the tridiagonal forms, each finished alone (_tridiagonal_extremes: Laguerre's steps differ
    # in number from pose to pose, and a lane would wait for the slowest)
    for ln in range(nl):
        if w[5, ln] == 0.0:
            for i in range(6):
                wd[i] = z[i, i, ln]
            for i in range(1, 6):
                we[i - 1] = e[i, ln]
            we[5] = 0.0
            lo, hi = tridiagonal_extremes(wd, we)
            inv_kappa[Q[ln]] = _ratio(lo, hi)
        else:  # a row was to be scaled: this pose alone, by the scalar routine
            for i in range(6):
                for k in range(3):
                    sv[i, k] = S[i, k, ln]
                    rv[i, k] = R[i, k, ln]
                tr[i] = T[i, ln]
            inv_kappa[Q[ln]] = _inv_kappa(lc, sv, rv, tr, m, b, wd, we)
    return 0


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _fails(q, conv, det_norm, eps_det, stop_mode):
    """Whether pose q stops a sweep in this mode (see _poses; 2: any failing pose)."""
    return (stop_mode == 1 and not conv[q]) or (stop_mode == 2 and not (conv[q] and det_norm[q] >= eps_det))


@njit(cache=True, nogil=True, error_model="numpy")
def _poses(lo, hi, order, home, dz, ax, ux, wx, pv, pj, offsets, rotations, parent, cphi, sphi, use_newton, iter_max,
           tol, eps_det, need_value, conv, det_norm, inv_kappa, iters, cf_margin, stop_early):
    """Poses order[lo:hi] in sequence, with private work arrays; returns the index where it stopped.

    ``home`` is the home pose (solved from the closed form; every other pose from its parent's
    solution, which must already be in cphi/sphi). stop_early: 0 never, 1 at a pose where the
    loops do not close (the design then has no objective value), 2 at any failing pose
    (feasibility is all that is asked).
    """
    m = np.empty((6, 6))
    b = np.empty((6, 6))
    wd = np.empty(6)
    we = np.empty(6)
    sv = np.empty((6, 3))
    rv = np.empty((6, 3))
    tr = np.empty(6)
    lanes = _lane_arrays()
    nl = 0
    lc = dz[9]
    stop = hi
    for oi in range(lo, hi):
        q = order[oi]
        ok = _pose(q, q == home, dz, ax, ux, wx, pv, pj, offsets, rotations, parent, cphi, sphi, use_newton, iter_max,
                   tol, conv, det_norm, iters, cf_margin, b, wd, we, sv, rv, tr)
        if need_value and ok:
            nl = _lane_put(lanes, nl, q, sv, rv, tr)
            if nl == _LANES:
                nl = _lane_flush(lanes, nl, lc, inv_kappa, m, b, wd, we)
        if _fails(q, conv, det_norm, eps_det, stop_early):
            stop = oi + 1
            break
    if nl:
        _lane_flush(lanes, nl, lc, inv_kappa, m, b, wd, we)
    return stop


@njit(cache=True, nogil=True, error_model="numpy")
def _closed_form_least(dz, ux, wx, pv, pj, offsets, rotations):
    """(P, q): the least over all poses of P = ± ∏ cos²γ (see _margin_of) and the pose q where it
    is least (−1 if no pose gave a number), from the closed form alone: no Newton–Raphson, no
    continuation, so it is defined (and continuous in the design) even where the sweep stopped
    at a failing pose. About a tenth of a Newton–Raphson sweep."""
    zc, li, ls = dz[0], dz[1], dz[2]
    ls2 = ls * ls
    best = math.inf
    where = -1
    for q in range(offsets.shape[0]):
        v = _closed_form_pose(q, zc, li, ls2, ux, wx, pv, pj, offsets, rotations)
        if v < best:
            best = v
            where = q
    return best, where


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _closed_form_pose(q, zc, li, ls2, ux, wx, pv, pj, offsets, rotations):
    """P = ± ∏ cos²γ of the closed form at pose q (negative where a leg cannot close)."""
    rot = rotations[q]
    prod = 1.0
    closes = True
    for i in range(6):
        _r0, _r1, _r2, _d0, _d1, _d2, _du, _dw, kk, rho = _leg_reach(q, i, zc, li, ls2, rot, pj, pv, ux, wx, offsets)
        tau2 = _cos2_transmission(kk, rho, ls2)
        closes = closes and tau2 >= 0.0
        prod *= abs(tau2)
    return prod if closes else -prod


@njit(cache=True, nogil=True, error_model="numpy")
def _closed_form_margin(dz, ux, wx, pv, pj, offsets, rotations):
    """min over all poses of P = ± ∏ cos²γ (see _closed_form_least)."""
    return _closed_form_least(dz, ux, wx, pv, pj, offsets, rotations)[0]


@njit(parallel=True, cache=True, error_model="numpy")
def margin_designs(designs, offsets, rotations, eps_det):
    """Per design: (margin, pose) from the closed form alone, margin = _margin_of of the least P
    over the poses (the margin evaluate_designs reports, NaN for a non-finite design) and pose
    the one where P is least (−1 where none). No Newton–Raphson: the border search's cheap
    question, whose root is the border of det ≥ ε wherever the sweep converges."""
    n = designs.shape[0]
    margin = np.full(n, np.nan)
    pose = np.full(n, -1, dtype=np.int64)
    for d in prange(n):
        _margin_row(d, designs, offsets, rotations, eps_det, -1, margin, pose)
    return margin, pose


@njit(cache=True, nogil=True, error_model="numpy")
def margin_at_poses(designs, offsets, rotations, eps_det, at):
    """margin_designs' margin of pose at[d] alone for each design d (its P; the design's margin is
    the least of them), or of all poses where at[d] is not a pose. One pose is ~1/1000 of a design's
    work, so this runs in the calling thread: a parallel launch would cost more than the poses."""
    n = designs.shape[0]
    margin = np.full(n, np.nan)
    pose = np.full(n, -1, dtype=np.int64)
    for d in range(n):
        _margin_row(d, designs, offsets, rotations, eps_det, at[d], margin, pose)
    return margin, pose


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _margin_row(d, designs, offsets, rotations, eps_det, q, margin, pose):
    """margin[d], pose[d] of design d: of pose q alone, or of all poses where q is not a pose;
    left NaN and −1 for a design with a non-finite coordinate."""
    dz = designs[d]
    for k in range(dz.shape[0]):
        if not math.isfinite(dz[k]):
            return
    _ax, ux, wx, pv, pj = _leg_geometry(dz)
    if q >= 0 and q < offsets.shape[0]:
        p = _closed_form_pose(q, dz[0], dz[1], dz[2] * dz[2], ux, wx, pv, pj, offsets, rotations)
    else:
        p, q = _closed_form_least(dz, ux, wx, pv, pj, offsets, rotations)
    margin[d] = _margin_of(p, eps_det)
    pose[d] = q




@njit(cache=True, nogil=True, error_model="numpy")
def _margin_of(p, eps_det):
    """How far a pose (or a design: P the least over its poses) is inside the feasible set:
    P/ε² − 1 with P = ∏ cos²γ, cos²γ = (ρ² − k²)/LS² from the closed form (the same |cos γ| on either branch of a leg), P < 0 where a leg cannot
    close. Squared, it is smooth where a leg nears its reach (det_norm itself goes as the square
    root of the distance there), so a secant on it converges fast near the border; its sign is
    that of det_norm − ε wherever Newton–Raphson converged (to the NR tolerance). (A logarithm
    or a root of P was tried: more steps over the GA's first generation.)"""
    e2 = eps_det * eps_det
    return p / e2 - 1.0


@njit(cache=True, nogil=True, error_model="numpy")
def _summarise(d, designs, order, conv, det_norm, inv_kappa, iters, eps_det, need_value,
               feasible, code, fail_pose, total_iter, det_min, assembled, gdi, margin, cf_margin):
    npose = conv.size
    ok_all = True
    all_conv = True
    dmin = np.inf
    for oi in range(npose):
        q = order[oi]
        total_iter[d] += iters[q]
        if not conv[q]:
            all_conv = False
        if det_norm[q] < dmin:
            dmin = det_norm[q]
        if ok_all and not (conv[q] and det_norm[q] >= eps_det):
            ok_all = False
            fail_pose[d] = q
            code[d] = NR_FAIL if not conv[q] else DET_FAIL
    finite = True
    for k in range(designs.shape[1]):
        if not math.isfinite(designs[d, k]):
            finite = False
    feasible[d] = ok_all and finite
    if finite:
        cmin = np.inf
        for q in range(npose):
            if cf_margin[q] < cmin:
                cmin = cf_margin[q]
        margin[d] = _margin_of(cmin, eps_det)
    assembled[d] = all_conv
    if all_conv:
        det_min[d] = dmin
        if need_value:
            acc = 0.0
            for q in range(npose):
                acc += inv_kappa[q]
            gdi[d] = 100.0 * acc / npose


@njit(cache=True, nogil=True, error_model="numpy")
def _leg_geometry(dz):
    """One design's leg geometry (see _geometry): axes e, crank-plane basis û, ŵ, pivots A, joints p."""
    theta = np.empty(6)  # base angle θ_i and side j = ±1 of each actuator: three pairs, 120° apart
    side = np.empty(6)
    for k in range(3):
        for jj in range(2):
            theta[2 * k + jj] = math.radians(120.0 * k)
            side[2 * k + jj] = 1.0 if jj == 0 else -1.0
    ax = np.empty((6, 3)); ux = np.empty((6, 3)); wx = np.empty((6, 3))  # noqa: E702
    pv = np.empty((6, 3)); pj = np.empty((6, 3))  # noqa: E702
    _geometry(dz, theta, side, ax, ux, wx, pv, pj)
    return ax, ux, wx, pv, pj


@njit(cache=True, nogil=True, error_model="numpy")
def _design_arrays(dz, npose):
    """One design's leg geometry and its per-pose work arrays."""
    ax, ux, wx, pv, pj = _leg_geometry(dz)
    return (ax, ux, wx, pv, pj, np.empty((npose, 6)), np.empty((npose, 6)), np.zeros(npose, dtype=np.bool_),
            np.zeros(npose), np.zeros(npose), np.zeros(npose, dtype=np.int64), np.zeros(npose))


@njit(cache=True, nogil=True, error_model="numpy")
def _outputs(n):
    feasible = np.zeros(n, dtype=np.bool_)
    assembled = np.zeros(n, dtype=np.bool_)
    code = np.zeros(n, dtype=np.int64)
    fail_pose = np.full(n, -1, dtype=np.int64)
    total_iter = np.zeros(n, dtype=np.int64)
    det_min = np.full(n, np.nan)
    gdi = np.full(n, np.nan)
    margin = np.full(n, np.nan)
    return feasible, code, fail_pose, total_iter, det_min, assembled, gdi, margin


@njit(cache=True, nogil=True, error_model="numpy")
def _probe_first(d, pr, home, dz, ax, ux, wx, pv, pj, offsets, rotations, parent, cphi, sphi, use_newton, iter_max,
                 tol, eps_det, conv, det_norm, inv_kappa, iters, cf_margin, code, fail_pose, total_iter, margin):
    """Pose ``pr`` first, continued along its own chain of parents from home; True if it fails
    (the design's outputs are then written and nothing else needs solving)."""
    npose = offsets.shape[0]
    chain = np.empty(npose, dtype=np.int64)
    depth = 0
    q = pr
    while q != home and depth < npose:
        chain[depth] = q
        depth += 1
        q = parent[q]
    chain[depth] = home
    path = chain[: depth + 1][::-1].copy()
    done = _poses(0, depth + 1, path, home, dz, ax, ux, wx, pv, pj, offsets, rotations, parent, cphi, sphi,
                  use_newton, iter_max, tol, eps_det, False, conv, det_norm, inv_kappa, iters, cf_margin, 2)
    if done <= depth or _fails(pr, conv, det_norm, eps_det, 2):
        q = path[done - 1]
        fail_pose[d] = q
        code[d] = NR_FAIL if not conv[q] else DET_FAIL
        margin[d] = _margin_of(_closed_form_margin(dz, ux, wx, pv, pj, offsets, rotations), eps_det)
        for oi in range(done):
            total_iter[d] += iters[path[oi]]
        return True
    return False


@njit(cache=True, nogil=True, error_model="numpy")
def _stopped(d, done, order, dz, ux, wx, pv, pj, offsets, rotations, conv, det_norm, iters, eps_det,
             code, fail_pose, total_iter, margin):
    """Outputs of a design whose sweep stopped at order[done − 1], a failing pose: infeasible."""
    for oi in range(done):
        q = order[oi]
        total_iter[d] += iters[q]
        if fail_pose[d] < 0 and _fails(q, conv, det_norm, eps_det, 2):
            fail_pose[d] = q
            code[d] = NR_FAIL if not conv[q] else DET_FAIL
    margin[d] = _margin_of(_closed_form_margin(dz, ux, wx, pv, pj, offsets, rotations), eps_det)


@njit(parallel=True, cache=True, error_model="numpy")
def evaluate_designs(designs, offsets, rotations, order, parent, use_newton, iter_max, tol, eps_det, need_value,
                     probe):
    """Per design: (feasible, fail_code, fail_pose, nr_iterations, min det_norm, assembled, gdi %, margin).

    Threads share out the designs (a single design goes to ``evaluate_design_split``
    instead). A design stops at its first pose where the loops do not close, or,
    without ``need_value``, at any failing pose.

    ``probe[d] ≥ 0`` (feasibility only): pose probe[d] is tested first, continued along its
    own chain of parents from the home pose (the same Newton–Raphson path, hence the same
    root as in the full sweep); if it fails, the design is infeasible and its other poses
    are not solved. The margin (see _margin_of) is that of the least P over all poses, from
    the closed form where the sweep stopped early: a continuous measure whose sign is
    feasibility, for the penalty's border search.
    """
    n = designs.shape[0]
    npose = offsets.shape[0]
    feasible, code, fail_pose, total_iter, det_min, assembled, gdi, margin = _outputs(n)
    home = order[0]
    for d in prange(n):
        dz = designs[d]
        ax, ux, wx, pv, pj, cphi, sphi, conv, det_norm, inv_kappa, iters, cf_margin = _design_arrays(dz, npose)
        pr = probe[d]
        if not need_value and pr >= 0 and pr < npose:
            if _probe_first(d, pr, home, dz, ax, ux, wx, pv, pj, offsets, rotations, parent, cphi, sphi, use_newton,
                            iter_max, tol, eps_det, conv, det_norm, inv_kappa, iters, cf_margin, code, fail_pose,
                            total_iter, margin):
                continue
        done = _poses(0, npose, order, home, dz, ax, ux, wx, pv, pj, offsets, rotations, parent, cphi, sphi,
                      use_newton, iter_max, tol, eps_det, need_value, conv, det_norm, inv_kappa, iters, cf_margin,
                      1 if need_value else 2)
        if done < npose:
            _stopped(d, done, order, dz, ux, wx, pv, pj, offsets, rotations, conv, det_norm, iters, eps_det,
                     code, fail_pose, total_iter, margin)
            continue
        _summarise(d, designs, order, conv, det_norm, inv_kappa, iters, eps_det, need_value,
                   feasible, code, fail_pose, total_iter, det_min, assembled, gdi, margin, cf_margin)
    return feasible, code, fail_pose, total_iter, det_min, assembled, gdi, margin


@njit(parallel=True, cache=True, error_model="numpy")
def evaluate_design_split(designs, offsets, rotations, order, parent, split, split_len, use_newton, iter_max, tol,
                          eps_det, need_value, probe):
    """``evaluate_designs`` for a single design, its poses shared among threads (engine.tree.split_subtrees).

    The home pose is solved first; then each thread sweeps its own subtrees of the continuation
    tree, in the global order, and stops at its own first failing pose. Every pose is computed
    exactly as in the sequential sweep (from the same parent solution), and the design's verdict
    is taken at the first failing pose in the global order (the least of the threads' stops: each
    thread has solved all its poses before its stop), with the iteration count summed over the
    poses the sequential sweep would have solved. So the outputs are bit for bit those of
    ``evaluate_designs``, whatever the number of threads.
    """
    npose = offsets.shape[0]
    feasible, code, fail_pose, total_iter, det_min, assembled, gdi, margin = _outputs(1)
    home = order[0]
    dz = designs[0]
    ax, ux, wx, pv, pj, cphi, sphi, conv, det_norm, inv_kappa, iters, cf_margin = _design_arrays(dz, npose)
    stop_mode = 1 if need_value else 2
    pr = probe[0]
    if not need_value and pr >= 0 and pr < npose:
        if _probe_first(0, pr, home, dz, ax, ux, wx, pv, pj, offsets, rotations, parent, cphi, sphi, use_newton,
                        iter_max, tol, eps_det, conv, det_norm, inv_kappa, iters, cf_margin, code, fail_pose,
                        total_iter, margin):
            return feasible, code, fail_pose, total_iter, det_min, assembled, gdi, margin
    _poses(0, 1, order, home, dz, ax, ux, wx, pv, pj, offsets, rotations, parent, cphi, sphi, use_newton,
           iter_max, tol, eps_det, need_value, conv, det_norm, inv_kappa, iters, cf_margin, stop_mode)
    done = 1
    if not _fails(home, conv, det_norm, eps_det, stop_mode):
        position = np.empty(npose, dtype=np.int64)  # of each pose in the global order
        for oi in range(npose):
            position[order[oi]] = oi
        parts = split.shape[0]
        stops = np.full(parts, npose, dtype=np.int64)
        for k in prange(parts):
            m = split_len[k]
            got = _poses(0, m, split[k], home, dz, ax, ux, wx, pv, pj, offsets, rotations, parent, cphi, sphi,
                         use_newton, iter_max, tol, eps_det, need_value, conv, det_norm, inv_kappa, iters, cf_margin,
                         stop_mode)
            if got < m or (got == m and m > 0 and _fails(split[k, m - 1], conv, det_norm, eps_det, stop_mode)):
                stops[k] = position[split[k, got - 1]] + 1
        done = npose
        for k in range(parts):
            if stops[k] < done:
                done = stops[k]
    if done < npose:
        _stopped(0, done, order, dz, ux, wx, pv, pj, offsets, rotations, conv, det_norm, iters, eps_det,
                 code, fail_pose, total_iter, margin)
    else:
        _summarise(0, designs, order, conv, det_norm, inv_kappa, iters, eps_det, need_value,
                   feasible, code, fail_pose, total_iter, det_min, assembled, gdi, margin, cf_margin)
    return feasible, code, fail_pose, total_iter, det_min, assembled, gdi, margin


_SERIAL: dict = {}


def serial(kernel):
    """The same kernel compiled without threads (prange runs as range): identical outputs, for
    forked children (``forked``). Compiled on first use in the process, not cached on disk
    (numba's cache would file it under the same name as the threaded kernel)."""
    if kernel.__name__ not in _SERIAL:
        _SERIAL[kernel.__name__] = njit(error_model="numpy")(kernel.py_func)
    return _SERIAL[kernel.__name__]
