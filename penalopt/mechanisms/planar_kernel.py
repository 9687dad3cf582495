"""Compiled continuation for planar linkages: the same arithmetic as the protocol's numpy path.

The description is flattened into integer tables (placement order, joint kinds, the
joints each one hangs on, the links), and every number that depends on the design
into per-design arrays; then each design follows the driver with Newton–Raphson
(eq. 11) on h/scale and the predictor dv = −J_v⁻¹ J_u du (eq. 8), as
``LoopMechanism.solve`` does. It is numba's, one design at a time: for linkages the
numpy path's cost is its per-call overhead (a few small arrays per joint and link,
at every Newton step of every driver value), which the compiled loop does not pay.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..engine.linalg import solve  # x = a⁻¹ b with partial pivoting, False where a is singular

GROUND, CRANK, REVOLUTE, SLIDER, POINT = 0, 1, 2, 3, 4
DEG = np.pi / 180.0


@njit(cache=True, nogil=True, error_model="numpy")
def _positions(kind, ref_a, ref_b, slot, driven, order, xy, dirs, pt, crank_r, crank_phase, u, v, m,
               pos, dv, du):  # pragma: no cover - compiled
    """Joint positions and their derivatives in v and u, in placement order (one design)."""
    for jj in range(order.size):
        j = order[jj]
        k = kind[j]
        for c in range(2):
            for q in range(m):
                dv[j, c, q] = 0.0
            du[j, c] = 0.0
        if k == GROUND:
            pos[j, 0] = xy[j, 0]
            pos[j, 1] = xy[j, 1]
        elif k == CRANK:
            a = ref_a[j]
            ang = (u + crank_phase) * DEG
            ca, sa = np.cos(ang), np.sin(ang)
            pos[j, 0] = pos[a, 0] + crank_r * ca
            pos[j, 1] = pos[a, 1] + crank_r * sa
            du[j, 0] = -crank_r * sa * DEG
            du[j, 1] = crank_r * ca * DEG
        elif k == REVOLUTE:
            s = slot[j]
            pos[j, 0] = v[s]
            pos[j, 1] = v[s + 1]
            dv[j, 0, s] = 1.0
            dv[j, 1, s + 1] = 1.0
        elif k == SLIDER:
            t = u if driven[j] else v[slot[j]]
            pos[j, 0] = xy[j, 0] + t * dirs[j, 0]
            pos[j, 1] = xy[j, 1] + t * dirs[j, 1]
            if driven[j]:
                du[j, 0] = dirs[j, 0]
                du[j, 1] = dirs[j, 1]
            else:
                dv[j, 0, slot[j]] = dirs[j, 0]
                dv[j, 1, slot[j]] = dirs[j, 1]
        else:  # POINT on the link a → b
            a, b = ref_a[j], ref_b[j]
            wx, wy = pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1]
            rho = np.sqrt(wx * wx + wy * wy)
            ex, ey = wx / rho, wy / rho
            al, le = pt[j, 0], pt[j, 1]
            pos[j, 0] = pos[a, 0] + al * ex - le * ey
            pos[j, 1] = pos[a, 1] + al * ey + le * ex
            # K = M (I − e eᵀ)/ρ with M = [[al, −le], [le, al]]
            d00, d01, d11 = (1 - ex * ex) / rho, -ex * ey / rho, (1 - ey * ey) / rho
            k00, k01 = al * d00 - le * d01, al * d01 - le * d11
            k10, k11 = le * d00 + al * d01, le * d01 + al * d11
            for q in range(m):
                w0, w1 = dv[b, 0, q] - dv[a, 0, q], dv[b, 1, q] - dv[a, 1, q]
                dv[j, 0, q] = dv[a, 0, q] + k00 * w0 + k01 * w1
                dv[j, 1, q] = dv[a, 1, q] + k10 * w0 + k11 * w1
            w0, w1 = du[b, 0] - du[a, 0], du[b, 1] - du[a, 1]
            du[j, 0] = du[a, 0] + k00 * w0 + k01 * w1
            du[j, 1] = du[a, 1] + k10 * w0 + k11 * w1


@njit(cache=True, nogil=True, error_model="numpy")
def _loop(link_a, link_b, lengths, pos, dv, du, h, jv, ju, m):  # pragma: no cover - compiled
    """h = (|P_a − P_b|² − L²)/(2L), J_v and J_u (one design)."""
    for r in range(link_a.size):
        a, b, L = link_a[r], link_b[r], lengths[r]
        dx, dy = pos[a, 0] - pos[b, 0], pos[a, 1] - pos[b, 1]
        h[r] = (dx * dx + dy * dy - L * L) / (2 * L)
        gx, gy = dx / L, dy / L
        for q in range(m):
            jv[r, q] = gx * (dv[a, 0, q] - dv[b, 0, q]) + gy * (dv[a, 1, q] - dv[b, 1, q])
        ju[r] = gx * (du[a, 0] - du[b, 0]) + gy * (du[a, 1] - du[b, 1])


@njit(cache=True, nogil=True, error_model="numpy")
def continuation(kind, ref_a, ref_b, slot, driven, order, link_a, link_b,
                 xy, dirs, pt, crank_r, crank_phase, lengths, scale, v0, inputs, iter_max, tol):  # pragma: no cover
    """(v, J_v, J_u, converged, iterations) over the K driver values for n designs."""
    n, m = v0.shape
    kk = inputs.size
    nj = kind.size
    v_out = np.full((n, kk, m), np.nan)
    jv_out = np.full((n, kk, m, m), np.nan)
    ju_out = np.full((n, kk, m, 1), np.nan)
    converged = np.zeros((n, kk), dtype=np.bool_)
    iterations = np.zeros((n, kk), dtype=np.int64)
    pos = np.zeros((nj, 2))
    dv = np.zeros((nj, 2, m))
    du = np.zeros((nj, 2))
    h = np.zeros(m)
    jv = np.zeros((m, m))
    ju = np.zeros(m)
    step = np.zeros(m)
    work_a = np.zeros((m, m))
    work_b = np.zeros(m)
    for d in range(n):
        guess = v0[d].copy()
        finite = True
        for q in range(m):
            if not np.isfinite(guess[q]):
                finite = False
        if not finite:
            continue
        for i in range(kk):
            u = inputs[i]
            vv = guess.copy()
            it = 0
            ok = False
            while True:
                _positions(kind, ref_a, ref_b, slot, driven, order, xy[d], dirs[d], pt[d], crank_r[d], crank_phase[d],
                           u, vv, m, pos, dv, du)
                _loop(link_a, link_b, lengths[d], pos, dv, du, h, jv, ju, m)
                res = 0.0
                for q in range(m):
                    x = abs(h[q] / scale[d])
                    if not np.isfinite(x):
                        res = np.inf
                    elif x > res:
                        res = x
                if res <= tol:
                    ok = it < iter_max
                    break
                if it >= iter_max:
                    break
                if not solve(jv, h, step, work_a, work_b):  # the same step as on h/scale, J_v/scale
                    break
                for q in range(m):
                    vv[q] -= step[q]
                it += 1
            _positions(kind, ref_a, ref_b, slot, driven, order, xy[d], dirs[d], pt[d], crank_r[d], crank_phase[d],
                       u, vv, m, pos, dv, du)
            _loop(link_a, link_b, lengths[d], pos, dv, du, h, jv, ju, m)
            v_out[d, i] = vv
            jv_out[d, i] = jv
            ju_out[d, i, :, 0] = ju
            converged[d, i] = ok
            iterations[d, i] = it
            if not ok:
                break
            if i + 1 < kk:
                # predictor, eq. (8): dv = −J_v⁻¹ J_u du (0 where J_v is singular)
                if solve(jv, ju, step, work_a, work_b):
                    for q in range(m):
                        guess[q] = vv[q] - step[q] * (inputs[i + 1] - u)
                else:
                    guess[:] = vv
    return v_out, jv_out, ju_out, converged, iterations
