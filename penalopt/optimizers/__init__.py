"""Optimiser registry: a YAML ``optimizer: {name: …}`` resolves here.

The built-in optimisers are declared by name; a module (and scipy or cma behind it) is
imported when a study first names it, so that the names can be listed and checked cheaply.
"""

from __future__ import annotations

from .base import OPTIMIZERS, OptimizerOptions, OptimizerOutcome, Problem, Termination, register

for _name, _ref in {
    "simplex": "penalopt.optimizers.simplex:Simplex",
    "ga": "penalopt.optimizers.genetic:Genetic",
    "es": "penalopt.optimizers.evolution:Evolution",
    "cma": "penalopt.optimizers.cmaes:CMA",
    "de": "penalopt.optimizers.differential:DifferentialEvolution",
    "lbfgsb": "penalopt.optimizers.lbfgsb:LBFGSB",
    "bfgs": "penalopt.optimizers.bfgs:BFGS",
}.items():
    OPTIMIZERS.declare(_name, _ref)

__all__ = ["OPTIMIZERS", "OptimizerOptions", "OptimizerOutcome", "Problem", "Termination", "register"]
