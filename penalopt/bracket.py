"""Brackets of the roots of continuous margins, many rows at once (the border search's cheap phase).

``margin_root`` runs Chandrupatla's method on every row of a batch; the margin itself is a
Python callable (a mechanism's), but the bookkeeping of a step (the trial points, the
bracket's update and the next interpolation) is compiled: it runs once per margin call,
and as numpy expressions on a few dozen rows it cost more than the Hunt platform's margin of
one pose.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def margin_root(margin, t_lo, t_hi, m_lo, m_hi, i_hi, tol_t, max_steps):
    """Brackets of the root of a margin (≥ 0 on the feasible side), one row per bracket, all at once.

    Chandrupatla's method (Chandrupatla 1997): inverse quadratic interpolation through the last
    three points where the margin is close enough to quadratic there, bisection where it is not,
    each trial point at least half a tolerance inside the bracket (so that a point next to the
    root closes the bracket in one more step). ``margin(t, r)`` gives the margins and
    least-margin configurations at the points t of rows r. ``m_lo ≥ 0 > m_hi`` at the ends; the
    search stops where the bracket is shorter than ``tol_t``. A bisection is forced whenever two
    steps did not halve the bracket, so a row needs at most about twice a bisection's steps (it
    fires on about 4 % of the Hunt GA's rays); a row still open after ``max_steps`` goes to the
    model search.

    Returns (t_in, t_out, i_out, steps, found): the ends with margin ≥ 0 and < 0, the
    configuration reported at t_out, the margin calls per row, and whether the row converged
    (a NaN margin or ``max_steps`` without convergence: not found).
    """
    k = t_lo.size
    # a: the newest point, b: the other end of the bracket, c: the point a or b replaced
    a, fa = np.array(t_hi, dtype=float), np.array(m_hi, dtype=float)
    ia = np.array(i_hi, dtype=np.int64)
    b, fb, ib = np.array(t_lo, dtype=float), np.array(m_lo, dtype=float), np.full(k, -1, dtype=np.int64)
    c, fc = a.copy(), fa.copy()
    tol_t = np.array(tol_t, dtype=float)
    frac = np.full(k, 0.5)
    steps = np.zeros(k, dtype=np.int64)
    found = np.abs(a - b) <= tol_t
    failed = np.zeros(k, dtype=bool)
    width0 = np.full(k, np.inf)
    width1 = np.full(k, np.inf)  # bracket widths one and two steps ago
    state = (a, fa, ia, b, fb, ib, c, fc, frac, steps, found, failed, width0, width1, tol_t)
    for _ in range(max_steps):
        r = np.flatnonzero(~found & ~failed)
        if r.size == 0:
            break
        xt = _trial_points(r, a, b, frac, width1, tol_t)
        ft, it = margin(xt, r)
        _take_step(r, xt, np.asarray(ft, dtype=float), np.asarray(it, dtype=np.int64), *state)
    inside = fa >= 0
    t_in = np.where(inside, a, b)
    t_out = np.where(inside, b, a)
    i_out = np.where(inside, ib, ia)
    return t_in, t_out, i_out, steps, found & ~failed


@njit(cache=True, error_model="numpy")
def _trial_points(r, a, b, frac, width1, tol_t):
    """The next trial point of each open row r: a + f·(b − a), f the interpolation's (or ½ where
    the last two steps did not halve the bracket), kept at least half a tolerance inside."""
    xt = np.empty(r.size)
    for j in range(r.size):
        k = r[j]
        width = abs(b[k] - a[k])
        f = 0.5 if width > 0.5 * width1[k] else frac[k]
        lim = min(0.5, 0.5 * tol_t[k] / width)
        f = min(max(f, lim), 1.0 - lim)
        xt[j] = a[k] + f * (b[k] - a[k])
    return xt


@njit(cache=True, error_model="numpy")
def _take_step(r, xt, ft, it, a, fa, ia, b, fb, ib, c, fc, frac, steps, found, failed, width0, width1, tol_t):
    """The bracket of each row r after its margin ft at xt: the newest point becomes a, the end of
    the other sign b, the point dropped c; then the inverse quadratic interpolation's fraction
    for the next step where it is safe (Chandrupatla's test), ½ where it is not."""
    for j in range(r.size):
        k = r[j]
        width = abs(b[k] - a[k])
        steps[k] += 1
        bad = not math.isfinite(ft[j])
        if bad:
            failed[k] = True
        if (ft[j] >= 0) == (fa[k] >= 0):
            c[k], fc[k] = a[k], fa[k]
        else:
            c[k], fc[k] = b[k], fb[k]
            b[k], fb[k], ib[k] = a[k], fa[k], ia[k]
        a[k], fa[k], ia[k] = xt[j], ft[j], it[j]
        width1[k], width0[k] = width0[k], width
        found[k] = not bad and abs(b[k] - a[k]) <= tol_t[k]
        xi = (a[k] - b[k]) / (c[k] - b[k])
        phi = (fa[k] - fb[k]) / (fc[k] - fb[k])
        one_phi = 1.0 - phi
        iqi = phi * phi < xi and one_phi * one_phi < 1.0 - xi
        t_iqi = (fa[k] / (fb[k] - fa[k]) * fc[k] / (fb[k] - fc[k])
                 + (c[k] - a[k]) / (b[k] - a[k]) * fa[k] / (fc[k] - fa[k]) * fb[k] / (fc[k] - fb[k]))
        frac[k] = t_iqi if (iqi and math.isfinite(t_iqi)) else 0.5
