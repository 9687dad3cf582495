"""Pareto dominance, non-dominated sorting and the hypervolume, for minimised objectives.

Every function takes an (n, m) array of costs (all objectives minimised; a
maximised objective enters as its negative) and knows nothing else of a study.

The hypervolume is the Lebesgue measure of the region dominated by the points
and bounded by a reference point r (only points strictly better than r in every
objective count). Two objectives: one sweep over the points sorted by the
first. More: the exact slicing algorithm (HSO, While et al. 2006): sort by the
last objective, and add each slab between two consecutive values times the
(m − 1)-dimensional hypervolume of the points below it. Exponential in m in the
worst case, fine for the few objectives and small fronts of a design study.

The distance of a front A to a reference front R: IGD, the mean over r in R of the
Euclidean distance from r to the nearest a in A; IGD+ (Ishibuchi et al. 2015), the same
with d+(a, r) = ‖max(a − r, 0)‖, which counts only where a is worse than r and so never
rewards a front for lying beyond R (it is weakly Pareto compliant; IGD is not).
"""

from __future__ import annotations

import numpy as np


def dominates(a: np.ndarray, b: np.ndarray) -> bool:
    """a dominates b: no worse in every objective and better in one."""
    return bool(np.all(a <= b) and np.any(a < b))


def non_dominated(costs: np.ndarray) -> np.ndarray:
    """Mask of the rows no other row dominates (duplicates of a non-dominated row all kept)."""
    f = np.asarray(costs, dtype=float)
    n = f.shape[0]
    keep = np.ones(n, dtype=bool)
    for i in range(n):
        if not keep[i]:
            continue
        # rows i dominates are out; i is out if any row dominates it
        no_worse = np.all(f[i] <= f, axis=1)
        better = np.any(f[i] < f, axis=1)
        keep &= ~(no_worse & better)
        if np.any(np.all(f <= f[i], axis=1) & np.any(f < f[i], axis=1)):
            keep[i] = False
    return keep


def non_dominated_sort(costs: np.ndarray) -> list[np.ndarray]:
    """Fronts of Deb's fast non-dominated sorting: indices of front 0, front 1, …, each ascending."""
    f = np.asarray(costs, dtype=float)
    n = f.shape[0]
    if n == 0:
        return []
    le = np.all(f[:, None, :] <= f[None, :, :], axis=2)
    lt = np.any(f[:, None, :] < f[None, :, :], axis=2)
    dom = le & lt  # dom[i, j]: i dominates j
    count = dom.sum(axis=0)  # how many dominate j
    fronts = []
    current = np.flatnonzero(count == 0)
    while current.size:
        fronts.append(current)
        count = count - dom[current].sum(axis=0)
        count[current] = -1  # placed
        current = np.flatnonzero(count == 0)
    return fronts


def hypervolume(costs: np.ndarray, reference: np.ndarray) -> float:
    """Exact hypervolume of ``costs`` (n, m) with respect to ``reference`` (m,), minimisation."""
    r = np.asarray(reference, dtype=float)
    f = np.asarray(costs, dtype=float).reshape(-1, r.size)
    f = f[np.all(np.isfinite(f), axis=1) & np.all(f < r, axis=1)]
    if f.shape[0] == 0:
        return 0.0
    return float(_hv(f[non_dominated(f)], r))


def _hv(f: np.ndarray, r: np.ndarray) -> float:
    m = r.size
    if m == 1:
        return float(r[0] - f[:, 0].min())
    if m == 2:
        f = f[np.lexsort((f[:, 1], f[:, 0]))]
        volume, best_y = 0.0, r[1]
        for x, y in f:
            if y < best_y:
                volume += (r[0] - x) * (best_y - y)
                best_y = y
        return volume
    f = f[np.argsort(f[:, -1], kind="stable")]
    volume = 0.0
    for i in range(f.shape[0]):
        top = f[i + 1, -1] if i + 1 < f.shape[0] else r[-1]
        depth = top - f[i, -1]
        if depth > 0:
            slab = f[: i + 1, :-1]
            volume += depth * _hv(slab[non_dominated(slab)], r[:-1])
    return volume


def contributions(costs: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Each point's exclusive hypervolume: the total less the total without it."""
    f = np.asarray(costs, dtype=float)
    total = hypervolume(f, reference)
    return np.array([total - hypervolume(np.delete(f, i, axis=0), reference) for i in range(f.shape[0])])


def _distances_to(costs: np.ndarray, reference: np.ndarray, plus: bool) -> np.ndarray:
    """(|R|,) distance from each reference point to its nearest point of ``costs`` (inf for no points)."""
    r = np.asarray(reference, dtype=float)
    a = np.asarray(costs, dtype=float).reshape(-1, r.shape[-1])
    if a.shape[0] == 0:
        return np.full(r.shape[0], np.inf)
    gap = a[None, :, :] - r[:, None, :]  # (|R|, |A|, m): a − r
    if plus:
        gap = np.maximum(gap, 0.0)
    return np.sqrt((gap * gap).sum(axis=2)).min(axis=1)


def igd(costs: np.ndarray, reference: np.ndarray) -> float:
    """Inverted generational distance of ``costs`` (n, m) to the ``reference`` front (k, m), minimisation."""
    return float(_distances_to(costs, reference, plus=False).mean())


def igd_plus(costs: np.ndarray, reference: np.ndarray) -> float:
    """IGD+ of ``costs`` (n, m) to the ``reference`` front (k, m), minimisation."""
    return float(_distances_to(costs, reference, plus=True).mean())
