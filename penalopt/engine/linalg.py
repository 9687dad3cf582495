"""Compiled linear algebra and conditioning of small dense systems, shared by the engine's kernels.

Mechanism-independent (unlike kernel.py, a template per mechanism), so it is an ordinary
module, compiled once and cached by numba like any other.
"""

import math

import numpy as np
from numba import njit

PARTITIONED, SCALED, GLOBAL = 0, 1, 2  # the conditioning tests, as the settings array gives them
JIT = dict(cache=True, nogil=True, error_model="numpy")  # the engine's numba options; never fastmath: NaN must stay NaN


@njit(**JIT)
def solve(a, b, x, w, r):  # pragma: no cover - compiled
    """x = a⁻¹ b by Gaussian elimination with partial pivoting (w, r: work arrays); False where a
    is singular (a zero or non-finite pivot) or x is not finite. A diagonal a (each leg of a
    parallel robot its own equation) is divided out directly: the elimination would do the
    same arithmetic on zeros, so the result is the same to the bit."""
    m = b.size
    diagonal = True
    for i in range(m):
        for q in range(m):
            if i != q and a[i, q] != 0.0:
                diagonal = False
                break
        if not diagonal:
            break
    if diagonal:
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


@njit(**JIT)
def inverse_condition(j, weights):  # pragma: no cover - compiled
    """1/κ₂ of j·diag(weights) (σ_min/σ_max over min(m, k) singular values, in [0, 1]); 0 where
    it is not finite (a singular or non-finite j): the dexterity of a kinematic Jacobian.

    One-sided Jacobi (Hestenes): plane rotations make the columns (or, for a wide matrix, the
    rows) mutually orthogonal, and the singular values are then their norms. It keeps high
    relative accuracy in σ_min and needs no workspace from LAPACK, whose call dominated the
    index's cost on 6 × 6 matrices."""
    m, k = j.shape
    wide = m < k
    nc, nr = (m, k) if wide else (k, m)
    a = np.empty((nc, nr))  # the vectors to orthogonalise, one per row
    for r in range(m):
        for t in range(k):
            x = j[r, t] * weights[t]
            if not math.isfinite(x):
                return 0.0
            if wide:
                a[r, t] = x
            else:
                a[t, r] = x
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
