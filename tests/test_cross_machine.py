"""What holds on every machine, and what holds on one.

Across machines (another CPU feature level, another numpy or numba build), a value computed
through sin, exp, log or LAPACK may differ in its last bits, and a stochastic optimiser's
trajectory drifts from there: such values are checked to a stated tolerance elsewhere (Tables
I–III in test_studies.py, test_hunt.py, test_ejector.py). Two things hold exactly everywhere:

* the design sequence of an optimiser whose own arithmetic is IEEE +, −, ×, ÷, comparisons and
  integer bit operations (the GA's coding and operators, scipy's Nelder–Mead), on an objective
  of the same kind: each of those operations is correctly rounded on any IEEE-754 machine,
  whatever SIMD width numpy dispatches, and numpy's PCG64 stream is defined bit for bit. Those
  sequences are pinned here by digest;
* on one machine, the same study and seed give byte-identical journals (the same holds for any
  number of workers and for a resumed run: test_scale.py, test_kill_resume.py).

The CPU guard of `.ci/run` runs this file (with the whole default suite) again with numpy on its
baseline loops and numba compiling for a generic CPU; docs/testing.md says how.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from penalopt.optimizers.base import Problem, Termination
from penalopt.optimizers.genetic import Genetic, GeneticOptions
from penalopt.optimizers.simplex import Simplex, SimplexOptions
from shortrun import SHIPPED, short_run

LOWER, UPPER = np.array([0.0, -5.0, 10.0]), np.array([1.0, 5.0, 30.0])
X0 = np.array([0.8, 2.0, 25.0])


def polynomial(x: np.ndarray) -> np.ndarray:
    """A Rosenbrock-like valley in unit coordinates, element by element (no reductions whose order a
    SIMD loop could change, no transcendental function)."""
    z = (np.atleast_2d(x) - LOWER) / (UPPER - LOWER)
    a = z[:, 1] - z[:, 0] * z[:, 0]
    b = z[:, 2] - z[:, 1] * z[:, 1]
    return 100.0 * a * a + (0.3 - z[:, 0]) * (0.3 - z[:, 0]) + 100.0 * b * b + (0.4 - z[:, 1]) * (0.4 - z[:, 1])


def design_sequence(optimizer, max_evaluations: int, seed: int = 7) -> tuple[np.ndarray, Problem]:
    batches: list[np.ndarray] = []

    def cost(x):
        batches.append(np.array(x, dtype=np.float64, copy=True))
        return polynomial(x)

    p = Problem(cost, LOWER, UPPER, X0, Termination(max_evaluations=max_evaluations))
    optimizer.run(p, np.random.default_rng(seed))
    return np.concatenate(batches), p


def digest(designs: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(designs, dtype="<f8").tobytes()).hexdigest()[:16]


# Pinned once; valid on any IEEE-754 machine for the reason in the module's doc. A change of the
# GA's operators or of the simplex's steps moves them deliberately (update the pin, say why).
GA_SEQUENCE = "088ac984bf0b63a3"
SIMPLEX_SEQUENCE = "ab9ea782cf2918ee"


def test_ga_design_sequence_is_the_same_on_every_machine():
    designs, p = design_sequence(Genetic(GeneticOptions(population=20, bits=24)), 200)
    assert designs.shape == (200, 3)
    # every design is on the 24-bit grid of the box: the coding's own invariant, independent of the pin
    k = (designs - LOWER) / (UPPER - LOWER) * (2**24 - 1)
    assert np.all(np.abs(k - np.round(k)) < 1e-6)  # k < 2^24: a grid point is exact up to 2^-28 relative
    assert digest(designs) == GA_SEQUENCE


def test_simplex_design_sequence_is_the_same_on_every_machine():
    designs, p = design_sequence(Simplex(SimplexOptions(restarts=1)), 300)
    # the cost at X0 is 7.46; 300 evaluations must have gone a long way down the valley
    assert p.best_cost < polynomial(X0)[0] / 10
    assert digest(designs) == SIMPLEX_SEQUENCE


@pytest.mark.parametrize("config", SHIPPED)
def test_same_study_and_seed_give_byte_identical_journals_on_one_machine(tmp_path, config):
    first = short_run(config, tmp_path / "a")
    assert short_run(config, tmp_path / "b") == first
