"""Compiled linear algebra and conditioning of small dense systems, shared by the engine's kernels.

Mechanism-independent (unlike kernel.py, a template per mechanism), so it is an ordinary
module, compiled once and cached by numba like any other.
"""

import math

import numpy as np
from numba import njit

PARTITIONED, SCALED, GLOBAL = 0, 1, 2  # the conditioning tests, as the settings array gives them
JIT = dict(cache=True, nogil=True, error_model="numpy")  # the engine's numba options; never fastmath: NaN must stay NaN


@njit(inline="always", **JIT)
def cos_sin(a):  # pragma: no cover - compiled
    """(cos a, sin a); by their Taylor series for the small steps of a continued Newton–Raphson
    (|a| < 0.03: the first omitted terms, a¹⁰/10! and a¹¹/11!, are below 1e-22), else libm. A
    mechanism that carries (cos φ, sin φ) beside an angle turns them by a step with it, with no
    libm call once the continuation is under way."""
    if abs(a) < 0.03:
        a2 = a * a
        c = 1.0 - a2 * (0.5 - a2 * (1.0 / 24.0 - a2 * (1.0 / 720.0 - a2 * (1.0 / 40320.0))))
        s = a * (1.0 - a2 * (1.0 / 6.0 - a2 * (1.0 / 120.0 - a2 * (1.0 / 5040.0 - a2 * (1.0 / 362880.0)))))
        return c, s
    return math.cos(a), math.sin(a)


@njit(inline="always", **JIT)
def is_diagonal(a):  # pragma: no cover - compiled
    """Whether every entry of a off its diagonal is 0 (NaN is not)."""
    for i in range(a.shape[0]):
        for q in range(a.shape[1]):
            if i != q and a[i, q] != 0.0:
                return False
    return True


@njit(**JIT)
def solve(a, b, x, w, r):  # pragma: no cover - compiled
    """x = a⁻¹ b by Gaussian elimination with partial pivoting (w, r: work arrays); False where a
    is singular (a zero or non-finite pivot) or x is not finite. A diagonal a (each leg of a
    parallel robot its own equation) is divided out directly: the elimination would do the
    same arithmetic on zeros, so the result is the same to the bit."""
    m = b.size
    if is_diagonal(a):
        for i in range(m):
            if a[i, i] == 0.0 or not math.isfinite(a[i, i]):
                return False
            x[i] = b[i] / a[i, i]
            if not math.isfinite(x[i]):
                return False
        return True
    w[:, :] = a
    r[:] = b
    for col in range(m):
        piv = col
        for i in range(col + 1, m):
            if abs(w[i, col]) > abs(w[piv, col]):
                piv = i
        if w[piv, col] == 0.0 or not math.isfinite(w[piv, col]):
            return False
        if piv != col:
            for q in range(m):
                w[col, q], w[piv, q] = w[piv, q], w[col, q]
            r[col], r[piv] = r[piv], r[col]
        for i in range(col + 1, m):
            f = w[i, col] / w[col, col]
            for q in range(col, m):
                w[i, q] -= f * w[col, q]
            r[i] -= f * r[col]
    for col in range(m - 1, -1, -1):
        s = r[col]
        for q in range(col + 1, m):
            s -= w[col, q] * x[q]
        x[col] = s / w[col, col]
    for col in range(m):
        if not math.isfinite(x[col]):
            return False
    return True


@njit(**JIT)
def determinant(a, w):  # pragma: no cover - compiled
    """det a by elimination with partial pivoting (w: work array); NaN where a is not finite."""
    m = a.shape[0]
    w[:, :] = a
    det = 1.0
    for col in range(m):
        piv = col
        for i in range(col + 1, m):
            if abs(w[i, col]) > abs(w[piv, col]):
                piv = i
        if not math.isfinite(w[piv, col]):
            return np.nan
        if w[piv, col] == 0.0:
            return 0.0
        if piv != col:
            for q in range(m):
                w[col, q], w[piv, q] = w[piv, q], w[col, q]
            det = -det
        det *= w[col, col]
        for i in range(col + 1, m):
            f = w[i, col] / w[col, col]
            for q in range(col, m):
                w[i, q] -= f * w[col, q]
    return det


@njit(**JIT)
def sign(x):  # pragma: no cover - compiled
    if x > 0:
        return 1.0
    if x < 0:
        return -1.0
    if x == 0:
        return 0.0
    return np.nan


@njit(**JIT)
def conditioning(mode, jv, ju, dscale, root_sign, scaled, w):  # pragma: no cover - compiled
    """(measure, det J_v) of the conditioning test in force (docs/protocol.md, 4):
    partitioned |det J_v|; scaled |det(J_v D_v)| / ∏ row norms of [J_u D_u, J_v D_v]; global
    σ_min of [J_u J_v] with scaled columns and unit rows. For the first two, 0 where the sign
    of det J_v differs from ``root_sign`` (that of the root configuration; NaN: not known yet).
    scaled, w: (m, m) work arrays."""
    m, k = ju.shape
    if mode == GLOBAL:
        full = np.empty((m, k + m))
        for a in range(m):
            norm = 0.0
            for b in range(k):
                full[a, b] = ju[a, b] * dscale[b]
                norm += full[a, b] * full[a, b]
            for b in range(m):
                full[a, k + b] = jv[a, b] * dscale[k + b]
                norm += full[a, k + b] * full[a, k + b]
            norm = math.sqrt(norm)
            for b in range(k + m):
                full[a, b] /= norm
        for a in range(m):
            for b in range(k + m):
                if not math.isfinite(full[a, b]):
                    return 0.0, np.nan
        sv = np.linalg.svd(full)[1]
        return sv[m - 1], np.nan
    prod = 1.0
    for a in range(m):
        norm = 0.0
        for b in range(k):
            x = ju[a, b] * dscale[b]
            norm += x * x
        for b in range(m):
            scaled[a, b] = jv[a, b] * (dscale[k + b] if mode == SCALED else 1.0)
            norm += (jv[a, b] * dscale[k + b]) ** 2
        prod *= math.sqrt(norm)
    det = determinant(scaled, w)
    kept = math.isnan(root_sign) or sign(det) == root_sign
    measure = abs(det) if kept else 0.0
    if mode == SCALED:
        measure /= prod
    return measure, det


# 1/κ₂ at or above this comes from the Gram matrix's extreme eigenvalues, which square κ: their
# relative error, about n·ε·κ², is below 1e-12 there (κ ≤ 20); below it, one-sided Jacobi
GRAM_FLOOR = 0.05
# Where 1/κ₂ is only averaged (the GDI alone: no dexterity test, no worst 1/κ₂, no workspace
# fraction), the lanes keep the Gram route down to this: its error there is absolute, about
# ε/(1/κ₂) (measured ≤ 0.75 ε/(1/κ₂) against an SVD), at most 2e-12 at the floor, 2e-10 of a
# percent on a GDI; Jacobi (three times the cost of a whole pose) is left to the matrices below
# it, or where the Gram route fails. (The lanes' loops over the lanes repeat one shape, a sum
# per lane, on different arrays: written out, as in hunt_kernel.py, not through a helper whose
# inlining would have to be checked against the bits again.)
MEAN_FLOOR = 1e-4


@njit(**JIT)
def inverse_condition(j, weights):  # pragma: no cover - compiled
    """inverse_condition_in with its own work arrays."""
    m, k = j.shape
    nc, nr = min(m, k), max(m, k)
    return inverse_condition_in(j, weights, np.empty((nc, nr)), np.empty((nc, nc)), np.empty(nc), np.empty(nc))


@njit(**JIT)
def inverse_condition_in(j, weights, a, gram, d, e):  # pragma: no cover - compiled
    """1/κ₂ of j·diag(weights) (σ_min/σ_max over min(m, k) singular values, in [0, 1]); 0 where
    it is not finite (a singular or non-finite j): the dexterity of a kinematic Jacobian.

    First from the extreme eigenvalues of the Gram matrix (AᵀA or AAᵀ, the smaller; sym_extremes:
    a tenth of the Jacobi sweeps' cost on 6 × 6), sqrt(λ_min/λ_max), where that is at least
    GRAM_FLOOR; below it, where squaring κ would cost digits, by one-sided Jacobi (Hestenes):
    plane rotations make the columns (or, for a wide matrix, the rows) mutually orthogonal, and
    the singular values are then their norms, with high relative accuracy in σ_min. Work arrays
    (overwritten): a (min(m, k), max(m, k)), the vectors to orthogonalise, one per row; gram
    (min, min); d and e (min,). Lanes (below) give the same numbers for several matrices at once."""
    if not weighted_rows(j, weights, a):
        return 0.0
    gram_of(a, gram)
    lo, hi = sym_extremes(gram, d, e)
    ratio = gram_ratio(lo, hi, GRAM_FLOOR)
    return ratio if ratio >= 0.0 else jacobi_ratio(a)


@njit(inline="always", **JIT)
def weighted_rows(j, weights, a):  # pragma: no cover - compiled
    """a ← the vectors of inverse_condition_in: the rows of j·diag(weights) where j is wide, its
    columns otherwise; False (a unfinished) at the first entry that is not finite."""
    m, k = j.shape
    wide = m < k
    for r in range(m):
        for t in range(k):
            x = j[r, t] * weights[t]
            if not math.isfinite(x):
                return False
            if wide:
                a[r, t] = x
            else:
                a[t, r] = x
    return True


@njit(inline="always", **JIT)
def gram_of(a, gram):  # pragma: no cover - compiled
    """gram ← a aᵀ (each entry a sum over the rows' entries in order)."""
    nc, nr = a.shape
    for p in range(nc):
        for q in range(p, nc):
            x = 0.0
            for r in range(nr):
                x += a[p, r] * a[q, r]
            gram[p, q] = x
            gram[q, p] = x


@njit(inline="always", **JIT)
def gram_ratio(lo, hi, floor):  # pragma: no cover - compiled
    """sqrt(λ_min/λ_max) of the Gram matrix where it is at least floor (GRAM_FLOOR, or MEAN_FLOOR
    for the lanes of a mean; 1 where λ_min is a rounding above λ_max); −1 where the singular
    values must come from Jacobi instead."""
    if hi > 0 and lo > 0 and math.isfinite(hi):
        ratio = math.sqrt(lo / hi)
        if ratio >= floor and ratio <= 1.0:
            return ratio
        if ratio > 1.0:  # equal eigenvalues, λ_min a rounding above λ_max
            return 1.0
    return -1.0


@njit(**JIT)
def jacobi_ratio(a):  # pragma: no cover - compiled
    """σ_min/σ_max of the rows of a (overwritten) by one-sided Jacobi; 0 where not finite."""
    nc, nr = a.shape
    for _ in range(60):
        rotated = False
        for p in range(nc - 1):
            for q in range(p + 1, nc):
                alpha = beta = gamma = 0.0
                for r in range(nr):
                    alpha += a[p, r] * a[p, r]
                    beta += a[q, r] * a[q, r]
                    gamma += a[p, r] * a[q, r]
                if gamma == 0.0 or abs(gamma) <= 1e-15 * math.sqrt(alpha * beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = (1.0 if zeta >= 0 else -1.0) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = c * t
                for r in range(nr):
                    x, y = a[p, r], a[q, r]
                    a[p, r] = c * x - s * y
                    a[q, r] = s * x + c * y
        if not rotated:
            break
    lo, hi = np.inf, 0.0
    for p in range(nc):
        norm = 0.0
        for r in range(nr):
            norm += a[p, r] * a[p, r]
        lo, hi = min(lo, norm), max(hi, norm)
    ratio = math.sqrt(lo / hi) if hi > 0 else 0.0
    return ratio if math.isfinite(ratio) else 0.0


# -- 1/κ₂ of several configurations at once ----------------------------------------------------
# A configuration's 1/κ₂ depends on it alone, while its closure waits for its parent's. So where
# nothing needs a configuration's 1/κ₂ before its children are solved (no dexterity test), the
# weighted Jacobians of LANES configurations are gathered and their Gram matrices and Householder
# reductions computed together, each step a loop over the lanes innermost: inverse_condition_in's
# operations in its order for each lane (bit for bit its result), but LANES independent chains of
# square roots, divisions and dot products side by side, which the CPU overlaps, where one matrix
# alone is one chain, each operation waiting for the last. Each tridiagonal form is then finished
# alone (its Laguerre steps vary in number). A lane whose reduction would scale a row against
# under- or overflow is recomputed alone by the scalar routine.
LANES = 8


@njit(**JIT)
def lane_arrays(nc, nr):  # pragma: no cover - compiled
    """The lanes of one thread: the gathered vectors (nc, nr, LANES), the Gram matrices and their
    reduction (nc, nc, LANES), its off-diagonal (nc, LANES), the reduction's scalars and marks
    (6, LANES), each lane's configuration and the number of lanes filled."""
    n = LANES
    return (np.empty((nc, nr, n)), np.empty((nc, nc, n)), np.empty((nc, n)), np.empty((6, n)),
            np.zeros(n, dtype=np.int64), np.zeros(1, dtype=np.int64))


@njit(inline="always", **JIT)
def lane_put(lanes, i, j, weights, out, a, gram, d, e, floor):  # pragma: no cover - compiled
    """Gather configuration i's j·diag(weights) into the next lane (out[i] = 0 at once where an
    entry is not finite), and flush the lanes into out where they are full."""
    A, Q, N = lanes[0], lanes[4], lanes[5]
    if not weighted_rows(j, weights, a):
        out[i] = 0.0
        return
    nl = N[0]
    nc, nr = a.shape
    for p in range(nc):
        for r in range(nr):
            A[p, r, nl] = a[p, r]
    Q[nl] = i
    N[0] = nl + 1
    if nl + 1 == LANES:
        lane_flush(lanes, out, a, gram, d, e, floor)


@njit(inline="always", **JIT)
def lane_householder_row(z, e, w, i):  # pragma: no cover - compiled
    """householder_row for every lane (w[0]: h, w[1]: 1/h, w[2]: f, w[3]: hh, w[4]: g, w[5]:
    marks); a lane whose h would be scaled is marked (w[5] = 1), its numbers are not used."""
    n = LANES
    l = i - 1
    if l > 0:
        for ln in range(n):
            w[0, ln] = 0.0
        for k in range(i):
            for ln in range(n):
                w[0, ln] += z[i, k, ln] * z[i, k, ln]
        for ln in range(n):
            h = w[0, ln]
            if not (h > 1e-150 and h < 1e150):
                w[5, ln] = 1.0
            f = z[i, l, ln]
            g = -math.sqrt(h) if f >= 0.0 else math.sqrt(h)
            e[i, ln] = g
            h -= f * g
            z[i, l, ln] = f - g
            w[1, ln] = 1.0 / h
            w[2, ln] = 0.0
        for j in range(i):
            for ln in range(n):
                w[4, ln] = 0.0
            for k in range(j + 1):
                for ln in range(n):
                    w[4, ln] += z[j, k, ln] * z[i, k, ln]
            for k in range(j + 1, i):
                for ln in range(n):
                    w[4, ln] += z[k, j, ln] * z[i, k, ln]
            for ln in range(n):
                e[j, ln] = w[4, ln] * w[1, ln]
                w[2, ln] += e[j, ln] * z[i, j, ln]
        for ln in range(n):
            w[3, ln] = 0.5 * w[2, ln] * w[1, ln]
        for j in range(i):
            for ln in range(n):
                e[j, ln] = e[j, ln] - w[3, ln] * z[i, j, ln]
            for k in range(j + 1):
                for ln in range(n):
                    z[j, k, ln] -= z[i, j, ln] * e[k, ln] + e[j, ln] * z[i, k, ln]
    else:
        for ln in range(n):
            e[i, ln] = z[i, l, ln]


@njit(**JIT)
def lane_flush(lanes, out, a, gram, d, e, floor):  # pragma: no cover - compiled
    """1/κ₂ of the gathered configurations into out (see the comment above LANES); the lanes are
    empty afterwards. a, gram, d, e: inverse_condition_in's work arrays."""
    A, Z, E, W, Q, N = lanes
    nl = N[0]
    if nl == 0:
        return
    N[0] = 0
    nc, nr = a.shape
    n = LANES
    for ln in range(nl, n):  # unused lanes: a copy of lane 0 (their results are dropped)
        for p in range(nc):
            for r in range(nr):
                A[p, r, ln] = A[p, r, 0]
    # the Gram matrices' lower triangles and diagonals, all the reduction reads, as gram_of sums them
    for p in range(nc):
        for q in range(p, nc):
            for ln in range(n):
                W[0, ln] = 0.0
            for r in range(nr):
                for ln in range(n):
                    W[0, ln] += A[p, r, ln] * A[q, r, ln]
            for ln in range(n):
                Z[q, p, ln] = W[0, ln]
    for ln in range(n):
        W[5, ln] = 0.0
    if nc == 6:  # tridiagonalise's rows, unrolled as there
        lane_householder_row(Z, E, W, 5)
        lane_householder_row(Z, E, W, 4)
        lane_householder_row(Z, E, W, 3)
        lane_householder_row(Z, E, W, 2)
        lane_householder_row(Z, E, W, 1)
    elif nc == 3:
        lane_householder_row(Z, E, W, 2)
        lane_householder_row(Z, E, W, 1)
    else:
        for i in range(nc - 1, 0, -1):
            lane_householder_row(Z, E, W, i)
    for ln in range(nl):
        if W[5, ln] == 0.0:
            for i in range(nc):
                d[i] = Z[i, i, ln]
            for i in range(1, nc):
                e[i - 1] = E[i, ln]
            e[nc - 1] = 0.0
            lo, hi = tridiagonal_extremes(d, e)
            ratio = gram_ratio(lo, hi, floor)
        else:  # a row was to be scaled: this one alone, by the scalar routine
            ratio = -2.0
        if ratio < 0.0:
            for p in range(nc):
                for r in range(nr):
                    a[p, r] = A[p, r, ln]
            if ratio == -2.0:
                gram_of(a, gram)
                lo, hi = sym_extremes(gram, d, e)
                ratio = gram_ratio(lo, hi, floor)
            if ratio < 0.0:
                ratio = jacobi_ratio(a)
        out[Q[ln]] = ratio


# -- extreme eigenvalues of a small symmetric matrix (the Gram matrix of a kinematic Jacobian) ----
EPS = 2.220446049250313e-16  # machine epsilon (spacing of doubles at 1)
EPS2 = 0.25 * EPS * EPS  # the square of the unit round-off, as LAPACK's dsterf
SAFMIN = 2.2250738585072014e-308


@njit(inline="always", **JIT)
def householder_row(z, e, i):  # pragma: no cover - compiled
    """Step i of tridiagonalise (row i annihilated left of its sub-diagonal); inlined with i a
    constant, so that the compiler can unroll its short loops."""
    l = i - 1
    h = 0.0
    if l > 0:
        for k in range(i):
            h += z[i, k] * z[i, k]
        scale = 1.0
        if not (h > 1e-150 and h < 1e150):  # zero, tiny, huge (or not a number): tred2's scaling
            scale = 0.0
            for k in range(i):
                scale += abs(z[i, k])
            h = 0.0
            if scale != 0.0:
                inv_scale = 1.0 / scale  # one division per row, not one per element
                for k in range(i):
                    z[i, k] *= inv_scale
                    h += z[i, k] * z[i, k]
        if scale == 0.0:
            e[i] = z[i, l]
        else:
            f = z[i, l]
            g = -math.sqrt(h) if f >= 0.0 else math.sqrt(h)
            e[i] = scale * g
            h -= f * g
            z[i, l] = f - g
            inv_h = 1.0 / h
            f = 0.0
            for j in range(i):
                g = 0.0
                for k in range(j + 1):
                    g += z[j, k] * z[i, k]
                for k in range(j + 1, i):
                    g += z[k, j] * z[i, k]
                e[j] = g * inv_h
                f += e[j] * z[i, j]
            hh = 0.5 * f * inv_h
            for j in range(i):
                f = z[i, j]
                g = e[j] - hh * f
                e[j] = g
                for k in range(j + 1):
                    z[j, k] -= f * e[k] + g * z[i, k]
    else:
        e[i] = z[i, l]


@njit(**JIT)
def tridiagonalise(z, d, e):  # pragma: no cover - compiled
    """Householder reduction of the symmetric n×n z (overwritten) to tridiagonal form: diagonal
    d[0:n], sub-diagonal e[0:n-1] (e[n-1] = 0); eigenvalues only (tred2 without the accumulation
    of the transformations). A row is scaled by the sum of its magnitudes (tred2's guard against
    under- and overflow of h) only where its sum of squares is outside [1e-150, 1e150]; divisions
    by that scale and by h are multiplications by their reciprocals (one division each per row)."""
    n = d.size
    if n == 6:  # the sizes of the robots' Jacobians, each step with i a constant: unrolled, the same operations
        householder_row(z, e, 5)
        householder_row(z, e, 4)
        householder_row(z, e, 3)
        householder_row(z, e, 2)
        householder_row(z, e, 1)
    elif n == 3:
        householder_row(z, e, 2)
        householder_row(z, e, 1)
    else:
        for i in range(n - 1, 0, -1):
            householder_row(z, e, i)
    for i in range(n):
        d[i] = z[i, i]
    for i in range(1, n):
        e[i - 1] = e[i]
    e[n - 1] = 0.0


@njit(inline="always", **JIT)
def eig2(a, b, c):  # pragma: no cover - compiled
    """Eigenvalues of [[a, b], [b, c]], larger in magnitude first (LAPACK's dlae2)."""
    sm = a + c
    adf = abs(a - c)
    ab = abs(b + b)
    if abs(a) > abs(c):
        acmx, acmn = a, c
    else:
        acmx, acmn = c, a
    if adf > ab:
        rt = adf * math.sqrt(1.0 + (ab / adf) ** 2)
    elif adf < ab:
        rt = ab * math.sqrt(1.0 + (adf / ab) ** 2)
    else:
        rt = ab * 1.4142135623730951
    if sm == 0.0:
        return 0.5 * rt, -0.5 * rt
    rt1 = 0.5 * (sm - rt) if sm < 0.0 else 0.5 * (sm + rt)
    return rt1, (acmx / rt1) * acmn - (b / rt1) * b


@njit(**JIT)
def ql_root_free(d, e2):  # pragma: no cover - compiled
    """(λ_min, λ_max) of the tridiagonal with diagonal d and squared sub-diagonal e2 (both
    overwritten): the implicit QL iteration in the root-free form of Pal, Walker and Kahan
    (LAPACK's dsterf), no square root in its inner loop; (nan, nan) if it does not converge."""
    n = d.size
    jtot = 0
    l = 0
    while l < n:
        m = n - 1
        for mm in range(l, n - 1):
            if e2[mm] <= EPS2 * abs(d[mm] * d[mm + 1]) + SAFMIN:
                m = mm
                break
        if m < n - 1:
            e2[m] = 0.0
        if m == l:  # d[l] is an eigenvalue
            l += 1
            continue
        if m == l + 1:  # a 2×2 block
            d[l], d[l + 1] = eig2(d[l], math.sqrt(e2[l]), d[l + 1])
            e2[l] = 0.0
            l += 2
            continue
        if jtot == 30 * n:
            return math.nan, math.nan
        jtot += 1
        p = d[l]
        rte = math.sqrt(e2[l])
        sigma = (d[l + 1] - p) / (2.0 * rte)
        r = math.sqrt(sigma * sigma + 1.0)
        sigma = p - rte / (sigma + (r if sigma >= 0.0 else -r))
        c = 1.0
        s = 0.0
        gamma = d[m] - sigma
        p = gamma * gamma
        for i in range(m - 1, l - 1, -1):
            bb = e2[i]
            r = p + bb
            if i != m - 1:
                e2[i + 1] = s * r
            oldc = c
            c = p / r
            s = bb / r
            oldgam = gamma
            alpha = d[i]
            gamma = c * (alpha - sigma) - s * oldgam
            d[i + 1] = oldgam + (alpha - gamma)
            p = (gamma * gamma) / c if c != 0.0 else oldc * bb
        e2[l] = s * p
        d[l] = sigma + gamma
    lo = d[0]
    hi = d[0]
    for i in range(1, n):
        lo = min(lo, d[i])
        hi = max(hi, d[i])
    return lo, hi


@njit(inline="always", **JIT)
def laguerre_step(x, p, dp, ddp, n):  # pragma: no cover - compiled
    """Laguerre's correction at x from p, p′, p″ of a degree-n polynomial with real roots:
    x − step is the next iterate (cubic convergence to a simple root, monotone from outside
    the roots)."""
    inv_p = 1.0 / p
    g = dp * inv_p
    h = g * g - ddp * inv_p
    rad = math.sqrt(max(0.0, (n - 1) * (n * h - g * g)))
    return n / (g + rad if g >= 0.0 else g - rad)


@njit(inline="always", **JIT)
def laguerre_done(a, a_prev, x):  # pragma: no cover - compiled
    """Whether a Laguerre chain has converged after the step a (the one before it: a_prev): the
    step itself is below a few units of round-off (relative to x, or absolute against ‖T‖ ~ 1),
    or the next one will be (no prediction after the first step: a_prev = 0). Near a simple root
    the error goes as e_{k+1} ≈ C·e_k³, so the next step is about a·(a/a_prev)³; stopping where 16
    times that is below the same round-off saves the step that would only confirm convergence
    (4.39 → 3.46 steps per matrix on the platform's matrices near G; the extremes at most ~1 ε
    apart from those of the run to a negligible step)."""
    if not (abs(a) > 2.0 * EPS * abs(x) and abs(a) > 8.0 * EPS):
        return True
    r = a / a_prev
    nxt = 16.0 * abs(a) * (r * r * abs(r))
    return not (nxt > 2.0 * EPS * abs(x) and nxt > 8.0 * EPS)


@njit(**JIT)
def laguerre_extremes(d, e2, upper, cap):  # pragma: no cover - compiled
    """(λ_min, λ_max, converged) of the tridiagonal (d, squared sub-diagonal e2, entries of order
    one): Laguerre's method on det(T − x) from x = 0 towards λ_min and from the Gershgorin bound
    ``upper`` towards λ_max, the two chains in one loop (the CPU overlaps them). p, p′, p″ come
    from the three-term recurrence of the leading minors. Stops where the step is below a few
    units of round-off (relative, or absolute against ‖T‖ ~ 1, the accuracy any backward-stable
    method reaches for λ_min); not converged after ``cap`` steps (clustered eigenvalues, where
    Laguerre is only linear), or where the next step is predicted to be that small (laguerre_done).
    A leading minor ≤ 0 at 0 (T not positive definite) gives λ_min = 0."""
    n = d.size
    xl = 0.0
    xh = upper
    done_l = False
    done_h = False
    al_prev = 0.0  # the previous step of each chain (none yet: no prediction)
    ah_prev = 0.0
    for it in range(cap):
        pl, pl0, ql, ql0, rl, rl0 = d[0] - xl, 1.0, -1.0, 0.0, 0.0, 0.0
        ph, ph0, qh, qh0, rh, rh0 = d[0] - xh, 1.0, -1.0, 0.0, 0.0, 0.0
        minor = pl
        for i in range(1, n):
            b = e2[i - 1]
            al = d[i] - xl
            ah = d[i] - xh
            pl, pl0, ql, ql0, rl, rl0 = al * pl - b * pl0, pl, al * ql - pl - b * ql0, ql, al * rl - 2.0 * ql - b * rl0, rl
            ph, ph0, qh, qh0, rh, rh0 = ah * ph - b * ph0, ph, ah * qh - ph - b * qh0, qh, ah * rh - 2.0 * qh - b * rh0, rh
            minor = min(minor, pl)
        if it == 0 and not minor > 0.0:
            done_l = True  # λ_min ≤ 0 (or not a number): xl stays 0
        if not done_l:
            a = laguerre_step(xl, pl, ql, rl, n)
            xl -= a
            done_l = laguerre_done(a, al_prev, xl)
            al_prev = a
        if not done_h:
            a = laguerre_step(xh, ph, qh, rh, n)
            xh -= a
            done_h = laguerre_done(a, ah_prev, xh)
            ah_prev = a
        if done_l and done_h:
            return xl, xh, True
    return xl, xh, False


@njit(**JIT)
def sym_extremes(z, d, e):  # pragma: no cover - compiled
    """(λ_min, λ_max) of a symmetric positive semi-definite n×n matrix (z is overwritten; d, e
    are work arrays); λ_min = 0 where the matrix is not positive definite, (nan, nan) where an
    entry is not finite.

    Householder reduction to tridiagonal form T, scaled by a power of two (exact) so that its
    largest entry is in [½, 1), then Laguerre's method for the two extreme roots of det(T − x)
    (laguerre_extremes: about four steps of two interleaved chains, no division inside the
    recurrences). Where T splits (a sub-diagonal entry negligible: the equal eigenvalues of
    the platform's symmetric poses) or Laguerre is slow to converge (eigenvalues in a
    cluster), the root-free QL iteration finds all n instead (ql_root_free).
    """
    tridiagonalise(z, d, e)
    return tridiagonal_extremes(d, e)


@njit(**JIT)
def tridiagonal_extremes(d, e):  # pragma: no cover - compiled
    """(λ_min, λ_max) of sym_extremes from the tridiagonal form (diagonal d, sub-diagonal e;
    both overwritten)."""
    n = d.size
    anorm = 0.0
    upper = -math.inf
    total = 0.0  # not finite where an entry is not (max() would pass over a nan)
    for i in range(n):
        total += d[i] + e[i]
        anorm = max(anorm, max(abs(d[i]), abs(e[i])))
        upper = max(upper, d[i] + abs(e[i]) + (abs(e[i - 1]) if i > 0 else 0.0))
    if not math.isfinite(total) or not math.isfinite(anorm) or not math.isfinite(upper):
        return math.nan, math.nan
    if anorm == 0.0:
        return 0.0, 0.0
    scale = math.ldexp(1.0, -math.frexp(anorm)[1])
    split = False
    for i in range(n):
        d[i] *= scale
        e[i] = (e[i] * scale) * (e[i] * scale)
    for i in range(n - 1):
        split = split or e[i] <= EPS2 * abs(d[i] * d[i + 1]) + SAFMIN
    if not split:
        lo, hi, ok = laguerre_extremes(d, e, upper * scale, 12)
        if ok:
            return lo / scale, hi / scale
    lo, hi = ql_root_free(d, e)
    return lo / scale, hi / scale
