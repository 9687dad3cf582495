"""The engine's compiled continuation, one copy per mechanism (see build.py).

This file is a template: ``build.compile_mechanism`` copies it, under a name derived from the
mechanism's functions, and loads the copy with the mechanism's compiled functions bound to the
``user_*`` names before the module body runs, so that numba compiles them into the kernel
(globals are compile-time constants to numba) and its disk cache keys the result to that
file. The template is never imported as it stands.

Per design, over the configuration tree in breadth-first order: the initial guess at the
root, the predictor from the parent elsewhere (eq. 8: v ≈ v_parent + B_vu Δu,
B_vu = −J_v⁻¹ J_u), Newton–Raphson on h / scale (eq. 11: v ← v − J_v⁻¹ h, converged when
max |h / scale| ≤ tol after fewer than iter_max updates), the conditioning test, the checks
(margins, ≥ 0 passes), the path checks (running integrals along the tree, ≥ 0 passes), the
first failure in tree order and the objective's reductions. No exceptions: a non-finite number
fails the test that reads it.
"""

import math

import numpy as np
from numba import njit, prange

from penalopt.engine.borrow import borrowed
from penalopt.engine.linalg import (GRAM_FLOOR, JIT, MEAN_FLOOR, PARTITIONED, conditioning, inverse_condition_in,
                                    is_diagonal, lane_arrays, lane_flush, lane_put, sign, solve)

# the engine's option slots in the settings array S (float64, built by EngineMechanism)
S_ITER_MAX, S_TOL, S_MODE, S_EPS, S_NEED_VALUE = 0, 1, 2, 3, 4
# the dexterity indices (engine/workspace.py): on or off, the region (0 required: every
# configuration must close; 1 candidate: a failing configuration and its subtree are only outside
# the region), the 1/κ threshold of workspace_fraction, the objective slots that receive the GDI,
# the worst 1/κ and the fraction (−1: none), the design parameter holding the characteristic
# length (−1: none) and its power, the least 1/κ a configuration needs (the dexterity test, a
# part of conditioning: 1/κ ≥ ε), then one column weight per input coordinate and, per input
# coordinate, whether the parameter's power multiplies its weight (the angular columns)
S_INDEX, S_REGION, S_THRESHOLD, S_SLOT_GDI, S_SLOT_WORST, S_SLOT_FRACTION = 5, 6, 7, 8, 9, 10
S_L_PARAM, S_L_POWER, S_IK_EPS, S_WEIGHTS = 11, 12, 13, 14
S_PREPARED = -1  # the last slot: the length of prepare's numbers (0: none)
S_INPUTS = -2  # the number k of input coordinates; a row of U holds them, then configuration_data's numbers
S_CARRIED = -3  # how many numbers the mechanism carries beside v (its own step keeps them in step with v)
S_DIAGONAL = -4  # 1: J_v is diagonal by construction (each equation its own unknown), its other entries unread
# failure codes per design; a check j fails with CHECK + j
OK, NON_FINITE, CONSTRAINT, NR, CONDITIONING, DEXTERITY, CHECK = 0, 1, 2, 3, 4, 5, 6
# reducers of the per-configuration quantities (INTEGRAL: trapezoidal rule along the tree's edges)
SUM, MEAN, MIN, MAX, INTEGRAL = 0, 1, 2, 3, 4

@njit(**JIT)
def _central_differences(p, u, v, c, out, wrt_u):  # pragma: no cover - compiled
    """∂h/∂v (or ∂h/∂u with wrt_u) by central differences, step 6e-6·max(1, |x_j|) (about the
    cube root of ε, the numpy protocol's rule)."""
    m, q = out.shape
    hp = np.empty(m)
    hm = np.empty(m)
    x = u.copy() if wrt_u else v.copy()
    for j in range(q):
        x0 = x[j]
        step = 6e-6 * max(1.0, abs(x0))
        x[j] = x0 + step
        if wrt_u:
            user_residual(p, x, v, c, hp)  # noqa: F821
        else:
            user_residual(p, u, x, c, hp)  # noqa: F821
        x[j] = x0 - step
        if wrt_u:
            user_residual(p, x, v, c, hm)  # noqa: F821
        else:
            user_residual(p, u, x, c, hm)  # noqa: F821
        x[j] = x0
        for r in range(m):
            out[r, j] = (hp[r] - hm[r]) / (2.0 * step)


@njit(**JIT)
def _fd_jac_v(p, u, v, c, out):  # pragma: no cover - compiled
    _central_differences(p, u, v, c, out, False)


@njit(**JIT)
def _fd_jac_u(p, u, v, c, out):  # pragma: no cover - compiled
    _central_differences(p, u, v, c, out, True)


@njit(**JIT)
def _unit_scale(p, c, out):  # pragma: no cover - compiled
    out[:] = 1.0


@njit(**JIT)
def _nothing(p, c, out):  # pragma: no cover - compiled
    pass


@njit(**JIT)
def _no_jacobians(p, u, v, c, h, jv, ju):  # pragma: no cover - compiled
    pass


@njit(**JIT)
def _no_checks(p, u, v, jv, ju, c, out):  # pragma: no cover - compiled
    pass


@njit(**JIT)
def _no_conditioning_measure(p, u, v, jv, ju, c):  # pragma: no cover - compiled
    return np.nan  # never called: without the mechanism's own, partitioned conditioning is |det J_v|


@njit(**JIT)
def _no_assembly_margin(p, u, c):  # pragma: no cover - compiled
    return np.nan  # never called: without the mechanism's own, the margin comes from the sweep


@njit(**JIT)
def _no_kinematic_jacobian(p, u, v, jv, ju, c, out):  # pragma: no cover - compiled
    pass  # never called: without the mechanism's own, the kernel uses −J_v⁻¹ J_u (eq. 8's B_vu)


initial_guess = user_initial_guess  # noqa: F821
residual = user_residual  # noqa: F821
quantities = user_quantities  # noqa: F821
values = user_values  # noqa: F821
jac_v = user_jac_v if user_jac_v is not None else _fd_jac_v  # noqa: F821
jac_u = user_jac_u if user_jac_u is not None else _fd_jac_u  # noqa: F821
residual_scale = user_residual_scale if user_residual_scale is not None else _unit_scale  # noqa: F821
UNIT_SCALE = user_residual_scale is None  # noqa: F821  (x / 1.0 is x: Newton–Raphson skips those divisions)
checks = user_checks if user_checks is not None else _no_checks  # noqa: F821
constraints = user_constraints if user_constraints is not None else _nothing  # noqa: F821
OWN_CONDITIONING = user_conditioning_measure is not None  # noqa: F821
conditioning_measure = user_conditioning_measure if OWN_CONDITIONING else _no_conditioning_measure  # noqa: F821
OWN_KINEMATIC_JACOBIAN = user_kinematic_jacobian is not None  # noqa: F821
kinematic_jacobian = user_kinematic_jacobian if OWN_KINEMATIC_JACOBIAN else _no_kinematic_jacobian  # noqa: F821
prepare = user_prepare if user_prepare is not None else _nothing  # noqa: F821
jacobians = user_jacobians if user_jacobians is not None else _no_jacobians  # noqa: F821
TOGETHER = user_jacobians is not None  # noqa: F821
# a closed-form margin per configuration (no Newton–Raphson): the design's margin is its least over
# all configurations, and a feasibility-only sweep may stop at its first failure and probe first
OWN_MARGIN = user_assembly_margin is not None  # noqa: F821
assembly_margin = user_assembly_margin if OWN_MARGIN else _no_assembly_margin  # noqa: F821
# the mechanism's own update v ← v − dv, which keeps the numbers it carries at v[m:] (cos and sin
# of its angles, say) in step with v[:m]; without it, v[:m] −= dv and nothing is carried
OWN_STEP = user_step is not None  # noqa: F821
# the mechanism's numbers of a configuration that do not change with v, into its carried numbers
# once before Newton–Raphson there (a leg's reach at a pose, say)
OWN_BEGIN = user_begin is not None  # noqa: F821
# begin's work that also returns assembly_margin at the configuration, from the same terms (the
# same bits): a sweep then needs no separate margin pass over the configurations it solved
OWN_BEGIN_MARGIN = OWN_MARGIN and user_begin_margin is not None  # noqa: F821


@njit(**JIT)
def _nothing_at(p, u, v, c):  # pragma: no cover - compiled
    pass


@njit(inline="always", **JIT)
def _subtract(p, u, v, dv, c):  # pragma: no cover - compiled
    for q in range(dv.size):
        v[q] -= dv[q]


@njit(**JIT)
def _no_begin_margin(p, u, v, c):  # pragma: no cover - compiled
    return np.nan


begin = user_begin if OWN_BEGIN else _nothing_at  # noqa: F821
begin_margin = user_begin_margin if OWN_BEGIN_MARGIN else _no_begin_margin  # noqa: F821
take_step = user_step if OWN_STEP else _subtract  # noqa: F821


@njit(inline="always", **JIT)
def newton(p, u, v, c, scale, iter_max, tol, h, jv, step, w, r, jv_at, ju_at, diagonal):  # pragma: no cover - compiled
    """Newton–Raphson in place on v (eq. 11) on the scaled residual: (converged, updates).

    Converged: max |h / scale| ≤ tol after fewer than iter_max updates (iter < iter_M). A step
    that cannot be taken (J_v singular or not finite) stops it there, not converged. With
    ``jacobians`` (TOGETHER), h, J_v and J_u come from one call, and jv_at, ju_at hold them at
    the returned v. v holds the m coordinates, then the numbers the mechanism carries with them
    (``take_step`` moves both). A diagonal J_v (declared, or found so) is divided out."""
    m = h.size
    it = 0
    while True:
        if TOGETHER:
            jacobians(p, u, v, c, h, jv_at, ju_at)
        else:
            residual(p, u, v, c, h)
        res = 0.0
        for q in range(m):
            if not UNIT_SCALE:
                h[q] /= scale[q]
            x = abs(h[q])
            if not math.isfinite(x):
                res = np.inf
            elif x > res:
                res = x
        if res <= tol:
            return it < iter_max, it
        if it >= iter_max:
            return False, it
        if TOGETHER:
            src = jv_at
        else:
            jac_v(p, u, v, c, jv)
            src = jv
        if diagonal or is_diagonal(src):  # each equation its own unknown (a parallel robot's legs)
            for q in range(m):
                d = src[q, q] if UNIT_SCALE else src[q, q] / scale[q]
                if d == 0.0 or not math.isfinite(d):
                    return False, it
                step[q] = h[q] / d
                if not math.isfinite(step[q]):
                    return False, it
        else:
            for a in range(m):
                for b in range(m):
                    jv[a, b] = src[a, b] if UNIT_SCALE else src[a, b] / scale[a]
            if not solve(jv, h, step, w, r):
                return False, it
        take_step(p, u, v, step, c)
        it += 1


@njit(**JIT)
def design_start(p, C0, S, n_constraints):  # pragma: no cover - compiled
    """What every look at design p begins with: (OK, NON_FINITE or CONSTRAINT; the constants with
    its prepared numbers; the first violated design constraint or −1; min(−g))."""
    for j in range(p.size):
        if not math.isfinite(p[j]):
            return NON_FINITE, C0, -1, np.nan
    C = with_prepared(p, C0, S)
    if n_constraints > 0:
        first_bad, worst = design_constraints(p, C, n_constraints)
        if first_bad >= 0:
            return CONSTRAINT, C, first_bad, worst
    return OK, C, -1, np.inf


@njit(**JIT)
def with_prepared(p, C0, S):  # pragma: no cover - compiled
    """The constants followed by the design's own numbers from ``prepare`` (computed once per design)."""
    n_prepared = int(S[S_PREPARED])
    if n_prepared == 0:
        return C0
    C = np.empty(C0.size + n_prepared)
    C[:C0.size] = C0
    prepare(p, C0, C[C0.size:])
    return C


@njit(**JIT)
def design_constraints(p, C, n_constraints):  # pragma: no cover - compiled
    """(the first violated design constraint or −1, min(−g) over all of them); NaN counts as violated."""
    g = np.empty(n_constraints)
    constraints(p, C, g)
    first_bad, worst = -1, np.inf
    for j in range(n_constraints):
        if not g[j] <= 0.0 and first_bad < 0:
            first_bad = j
        worst = min(worst, -g[j])  # NaN if any g is
    return first_bad, worst


@njit(**JIT)
def least_assembly_margin(p, U, C, meas_at, ok_at):  # pragma: no cover - compiled
    """(least, configuration) of the mechanism's assembly_margin over every configuration (NaN
    ones skipped; NaN and −1 where none is a number). Where ok_at[i] ≠ 0 (configuration i was
    solved: ok_at may be empty), begin_margin gave it already, at meas_at[i, 1]."""
    p, U, C = borrowed(p), borrowed(U), borrowed(C)  # held by the caller: no counting per configuration
    meas_at, ok_at = borrowed(meas_at), borrowed(ok_at)
    known = ok_at.size == U.shape[0]
    best, at = np.inf, -1
    for i in range(U.shape[0]):
        x = meas_at[i, 1] if known and ok_at[i] != 0 else assembly_margin(p, U[i], C)
        if x < best:
            best, at = x, i
    return (best if at >= 0 else np.nan), at


@njit(**JIT)
def work_arrays(m, k, n_checks, n_q, n_carried):  # pragma: no cover - compiled
    """One thread's scratch for closing configurations: v (with the carried numbers), h, J_v, J_u,
    the scaled J_v, a step, the elimination's two work arrays, a column, the checks, the
    quantities, J, 1/κ's four work arrays and its lanes (linalg.lane_arrays)."""
    nc, nr = min(m, k), max(m, k)
    return (np.empty(m + n_carried), np.empty(m), np.empty((m, m)), np.empty((m, k)), np.empty((m, m)), np.empty(m),
            np.empty((m, m)), np.empty(m), np.empty(m), np.empty(max(n_checks, 1)), np.empty(max(n_q, 1)),
            np.zeros((m, k)), np.empty((nc, nr)), np.empty((nc, nc)), np.empty(nc), np.empty(nc), lane_arrays(nc, nr))


@njit(inline="always", **JIT)
def borrowed_work(wk):  # pragma: no cover - compiled
    """work_arrays' tuple as borrowed views (engine/borrow.py)."""
    return (borrowed(wk[0]), borrowed(wk[1]), borrowed(wk[2]), borrowed(wk[3]), borrowed(wk[4]), borrowed(wk[5]),
            borrowed(wk[6]), borrowed(wk[7]), borrowed(wk[8]), borrowed(wk[9]), borrowed(wk[10]), borrowed(wk[11]),
            borrowed(wk[12]), borrowed(wk[13]), borrowed(wk[14]), borrowed(wk[15]), borrowed_lanes(wk[16]))


@njit(inline="always", **JIT)
def borrowed_lanes(lanes):  # pragma: no cover - compiled
    return (borrowed(lanes[0]), borrowed(lanes[1]), borrowed(lanes[2]), borrowed(lanes[3]), borrowed(lanes[4]),
            borrowed(lanes[5]))


@njit(inline="always", **JIT)
def flush_lanes(wk, ik_at, S):  # pragma: no cover - compiled
    """The 1/κ of the configurations still in this thread's lanes, into ik_at."""
    lane_flush(wk[16], ik_at, wk[12], wk[13], wk[14], wk[15], gram_floor(S))


@njit(inline="always", **JIT)
def gram_floor(S):  # pragma: no cover - compiled
    """The lanes' Gram floor: MEAN_FLOOR where 1/κ₂ is only averaged (no worst 1/κ₂, no workspace
    fraction among the objectives; the lanes serve only where no dexterity test reads it), else
    GRAM_FLOOR (linalg.py)."""
    return MEAN_FLOOR if S[S_SLOT_WORST] < 0 and S[S_SLOT_FRACTION] < 0 else GRAM_FLOOR


@njit(inline="always", **JIT)
def solve_configuration(i, is_root, p, C, U, parent, dscale, S, k, scale, weights, root_sign, index, need_q,
                        n_checks, wk, v_all, b_all, bvu_at, ok_at, it_at, meas_at, ik_at, chk_at, q_at,
                        dead):  # pragma: no cover - compiled
    """Close configuration i and compute what its tests and quantities need, into the
    per-configuration arrays: the initial guess at the root, else the predictor from its parent
    (eq. 8), Newton–Raphson (eq. 11; ok_at 1 converged, 2 not), the conditioning measure, B_vu for
    the children, 1/κ of J, the checks' margins, the quantities. A configuration below one outside
    a candidate region, or failing there, is marked dead. Returns (a test fails at i, det J_v).
    Where no dexterity test reads it (ε of 1/κ ≤ 0), 1/κ waits in the thread's lanes
    (linalg.LANES) and reaches ik_at when they are flushed (flush_lanes)."""
    v, h, jv, ju, jvs, step, w, r, col, chk, q, kin, ka, kg, kd, ke, lanes = wk
    m = h.size
    candidate = S[S_REGION] != 0.0
    if not is_root and dead[parent[i]]:
        dead[i] = True
        return True, np.nan
    u = U[i]
    if is_root:
        initial_guess(p, u, C, v)
    else:  # predictor, eq. (8), from the parent's solution
        a = parent[i]
        if OWN_STEP:  # the parent's v and carried numbers, moved below by the mechanism's own step
            for s in range(v.size):
                v[s] = v_all[a, s]
        moved = False
        for s in range(m if bvu_at[a] != 0 else 0):  # the parent's B_vu, where it has one
            dv = 0.0
            for t in range(k):
                dv += b_all[a, s, t] * (u[t] - U[a, t])
            dv = dv if math.isfinite(dv) else 0.0
            if OWN_STEP:
                step[s] = -dv
                moved = moved or dv != 0.0
            else:
                v[s] = v_all[a, s] + dv
        if not OWN_STEP and bvu_at[a] == 0:  # dv = 0 (+ 0.0 as the sum gives it: the same bits)
            for s in range(m):
                v[s] = v_all[a, s] + 0.0
        if OWN_STEP and moved:
            take_step(p, u, v, step, C)
    if OWN_BEGIN_MARGIN:
        meas_at[i, 1] = begin_margin(p, u, v, C)
    elif OWN_BEGIN:
        begin(p, u, v, C)
    ok, it = newton(p, u, v, C, scale, int(S[S_ITER_MAX]), S[S_TOL], h, jvs, step, w, r, jv, ju, S[S_DIAGONAL] != 0.0)
    for s in range(v.size):
        v_all[i, s] = v[s]
    it_at[i] = it
    if not ok:
        ok_at[i] = 2
        if candidate and not is_root:
            dead[i] = True
        return True, np.nan
    ok_at[i] = 1
    if not TOGETHER:  # else newton's last call gave them at v
        jac_v(p, u, v, C, jv)
        jac_u(p, u, v, C, ju)
    mode = int(S[S_MODE])
    if OWN_CONDITIONING and mode == PARTITIONED:  # the mechanism's own normalised measure, no sign rule
        measure, det = conditioning_measure(p, u, v, jv, ju, C), np.nan
    else:
        measure, det = conditioning(mode, jv, ju, dscale, root_sign, jvs, w)
    meas_at[i, 0] = measure
    fails = not measure >= S[S_EPS]
    # B_vu = −J_v⁻¹ J_u for the children (0 where J_v is singular, or J_u is 0: no predictor)
    moves = False
    for s in range(m):
        for t in range(k):
            if ju[s, t] != 0.0:
                moves = True
    bvu_at[i] = 1 if moves else 0  # read by the children: b_all[i] only where 1 (it is not cleared per design)
    for t in range(k if moves else 0):
        for s in range(m):
            col[s] = -ju[s, t]
        written = solve(jv, col, step, w, r)
        for s in range(m):
            b_all[i, s, t] = step[s] if written else 0.0
    if index:  # the dexterity of the kinematic Jacobian J (m, k): joint rates from input rates
        if OWN_KINEMATIC_JACOBIAN:
            kinematic_jacobian(p, u, v, jv, ju, C, kin)
        elif moves:
            kin[:, :] = b_all[i]
        else:
            kin[:, :] = 0.0
        if S[S_IK_EPS] > 0.0:  # the dexterity test: 1/κ now
            ik = inverse_condition_in(kin, weights, ka, kg, kd, ke)
            ik_at[i] = ik
            fails = fails or not ik >= S[S_IK_EPS]
        else:  # nothing reads it before the reduction: with LANES − 1 others (1/κ ≥ 0 passes ε ≤ 0)
            lane_put(lanes, i, kin, weights, ik_at, ka, kg, kd, ke, gram_floor(S))
    if n_checks > 0:
        checks(p, u, v, jv, ju, C, chk)
        for j in range(n_checks):
            chk_at[i, j] = chk[j]
            fails = fails or not chk[j] >= 0.0
    if candidate and not is_root and fails:
        dead[i] = True
        return True, det
    if need_q:
        quantities(p, u, v, jv, ju, C, q)
        for j in range(q_at.shape[1]):
            q_at[i, j] = q[j]
    return fails, det


@njit(**JIT)
def solve_list(seq, lo, hi, stop_early, p, C, U, parent, dscale, S, k, scale, weights, root_sign, index, need_q,
               n_checks, wk, v_all, b_all, bvu_at, ok_at, it_at, meas_at, ik_at, chk_at, q_at,
               dead):  # pragma: no cover - compiled
    """solve_configuration for seq[lo:hi] in that order, each after its parent; stops where
    Newton–Raphson fails (outside a candidate region) or, with stop_early, at any failing test.
    Every array is used through a borrowed view (engine/borrow.py): the caller holds them, and
    each configuration would otherwise count references to some forty of them, atomically.
    Leaves no 1/κ in the lanes."""
    seq, p, C, U, parent, dscale, S, scale, weights = (borrowed(seq), borrowed(p), borrowed(C), borrowed(U),
                                                       borrowed(parent), borrowed(dscale), borrowed(S),
                                                       borrowed(scale), borrowed(weights))
    v_all, b_all, bvu_at, ok_at = borrowed(v_all), borrowed(b_all), borrowed(bvu_at), borrowed(ok_at)
    it_at, meas_at = borrowed(it_at), borrowed(meas_at)
    ik_at, chk_at, q_at, dead = borrowed(ik_at), borrowed(chk_at), borrowed(q_at), borrowed(dead)
    wk = borrowed_work(wk)
    candidate = S[S_REGION] != 0.0
    for pos in range(lo, hi):
        i = seq[pos]
        fails, _ = solve_configuration(i, False, p, C, U, parent, dscale, S, k, scale, weights, root_sign, index,
                                       need_q, n_checks, wk, v_all, b_all, bvu_at, ok_at, it_at, meas_at, ik_at, chk_at,
                                       q_at, dead)
        if (ok_at[i] == 2 and not candidate) or (stop_early and fails):
            break
    flush_lanes(wk, ik_at, S)


@njit(parallel=True, **JIT)
def solve_parts(split, split_len, stop_early, p, C, U, parent, dscale, S, k, scale, weights, root_sign, index,
                need_q, n_checks, n_q, v_all, b_all, bvu_at, ok_at, it_at, meas_at, ik_at, chk_at, q_at,
                dead):  # pragma: no cover - compiled
    """solve_list for one design with its configurations shared among numba's threads: row t of
    split is a thread's whole subtrees of the root's children, in tree order (tree.split_subtrees),
    so each configuration's parent is solved before it, in the same thread or as the root."""
    m = b_all.shape[1]
    n_carried = v_all.shape[1] - m
    for t in prange(split.shape[0]):
        wk = work_arrays(m, k, n_checks, n_q, n_carried)
        solve_list(split[t], 0, split_len[t], stop_early, p, C, U, parent, dscale, S, k, scale, weights, root_sign,
                   index, need_q, n_checks, wk, v_all, b_all, bvu_at, ok_at, it_at, meas_at, ik_at, chk_at, q_at, dead)


@njit(**JIT)
def design(d, P, C0, U, parent, order, dscale, S, reducers, n_checks, n_constraints, path_q, probe, split,
           split_len, feasible, code, where, iters, cond_min, margin, raw, V, IT):  # pragma: no cover - compiled
    """Everything of design d (one row of each output).

    The configurations are closed first (solve_configuration: in tree order, or, where split has
    rows, the root and then the rows on numba's threads), and their tests and quantities are then
    read in tree order: the first failure, the margin, the reductions. Each configuration is
    computed the same way either way and read in the same order, so the outputs do not depend on
    the split.

    With the mechanism's ``assembly_margin`` (OWN_MARGIN) and only feasibility asked, the sweep
    stops at the first failing configuration, and configuration probe[d] (−1: none) is tested
    first, along its chain from the root (the same Newton–Raphson path, hence the same root, as
    in the whole sweep): if it fails there, nothing else is solved. The design's margin is then
    the least assembly_margin over all configurations, which needs no sweep."""
    p = P[d]
    kk = U.shape[0]
    k = int(S[S_INPUTS])
    m = V.shape[2]
    n_q = reducers.size
    n_path = path_q.size  # path checks: the running integral of quantity path_q[j] is a margin
    status, C, first_bad, worst = design_start(p, C0, S, n_constraints)
    if status != OK:
        code[d] = status
        if status == CONSTRAINT:
            where[d] = first_bad
            margin[d] = worst
        return
    eps = S[S_EPS]
    need_value = S[S_NEED_VALUE] != 0.0
    ik_eps = S[S_IK_EPS]
    index = S[S_INDEX] != 0.0 and (need_value or ik_eps > 0)  # nothing asks for 1/κ otherwise
    candidate = S[S_REGION] != 0.0
    weights = S[S_WEIGHTS:S_WEIGHTS + k].copy()
    if S[S_L_PARAM] >= 0:
        factor = p[int(S[S_L_PARAM])] ** S[S_L_POWER]
        for t in range(k):
            if S[S_WEIGHTS + k + t] != 0.0:
                weights[t] *= factor
    scale = np.empty(m)
    residual_scale(p, C, scale)
    need_q = n_q > 0 and (need_value or n_path > 0)  # a path check needs the quantities at every configuration
    # per configuration: its solution, B_vu, Newton–Raphson's outcome (0 not solved, 1 converged,
    # 2 not) and updates, the conditioning measure, 1/κ, the checks' margins, the quantities, and
    # whether it is outside a candidate region (failed, or below one that failed)
    n_carried = int(S[S_CARRIED])
    v_all = np.empty((kk, m + n_carried))
    b_all = np.empty((kk, m, k))  # B_vu where bvu_at is 1; both written at each converged configuration
    bvu_at = np.empty(kk, dtype=np.int8)
    ok_at = np.zeros(kk, dtype=np.int8)
    it_at = np.zeros(kk, dtype=np.int64)
    meas_at = np.empty((kk, 2))  # the conditioning measure; assembly_margin where begin_margin gave it
    ik_at = np.zeros(kk)
    chk_at = np.empty((kk if n_checks > 0 else 1, max(n_checks, 1)))
    q_at = np.empty((kk if need_q else 1, max(n_q, 1)))
    dead = np.zeros(kk, dtype=np.bool_)
    run_at = np.zeros((kk if need_q else 1, max(n_q, 1)))  # running integrals from the root
    acc = np.empty(max(n_q, 1))
    wk = work_arrays(m, k, n_checks, n_q, n_carried)
    root = order[0]
    stop_early = OWN_MARGIN and not need_value and not candidate
    pr = probe[d]
    phases = 2 if stop_early and pr >= 0 and pr < kk and pr != root else 1
    seq = order
    if phases == 2:  # the probe's chain of parents, root first
        depth = 0
        x = pr
        while x != root and depth < kk:
            depth += 1
            x = parent[x]
        seq = np.empty(depth + 1, dtype=np.int64)
        x = pr
        for t in range(depth, -1, -1):
            seq[t] = x
            x = parent[x] if t > 0 else x
    for phase in range(phases):
        if phase == 1:
            seq = order
        ok_at[:] = 0
        dead[:] = False
        root_fails, det = solve_configuration(root, True, p, C, U, parent, dscale, S, k, scale, weights, np.nan,
                                              index, need_q, n_checks, wk, v_all, b_all, bvu_at, ok_at, it_at, meas_at,
                                              ik_at, chk_at, q_at, dead)
        root_sign = sign(det)
        if not (ok_at[root] == 2 or (stop_early and root_fails)):
            if split.shape[0] > 1 and phase == phases - 1:
                solve_parts(split, split_len, stop_early, p, C, U, parent, dscale, S, k, scale, weights, root_sign,
                            index, need_q, n_checks, n_q, v_all, b_all, bvu_at, ok_at, it_at, meas_at, ik_at, chk_at,
                            q_at, dead)
            else:
                solve_list(seq, 1, seq.size, stop_early, p, C, U, parent, dscale, S, k, scale, weights, root_sign,
                           index, need_q, n_checks, wk, v_all, b_all, bvu_at, ok_at, it_at, meas_at, ik_at, chk_at,
                           q_at, dead)
        flush_lanes(wk, ik_at, S)  # the root's 1/κ, and any left when the list stopped early or failed at the root
        # the configurations' tests and quantities, read in tree order
        for j in range(n_q):
            acc[j] = np.inf if reducers[j] == MIN else (-np.inf if reducers[j] == MAX else 0.0)
        first = kk  # tree position of the first failure (kk: none)
        fcode = OK
        least = np.inf  # the least margin met, over configurations and tests
        unknown = False  # a margin was NaN
        cmin = np.inf
        total = 0
        closed = True
        ik_sum, ik_min, good = 0.0, np.inf, 0
        reached = 0
        for pos in range(seq.size):
            i = seq[pos]
            if pos > 0 and dead[parent[i]]:
                continue
            for s in range(m):
                V[d, i, s] = v_all[i, s]
            IT[d, i] = it_at[i]
            total += it_at[i]
            if ok_at[i] != 1:
                if candidate and pos > 0:
                    continue
                if first == kk:
                    first, fcode = pos, NR
                closed = False
                break
            measure = meas_at[i, 0]
            if measure < cmin:
                cmin = measure
            cm = (measure - eps) / eps if eps > 0 else measure  # ≥ 0 exactly where measure ≥ eps
            counts = not candidate or pos == 0  # a candidate region's design stands or falls at its root
            if counts and eps > 0:  # ε = 0 turns the test off, and its margin with it
                if math.isnan(cm):
                    unknown = True
                least = min(least, cm)
            out_here = not measure >= eps
            if out_here and first == kk and counts:
                first, fcode = pos, CONDITIONING
            ik = 0.0
            if index:
                ik = ik_at[i]
                if counts and ik_eps > 0:
                    least = min(least, (ik - ik_eps) / ik_eps)
                if not ik >= ik_eps:
                    out_here = True
                    if first == kk and counts:
                        first, fcode = pos, DEXTERITY
            for j in range(n_checks):
                cj = chk_at[i, j]
                if counts:
                    if math.isnan(cj):
                        unknown = True
                    else:
                        least = min(least, cj)
                if not cj >= 0.0:
                    out_here = True
                    if first == kk and counts:
                        first, fcode = pos, CHECK + j
            if candidate and pos > 0 and out_here:
                continue
            reached += 1
            if need_q:
                length = 0.0  # ‖u − u_parent‖, the edge of the trapezoidal rule
                a = parent[i]
                if pos > 0:
                    for t in range(k):
                        du = U[i, t] - U[a, t]
                        length += du * du
                    length = math.sqrt(length)  # |Δu| exactly where k = 1
                for j in range(n_q):
                    red = reducers[j]
                    qj = q_at[i, j]
                    if red == MIN:
                        acc[j] = min(acc[j], qj)
                    elif red == MAX:
                        acc[j] = max(acc[j], qj)
                    elif red == INTEGRAL:
                        if pos > 0:
                            piece = 0.5 * (qj + q_at[a, j]) * length
                            run_at[i, j] = run_at[a, j] + piece
                            acc[j] += piece
                    else:
                        acc[j] += qj
                if pos > 0:  # the path checks, after the checks: the running integral at i, ≥ 0 passes
                    for j in range(n_path):
                        pm = run_at[i, path_q[j]]
                        if math.isnan(pm):
                            unknown = True
                        else:
                            least = min(least, pm)
                        if not pm >= 0.0 and first == kk:
                            first, fcode = pos, CHECK + n_checks + j
            if index:
                ik_sum += ik
                ik_min = min(ik_min, ik)
                if ik >= S[S_THRESHOLD]:
                    good += 1
            if stop_early and first < kk:  # feasibility is all that is asked, and it is answered
                break
        if first < kk:  # the probe failed (phase 0), or the sweep did (phase 1): nothing more to solve
            break
    iters[d] = total
    code[d] = fcode
    feasible[d] = first == kk
    if first < kk:
        where[d] = seq[first]
    if OWN_MARGIN:
        solved = ok_at if OWN_BEGIN_MARGIN else np.empty(0, dtype=np.int8)  # where begin_margin gave it
        margin[d] = least_assembly_margin(p, U, C, meas_at, solved)[0]
    if closed:
        cond_min[d] = cmin
        if not OWN_MARGIN:
            margin[d] = np.nan if (unknown and least >= 0) else least
        if need_value:
            for j in range(n_q):
                if reducers[j] == MEAN:
                    acc[j] /= reached
            out = raw[d]
            values(p, acc[:n_q], C, out)
            if index:
                if S[S_SLOT_GDI] >= 0:
                    out[int(S[S_SLOT_GDI])] = 100.0 * ik_sum / reached
                if S[S_SLOT_WORST] >= 0:
                    out[int(S[S_SLOT_WORST])] = ik_min
                if S[S_SLOT_FRACTION] >= 0:
                    out[int(S[S_SLOT_FRACTION])] = good / kk
    elif not OWN_MARGIN:  # a loop that did not close gives no margin, unless a test had failed before it
        margin[d] = least if least < 0 else np.nan


@njit(parallel=True, **JIT)
def run_parallel(P, C, U, parent, order, dscale, S, reducers, n_checks, n_constraints, path_q, probe, split,
                 split_len, feasible, code, where, iters, cond_min, margin, raw, V, IT):  # pragma: no cover - compiled
    """``design`` for every row of P, designs shared among numba's threads (split: none)."""
    for d in prange(P.shape[0]):
        design(d, P, C, U, parent, order, dscale, S, reducers, n_checks, n_constraints, path_q, probe, split,
               split_len, feasible, code, where, iters, cond_min, margin, raw, V, IT)


@njit(**JIT)
def run_serial(P, C, U, parent, order, dscale, S, reducers, n_checks, n_constraints, path_q, probe, split,
               split_len, feasible, code, where, iters, cond_min, margin, raw, V, IT):  # pragma: no cover - compiled
    """The same, on the calling thread (a forked child, a small batch), or, for one design with
    rows in split, its configurations shared among numba's threads."""
    for d in range(P.shape[0]):
        design(d, P, C, U, parent, order, dscale, S, reducers, n_checks, n_constraints, path_q, probe, split,
               split_len, feasible, code, where, iters, cond_min, margin, raw, V, IT)


@njit(**JIT)
def margin_row(d, P, C0, U, S, n_constraints, at, margin, where):  # pragma: no cover - compiled
    """The margin ``design`` reports for design d from the mechanism's assembly_margin alone (no
    Newton–Raphson): of configuration at[d], or least over all of them where at[d] is −1, with the
    configuration (−1 for a violated design constraint, whose margin is min(−g))."""
    p = P[d]
    status, C, first_bad, worst = design_start(p, C0, S, n_constraints)
    if status != OK:
        if status == CONSTRAINT:
            margin[d] = worst
        return
    q = at[d]
    if q >= 0 and q < U.shape[0]:
        margin[d], where[d] = assembly_margin(p, U[q], C), q
    else:
        margin[d], where[d] = least_assembly_margin(p, U, C, np.empty((0, 2)), np.empty(0, dtype=np.int8))


@njit(parallel=True, **JIT)
def margins_parallel(P, C, U, S, n_constraints, at, margin, where):  # pragma: no cover - compiled
    for d in prange(P.shape[0]):
        margin_row(d, P, C, U, S, n_constraints, at, margin, where)


@njit(**JIT)
def margins_serial(P, C, U, S, n_constraints, at, margin, where):  # pragma: no cover - compiled
    for d in range(P.shape[0]):
        margin_row(d, P, C, U, S, n_constraints, at, margin, where)
