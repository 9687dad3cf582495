"""Configuration trees: which solved configuration seeds Newton–Raphson at each other one.

A tree is a parent array over K configurations: ``parent[i]`` is the configuration whose
solution (plus the tangent predictor of eq. 8) is the starting point at i, −1 at the root,
whose starting point is the mechanism's initial guess. A motion is the sequence tree
(parent i − 1); a workspace grid is followed outward from a home configuration.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def sequence_tree(n: int) -> np.ndarray:
    """The motion 0, 1, …, n − 1 in order: parent of i is i − 1 (the root is 0)."""
    if int(n) < 1:
        raise ValueError(f"a sequence needs at least one configuration, got {n}")
    return np.arange(-1, int(n) - 1, dtype=np.int64)


def _sizes(axes: Sequence) -> tuple[int, ...]:
    sizes = tuple(int(a) if np.ndim(a) == 0 else len(a) for a in axes)
    if not sizes or min(sizes) < 1:
        raise ValueError(f"every grid axis needs at least one value, got sizes {sizes}")
    return sizes


def grid_points(axes: Sequence[Sequence[float]]) -> np.ndarray:
    """The configurations of a grid, (K, len(axes)), in the order ``grid_tree`` numbers them
    (C order: the last axis varies fastest)."""
    mesh = np.meshgrid(*[np.asarray(a, dtype=float) for a in axes], indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


def grid_tree(axes: Sequence, home: Sequence[int]) -> np.ndarray:
    """The tree of a grid followed from ``home`` (a grid index per axis), Chebyshev ring by ring.

    ``axes``: the values of each axis, or just its size. A configuration at offset c from home
    (in grid steps) lies on ring max|c|; its parent is one step toward home along every axis
    where |c| equals the ring, so it lies on the ring before and the tree's depth is the ring:
    breadth-first from home is ring by ring. The parent array is over the configurations in C
    order (``grid_points``).
    """
    sizes = _sizes(axes)
    home = tuple(int(h) for h in home)
    if len(home) != len(sizes) or any(not 0 <= h < s for h, s in zip(home, sizes)):
        raise ValueError(f"home {home} is not a grid index of sizes {sizes}")
    idx = np.stack([g.ravel() for g in np.meshgrid(*[np.arange(s) for s in sizes], indexing="ij")], axis=1)
    c = idx - np.asarray(home)
    ring = np.max(np.abs(c), axis=1)
    step = np.sign(c) * (np.abs(c) == ring[:, None])
    parent = np.ravel_multi_index(tuple((idx - step).T), sizes).astype(np.int64)
    parent[ring == 0] = -1
    return parent


def tree_order(parent: np.ndarray) -> np.ndarray:
    """Breadth-first order from the root (depth by depth, indices ascending within a depth): every
    configuration comes after its parent. ValueError unless ``parent`` is one tree over 0 … K − 1."""
    parent = np.asarray(parent)
    if parent.ndim != 1 or parent.size < 1 or not np.issubdtype(parent.dtype, np.integer):
        raise ValueError("a tree is a 1-D integer parent array over at least one configuration")
    k = parent.size
    roots = np.flatnonzero(parent == -1)
    if roots.size != 1:
        raise ValueError(f"a tree has exactly one root (parent −1), this one has {roots.size}")
    if np.any((parent < -1) | (parent >= k)):
        raise ValueError(f"parents must be −1 or a configuration index 0 … {k - 1}")
    depth = np.full(k, -1, dtype=np.int64)
    depth[roots[0]] = 0
    frontier = roots
    children = [[] for _ in range(k)]
    for i, p in enumerate(parent):
        if p >= 0:
            children[p].append(i)
    d = 0
    while frontier.size:
        d += 1
        nxt = np.array(sorted(j for i in frontier for j in children[i]), dtype=np.int64)
        depth[nxt] = d
        frontier = nxt
    if np.any(depth < 0):
        raise ValueError(f"configurations {np.flatnonzero(depth < 0)[:5].tolist()} are not reached from the root "
                         "(the parents form a cycle)")
    return np.lexsort((np.arange(k), depth)).astype(np.int64)


def split_subtrees(order: np.ndarray, parent: np.ndarray, parts: int) -> tuple[np.ndarray, np.ndarray]:
    """Share the configurations after the root among ``parts`` threads, whole subtrees each.

    Every configuration but the root descends from one child of the root; a thread takes whole
    child subtrees (largest first, to the least loaded thread), so that each configuration's
    parent is solved before it in the same thread, or is the root. ``order`` is tree_order(parent).
    Returns (orders (parts, L), lengths (parts,)): each row a thread's configurations in the
    global order, padded with −1.
    """
    home = int(order[0])
    npose = order.size
    root = np.empty(npose, dtype=np.int64)  # the child of the root each configuration descends from
    root[home] = -1
    for q in order[1:]:
        p = int(parent[q])
        root[q] = q if p == home else root[p]
    subtrees = [int(r) for r in order[1:] if root[r] == r]
    size = {r: 0 for r in subtrees}
    for q in order[1:]:
        size[int(root[q])] += 1
    load = [0] * parts
    owner = {}
    for r in sorted(subtrees, key=lambda r: (-size[r], r)):
        k = min(range(parts), key=lambda i: (load[i], i))
        owner[r] = k
        load[k] += size[r]
    rows = [[int(q) for q in order[1:] if owner[int(root[q])] == k] for k in range(parts)]
    width = max(1, max(len(r) for r in rows))
    orders = np.full((parts, width), -1, dtype=np.int64)
    for k, r in enumerate(rows):
        orders[k, : len(r)] = r
    return orders, np.array([len(r) for r in rows], dtype=np.int64)
