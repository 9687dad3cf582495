"""Self-adaptive (μ/ρ, λ) evolution strategy, as used in section 5.2 of the paper.

The paper gives μ = 20 parents, λ = 200 offspring, Gaussian mutation and
discrete recombination, and refers to Bäck & Schwefel [3] for the rest. The
remaining choices below are the standard ones of that reference.

Coordinates
    The strategy works in unit coordinates z = (x − lower)/(upper − lower)
    (``problem.to_unit`` / ``problem.from_unit``), so that one step size
    means the same fraction of every range (the Hunt platform mixes mm, degrees
    and 1/mm). Offspring outside the bounds are not clipped or repaired: the
    penalised objective gives them a finite, worse value, which is the point of
    the method.

Individuals
    Each individual carries its object variables z (n of them) and its own
    step sizes σ (one per coordinate).

One generation
    1. Recombination, for each of the λ offspring: ρ distinct parents (2 by
       default) are drawn at random among the μ; every coordinate of z is
       copied from one of them chosen at random (discrete recombination), and
       the step sizes are the arithmetic mean of theirs (intermediate
       recombination, the usual pairing with discrete recombination of the
       object variables: averaging step sizes damps their random walk).
    2. Mutation, log-normal self-adaptation: σ_i ← σ_i·exp(τ'·N + τ·N_i) with
       one N(0, 1) number N shared by the whole individual and one N_i per
       coordinate, σ_i floored at ``sigma_min``; then z_i ← z_i + σ_i·N'_i.
       Defaults τ' = 1/sqrt(2n), τ = 1/sqrt(2·sqrt(n)).
    3. The λ offspring are evaluated in one batch and the generation is closed
       with ``problem.end_iteration()``.
    4. Selection of the next μ parents: the best μ offspring (comma selection,
       the default: parents live one generation, which lets the step sizes
       adapt) or the best μ of parents and offspring together (plus
       selection, elitist).

Initial parents
    The first parent is the start point x0 itself; the other μ − 1 are x0 plus
    N(0, σ0²) perturbations of every unit coordinate (not clipped either). All
    start with σ = σ0 (``sigma0``, 0.1 of each range by default). The initial
    parents are not evaluated: they only seed the first offspring. For plus
    selection they count as infinitely bad, so after the first generation the
    parents are the best μ offspring with either selection (λ ≥ μ is
    required).

Budget
    Every generation is one call of ``problem.evaluate`` with all λ
    offspring, except that the last generation is cut to the evaluations left
    when ``max_evaluations`` would be overrun (the run stops after it anyway).

All random numbers come from the Generator passed to ``run``; the operators
are vectorised over the population with numpy.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from .base import BUDGET_STOPS, OptimizerOutcome, PolishOptions, Problem, register
from .polish import polish_best


class EvolutionOptions(PolishOptions):
    parents: int = Field(20, ge=1, description="μ, parents kept each generation (section 5.2: 20)")
    offspring: int = Field(200, ge=1, description="λ, offspring made and evaluated each generation (section 5.2: 200)")
    rho: int = Field(2, ge=1, description="ρ, parents recombined into each offspring (discrete for z, mean for σ)")
    selection: Literal["comma", "plus"] = Field(
        "comma", description="comma: the next parents are the best offspring; plus: the best of parents and offspring")
    sigma0: float = Field(0.1, gt=0, description="initial step size, as a fraction of each parameter's range")
    sigma_min: float = Field(1e-12, gt=0, description="floor of the step sizes (unit coordinates)")
    tau_global: float | None = Field(None, ge=0, description="τ', learning rate of the shared factor; default 1/sqrt(2n)")
    tau_local: float | None = Field(None, ge=0, description="τ, learning rate per coordinate; default 1/sqrt(2 sqrt(n))")

    @model_validator(mode="after")
    def _sizes(self) -> "EvolutionOptions":
        if self.offspring < self.parents:
            raise ValueError(f"offspring (λ = {self.offspring}) must be at least parents (μ = {self.parents})")
        if self.rho > self.parents:
            raise ValueError(f"rho (ρ = {self.rho}) cannot exceed parents (μ = {self.parents})")
        return self


def learning_rates(n: int, options: EvolutionOptions) -> tuple[float, float]:
    """(τ', τ) for n object variables, the options' values where given."""
    tau_global = options.tau_global if options.tau_global is not None else 1.0 / np.sqrt(2.0 * n)
    tau_local = options.tau_local if options.tau_local is not None else 1.0 / np.sqrt(2.0 * np.sqrt(n))
    return float(tau_global), float(tau_local)


# -- operators ---------------------------------------------------------------------------
def recombine(z: np.ndarray, sigma: np.ndarray, n_offspring: int, rho: int, rng: np.random.Generator,
              *, details: bool = False):
    """λ recombinants of the parents (rows of z and sigma).

    Each recombinant has ρ distinct parents drawn at random; each coordinate of
    z comes from one of them (discrete), its σ is the mean of theirs
    (intermediate). With ``details`` also returns the (λ, ρ) parent indices and
    the (λ, n) index of the donor parent of each coordinate.
    """
    mu, n = z.shape
    # ρ distinct parents per offspring: the first ρ of a random permutation of 0..μ−1
    mates = np.argsort(rng.random((n_offspring, mu)), axis=1)[:, :rho]
    pick = rng.integers(0, rho, size=(n_offspring, n))
    donor = np.take_along_axis(mates, pick, axis=1)
    child_z = z[donor, np.arange(n)]
    child_sigma = sigma[mates].mean(axis=1)
    if details:
        return child_z, child_sigma, mates, donor
    return child_z, child_sigma


def mutate(z: np.ndarray, sigma: np.ndarray, tau_global: float, tau_local: float, sigma_min: float,
           rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Log-normal self-adaptation of σ, then Gaussian steps of z with the new σ."""
    n_rows, n = z.shape
    shared = rng.standard_normal((n_rows, 1))
    own = rng.standard_normal((n_rows, n))
    new_sigma = np.maximum(sigma * np.exp(tau_global * shared + tau_local * own), sigma_min)
    new_z = z + new_sigma * rng.standard_normal((n_rows, n))
    return new_z, new_sigma


def select(parent_z: np.ndarray, parent_sigma: np.ndarray, parent_cost: np.ndarray,
           child_z: np.ndarray, child_sigma: np.ndarray, child_cost: np.ndarray,
           mu: int, selection: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The next μ parents: best of the offspring (comma) or of parents ∪ offspring (plus).

    Ties keep the earlier row (stable sort); with plus, parents come first.
    """
    if selection == "plus":
        z = np.concatenate([parent_z, child_z])
        sigma = np.concatenate([parent_sigma, child_sigma])
        cost = np.concatenate([parent_cost, child_cost])
    elif selection == "comma":
        z, sigma, cost = child_z, child_sigma, child_cost
    else:
        raise ValueError(f"unknown selection {selection!r}")
    best = np.argsort(cost, kind="stable")[:mu]
    return z[best], sigma[best], cost[best]


def initial_parents(problem: Problem, options: EvolutionOptions, rng: np.random.Generator):
    n = problem.dim
    z0 = problem.to_unit(problem.x0)
    z = z0 + options.sigma0 * rng.standard_normal((options.parents, n))
    z[0] = z0
    sigma = np.full((options.parents, n), options.sigma0)
    cost = np.full(options.parents, np.inf)  # not evaluated
    return z, sigma, cost


@register
class Evolution:
    name = "es"
    Options = EvolutionOptions
    population_at_once = True
    rank_based = True  # selection sorts costs only

    def __init__(self, options: EvolutionOptions):
        self.options = options

    def run(self, problem: Problem, rng: np.random.Generator) -> OptimizerOutcome:
        o = self.options
        tau_global, tau_local = learning_rates(problem.dim, o)
        z, sigma, cost = initial_parents(problem, o, rng)
        sigma_history: list[float] = []
        generations = 0
        while True:
            remaining = problem.remaining_evaluations()
            lam = o.offspring if remaining is None else min(o.offspring, remaining)
            child_z, child_sigma = recombine(z, sigma, lam, o.rho, rng)
            child_z, child_sigma = mutate(child_z, child_sigma, tau_global, tau_local, o.sigma_min, rng)
            child_cost = problem.evaluate(problem.from_unit(child_z))
            generations += 1
            stop = problem.end_iteration() or lam < o.offspring
            z, sigma, cost = select(z, sigma, cost, child_z, child_sigma, child_cost, o.parents, o.selection)
            sigma_history.append(float(np.exp(np.log(sigma).mean())))
            if stop:
                break
        if problem.stop_reason is None:  # a cut generation always ends on max_evaluations; be safe
            problem.stop_reason = "max_evaluations"
        if o.polish and problem.stop_reason not in BUDGET_STOPS:
            problem.stop_reason = f"{problem.stop_reason}+polish:{polish_best(problem, o, rng)}"
        return OptimizerOutcome(stop_reason=problem.stop_reason, extra={
            "generations": generations,
            "sigma": sigma.mean(axis=0).tolist(),  # mean step size per coordinate of the final parents
            "sigma_history": sigma_history,  # geometric mean step size of the parents, per generation
            "parents_best_cost": float(cost[0]),
        })
