"""Non-dominated sorting and the hypervolume against hand-computed cases and a brute-force measure."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from penalopt.pareto import dominates, hypervolume, non_dominated, non_dominated_sort


def test_dominance_needs_one_strictly_better_objective():
    assert dominates(np.array([1.0, 2.0]), np.array([1.0, 3.0]))
    assert not dominates(np.array([1.0, 2.0]), np.array([1.0, 2.0]))  # equal: neither dominates
    assert not dominates(np.array([1.0, 3.0]), np.array([2.0, 2.0]))  # a trade-off


def test_non_dominated_sorting_of_a_hand_drawn_set():
    # front 0: (1,5) (2,3) (4,1); front 1: (3,4) (5,2) [(3,4) behind (2,3), (5,2) behind (4,1)];
    # front 2: (5,5) behind (3,4) and (5,2); the repeat of (2,3) sits in front 0 beside it
    f = np.array([[3, 4], [1, 5], [5, 5], [2, 3], [4, 1], [5, 2], [2, 3]], dtype=float)
    fronts = non_dominated_sort(f)
    assert [sorted(x.tolist()) for x in fronts] == [[1, 3, 4, 6], [0, 5], [2]]
    assert non_dominated(f).tolist() == [False, True, False, True, True, False, True]


def test_sorting_agrees_with_the_definition_on_random_sets():
    rng = np.random.default_rng(5)
    for m in (2, 3, 4):
        f = rng.integers(0, 6, size=(40, m)).astype(float)  # small integers: many ties and repeats
        fronts = non_dominated_sort(f)
        assert sorted(np.concatenate(fronts).tolist()) == list(range(40))
        rank = np.empty(40, int)
        for k, fr in enumerate(fronts):
            rank[fr] = k
        for i, j in itertools.permutations(range(40), 2):
            if dominates(f[i], f[j]):
                assert rank[i] < rank[j]
        # each member of front k > 0 is dominated by some member of front k − 1
        for k in range(1, len(fronts)):
            assert all(any(dominates(f[i], f[j]) for i in fronts[k - 1]) for j in fronts[k])


def test_two_objective_hypervolume_by_hand():
    # the staircase (1,3) (2,2) (3,1) under r = (4,4): 3·1 + 2·1 + 1·1 = 6
    f = np.array([[1, 3], [2, 2], [3, 1]], dtype=float)
    assert hypervolume(f, [4, 4]) == 6.0
    # a dominated point and a point beyond r add nothing; a point on r's edge adds nothing
    more = np.vstack([f, [[3, 3], [0.5, 5], [4, 0]]])
    assert hypervolume(more, [4, 4]) == 6.0
    assert hypervolume(np.zeros((0, 2)), [1, 1]) == 0.0


def test_three_objective_hypervolume_by_hand():
    # two boxes from r = (2,2,2): [0,2]×[1,2]×[1,2] (vol 2) and [1,2]×[0,2]×[0,2] (vol 4),
    # overlapping in [1,2]×[1,2]×[1,2] (vol 1): union 5
    f = np.array([[0, 1, 1], [1, 0, 0]], dtype=float)
    assert hypervolume(f, [2, 2, 2]) == 5.0
    # one point: the box's volume
    assert hypervolume(np.array([[0.5, 1.0, 1.5]]), [2, 2, 2]) == pytest.approx(1.5 * 1.0 * 0.5, abs=0)


def _inclusion_exclusion(f: np.ndarray, r: np.ndarray) -> float:
    """The union of the boxes [f_i, r] by inclusion–exclusion: an independent exact measure."""
    total = 0.0
    for k in range(1, len(f) + 1):
        for subset in itertools.combinations(range(len(f)), k):
            corner = f[list(subset)].max(axis=0)
            total += (-1) ** (k + 1) * float(np.prod(np.maximum(r - corner, 0.0)))
    return total


@pytest.mark.parametrize("m", [2, 3, 4])
def test_hypervolume_matches_inclusion_exclusion(m):
    rng = np.random.default_rng(m)
    r = np.ones(m)
    for _ in range(20):
        f = rng.random((8, m))
        # sums of a few hundred products of numbers in [0, 1]: round-off far below 1e-12
        assert hypervolume(f, r) == pytest.approx(_inclusion_exclusion(f, r), abs=1e-12)
