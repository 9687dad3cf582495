"""Closure of kinematic loops: batched Newton–Raphson, conditioning and coupling.

Section 2.1 of the method: the constraints h(u, v; p) = 0 are solved for the
dependent coordinates v at fixed independent coordinates u by
eq. (11)  v <- v - J_v^{-1} h.
Every function here is batched: any leading axes (designs, poses, ...) are
carried through, the last axis (or the last two for matrices) is the
constraint dimension m.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

# A residual function maps v (..., m) to (h (..., m), J_v).  J_v is (..., m, m)
# in general, or (..., m) when the caller declares it diagonal (each
# constraint depends on one dependent coordinate only, as in the Hunt legs).
ResidualFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class NewtonResult:
    """Outcome of a batched Newton–Raphson solve.

    ``converged`` follows the method's test: the residual fell below the
    tolerance after fewer than ``iter_max`` updates (iter < iter_M).
    """

    v: np.ndarray  # (..., m) solution (last iterate where not converged)
    converged: np.ndarray  # (...) bool
    iterations: np.ndarray  # (...) int, updates performed
    residual: np.ndarray  # (...) max |h| at the last iterate
    jv: np.ndarray  # J_v at the last iterate, (..., m, m) or (..., m)


def newton_raphson(
    residual: ResidualFn,
    v0: np.ndarray,
    *,
    iter_max: int = 20,
    tol: float = 1e-10,
    diagonal: bool = False,
) -> NewtonResult:
    """Solve h(v) = 0 for every batch element at once.

    Elements that have converged are frozen; the others take full Newton
    steps. An element whose step is not finite (singular J_v) stops there and
    is reported as not converged.
    """
    v = np.array(v0, dtype=float, copy=True)
    batch_shape = v.shape[:-1]
    iterations = np.zeros(batch_shape, dtype=np.int64)
    converged = np.zeros(batch_shape, dtype=bool)
    failed = np.zeros(batch_shape, dtype=bool)
    h, jv = residual(v)
    for k in range(iter_max + 1):
        res = np.max(np.abs(h), axis=-1)
        res = np.where(np.isfinite(res), res, np.inf)
        converged |= (~failed) & (res <= tol)
        active = ~(converged | failed)
        if k == iter_max or not active.any():
            break
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            if diagonal:
                step = h / jv
            else:
                step = _batched_solve(jv, h)
        bad = ~np.all(np.isfinite(step), axis=-1)
        failed |= active & bad
        active &= ~bad
        v = np.where(active[..., None], v - np.where(bad[..., None], 0.0, step), v)
        iterations += active
        h, jv = residual(v)
    # iter < iter_M: a solve that used all iter_max updates did not converge in time
    converged &= iterations < iter_max
    return NewtonResult(v=v, converged=converged, iterations=iterations, residual=res, jv=jv)


def _batched_solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve a x = b over leading axes; singular systems give NaN, not an exception."""
    out = np.full(b.shape, np.nan)
    det = np.linalg.det(a)
    ok = np.isfinite(det) & (det != 0.0)
    if ok.any():
        out[ok] = np.linalg.solve(a[ok], b[ok][..., None])[..., 0]
    return out


def det_jv(jv: np.ndarray, *, diagonal: bool = False) -> np.ndarray:
    """|det J_v| over the batch (the paper's conditioning test, section 3.1)."""
    if diagonal:
        return np.abs(np.prod(jv, axis=-1))
    return np.abs(np.linalg.det(jv))


def smallest_singular_value(jv: np.ndarray, *, diagonal: bool = False) -> np.ndarray:
    """σ_min(J_v): a second, scale-aware view of how close the loop is to singular."""
    if diagonal:
        return np.min(np.abs(jv), axis=-1)
    return np.linalg.svd(jv, compute_uv=False)[..., -1]


def coupling_matrix(ju: np.ndarray, jv: np.ndarray) -> np.ndarray:
    """B_vu = -J_v^{-1} J_u (eq. 8): v̇ = B_vu u̇.  ju (..., m, n-m), jv (..., m, m)."""
    return -np.linalg.solve(jv, ju)
