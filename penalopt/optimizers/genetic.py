"""Binary-coded genetic algorithm, set up the way section 5.2 of the paper runs it.

Coding
    Each parameter is an unsigned integer k of ``bits`` bits (32 in the paper),
    most significant bit first; the chromosome is the concatenation of the
    genes in parameter order. A gene decodes to

        x = lower + k / (2**bits − 1) · (upper − lower)

    so the all-zeros gene is the lower bound and the all-ones gene the upper
    bound, both exactly (the all-ones case is set to ``upper`` explicitly,
    because ``lower + 1.0·(upper − lower)`` can miss ``upper`` by one ulp in
    floating point). Decoded designs are therefore always inside the bounds;
    the penalised objective still handles the designs that do not assemble.

One generation (population N, 200 in the paper)
    1. The whole population is evaluated in one batch, then the generation is
       closed with ``problem.end_iteration()``.
    2. Tournament selection: N/2 times, two distinct individuals are drawn at
       random and the one of lower cost is kept with probability
       ``p_tournament`` (0.9), the other one otherwise.
    3. The selected parents are paired in the order they were drawn (which is
       already random) and each pair gives two children by two-point
       crossover (with probability ``p_crossover``; otherwise the children are
       copies of their parents).
    4. Next population = the N/2 selected parents followed by their N/2
       children; bit-flip mutation with probability ``p_mutation`` (0.01) per
       bit is then applied to all of it.

Reading of "half a population on which crossovers are performed"
    The paper says the tournament "generates half a population on which
    crossovers are performed" and does not say how the full size is restored.
    We read it as: the selected half population is kept, and crossing it over
    (pairs → two children each) produces the other half. This is the only
    reading in which the counts close without an extra, unstated step: N/2
    parents make N/4 pairs, which make N/2 children, and parents plus children
    make N again. Keeping only the children would give N/2 individuals, and
    restoring N would need each pair to be crossed twice, or a second round of
    selection, neither of which the paper mentions. A side effect of this
    reading is that the tournament winners survive intact until mutation, so
    good chromosomes are not always destroyed by crossover even though the
    crossover probability is 1.

Elitism
    The paper mentions no elitism, so ``elitism`` defaults to 0. With
    ``elitism = e > 0`` the e best individuals of the evaluated generation are
    copied unmutated over the last e rows of the next population. The best
    design found is recorded by the Problem in any case.

Initial population
    With ``include_start`` (default) the first individual is the start point
    x0, encoded to the nearest grid point; the others are uniform random bits.

Budget
    Every generation is one call of ``problem.evaluate`` with the whole
    population, except that the last generation is cut to the evaluations left
    when ``max_evaluations`` would be overrun (the run stops after it anyway).

All random numbers come from the Generator passed to ``run``; the operators
are vectorised over the population with numpy.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from .base import BUDGET_STOPS, OptimizerOutcome, PolishOptions, Problem, register
from .polish import polish_best


class GeneticOptions(PolishOptions):
    population: int = Field(200, ge=4, description="individuals per generation (section 5.2: 200)")
    bits: int = Field(32, ge=1, le=52, description="bits coding each parameter over its bounds (section 5.2: 32)")
    p_tournament: float = Field(0.9, ge=0, le=1,
                                description="probability that a tournament of two keeps the better individual (section 5.2: 0.9)")
    p_crossover: float = Field(1.0, ge=0, le=1,
                               description="probability that a pair of parents is crossed (two cut points) rather than copied")
    p_mutation: float = Field(0.01, ge=0, le=1, description="probability of flipping each bit (section 5.2: 0.01)")
    elitism: int = Field(0, ge=0,
                         description="best individuals copied unchanged into the next generation (0: the paper mentions none)")
    include_start: bool = Field(True, description="put the start point in the initial population (the rest is random)")


# -- coding ------------------------------------------------------------------------------
def _weights(bits: int) -> np.ndarray:
    return (np.uint64(1) << np.arange(bits - 1, -1, -1, dtype=np.uint64)).astype(np.uint64)


def gene_integers(chromosomes: np.ndarray, n_params: int, bits: int) -> np.ndarray:
    """Integer value k of every gene: (pop, n_params*bits) bits → (pop, n_params) uint64."""
    b = np.asarray(chromosomes, dtype=np.uint64).reshape(-1, n_params, bits)
    return (b * _weights(bits)).sum(axis=-1, dtype=np.uint64)


def decode(chromosomes: np.ndarray, lower: np.ndarray, upper: np.ndarray, bits: int) -> np.ndarray:
    """Designs (pop, n_params) in the parameters' units; all-0 / all-1 genes give lower / upper exactly."""
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    k = gene_integers(chromosomes, lower.size, bits)
    top = np.uint64((1 << bits) - 1)
    t = k.astype(float) / float(top)
    x = lower + t * (upper - lower)
    return np.where(k == top, upper, x)


def encode(designs: np.ndarray, lower: np.ndarray, upper: np.ndarray, bits: int) -> np.ndarray:
    """Nearest chromosomes (rows of uint8 bits) of designs; values outside the bounds are clamped."""
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    x = np.atleast_2d(np.asarray(designs, dtype=float))
    top = (1 << bits) - 1
    t = np.clip((x - lower) / (upper - lower), 0.0, 1.0)
    k = np.rint(t * top).astype(np.uint64)
    out = ((k[..., None] >> np.arange(bits - 1, -1, -1, dtype=np.uint64)) & np.uint64(1)).astype(np.uint8)
    return out.reshape(x.shape[0], lower.size * bits)


# -- operators ---------------------------------------------------------------------------
def tournament(cost: np.ndarray, n_select: int, p_better: float, rng: np.random.Generator,
               *, details: bool = False):
    """Indices of ``n_select`` individuals, each the winner of a tournament of two.

    # section 5.2: tournament of two, the better one kept with probability 0.9
    The two contestants are distinct; on equal costs the first drawn counts
    as the better. With ``details`` also returns the two contestant arrays.
    """
    cost = np.asarray(cost, dtype=float)
    n = cost.size
    first = rng.integers(0, n, size=n_select)
    second = rng.integers(0, n - 1, size=n_select)
    second = second + (second >= first)  # distinct from first, uniform over the others
    first_better = cost[first] <= cost[second]
    better = np.where(first_better, first, second)
    worse = np.where(first_better, second, first)
    keep_better = rng.random(n_select) < p_better
    chosen = np.where(keep_better, better, worse)
    if details:
        return chosen, first, second
    return chosen


def crossover_cuts(n_pairs: int, length: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Two distinct cut points per pair, lo < hi in 1..length−1: three non-empty pieces."""
    if length < 3:
        # Too short for three pieces: swap the tail after a single cut instead.
        lo = np.ones(n_pairs, dtype=np.int64)
        return lo, np.full(n_pairs, length, dtype=np.int64)
    a = rng.integers(1, length, size=n_pairs)
    b = rng.integers(1, length - 1, size=n_pairs)
    b = b + (b >= a)  # distinct from a, uniform over the rest
    return np.minimum(a, b), np.maximum(a, b)


def two_point_crossover(a: np.ndarray, b: np.ndarray, rng: np.random.Generator, p_crossover: float = 1.0,
                        *, details: bool = False):
    """Children of row-paired parents a, b: the middle piece [lo, hi) is swapped.

    Pairs not crossed (probability 1 − p_crossover) give copies of their
    parents; for them ``details`` reports lo = hi = 0.
    """
    n_pairs, length = a.shape
    lo, hi = crossover_cuts(n_pairs, length, rng)
    crossed = rng.random(n_pairs) < p_crossover
    lo = np.where(crossed, lo, 0)
    hi = np.where(crossed, hi, 0)
    locus = np.arange(length)
    middle = (locus >= lo[:, None]) & (locus < hi[:, None])
    child1 = np.where(middle, b, a)
    child2 = np.where(middle, a, b)
    if details:
        return child1, child2, lo, hi
    return child1, child2


def mutate(chromosomes: np.ndarray, p_mutation: float, rng: np.random.Generator) -> np.ndarray:
    """Flip each bit independently with probability ``p_mutation`` (a new array)."""
    flips = rng.random(chromosomes.shape) < p_mutation
    return chromosomes ^ flips.astype(chromosomes.dtype)


def next_generation(pop: np.ndarray, cost: np.ndarray, options: GeneticOptions, rng: np.random.Generator) -> np.ndarray:
    """Selection, crossover and mutation: the (evaluated) population → the next one, same size."""
    n = pop.shape[0]
    n_parents = n // 2
    n_children = n - n_parents
    parents = pop[tournament(cost, n_parents, options.p_tournament, rng)]
    # Pair the parents in the order drawn (already random); an odd one out is paired with the first.
    n_pairs = (n_children + 1) // 2
    ia = (2 * np.arange(n_pairs)) % n_parents
    ib = (2 * np.arange(n_pairs) + 1) % n_parents
    c1, c2 = two_point_crossover(parents[ia], parents[ib], rng, options.p_crossover)
    children = np.empty((2 * n_pairs, pop.shape[1]), dtype=pop.dtype)
    children[0::2] = c1
    children[1::2] = c2
    new = np.concatenate([parents, children[:n_children]], axis=0)
    new = mutate(new, options.p_mutation, rng)
    e = min(options.elitism, n)
    if e:
        elite = np.argsort(cost, kind="stable")[:e]
        new[n - e:] = pop[elite]
    return new


def initial_population(problem: Problem, options: GeneticOptions, rng: np.random.Generator) -> np.ndarray:
    length = problem.dim * options.bits
    pop = rng.integers(0, 2, size=(options.population, length), dtype=np.uint8)
    if options.include_start:
        pop[0] = encode(problem.x0, problem.lower, problem.upper, options.bits)[0]
    return pop


@register
class Genetic:
    name = "ga"
    Options = GeneticOptions
    population_at_once = True
    rank_based = True  # tournaments compare costs only

    def __init__(self, options: GeneticOptions):
        self.options = options

    def run(self, problem: Problem, rng: np.random.Generator) -> OptimizerOutcome:
        o = self.options
        pop = initial_population(problem, o, rng)
        generations = 0
        while True:
            remaining = problem.remaining_evaluations()
            batch = pop if remaining is None or remaining >= pop.shape[0] else pop[:remaining]
            cost = problem.evaluate(decode(batch, problem.lower, problem.upper, o.bits))
            generations += 1
            if problem.end_iteration() or batch.shape[0] < pop.shape[0]:
                break
            pop = next_generation(pop, cost, o, rng)
        if problem.stop_reason is None:  # cut generation without a stop reason cannot happen, but be safe
            problem.stop_reason = "max_evaluations"
        if o.polish and problem.stop_reason not in BUDGET_STOPS:
            problem.stop_reason = f"{problem.stop_reason}+polish:{polish_best(problem, o, rng)}"
        return OptimizerOutcome(stop_reason=problem.stop_reason,
                                extra={"generations": generations, "chromosome_bits": problem.dim * o.bits})
