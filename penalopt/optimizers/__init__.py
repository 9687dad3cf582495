"""Optimiser registry: a YAML ``optimizer: {name: …}`` resolves here.

The built-in optimisers are known by name (penalopt.registry.BUILT_IN); a module (and scipy
or cma behind it) is imported when a study first names it, so that the names can be listed
and checked cheaply.
"""

from __future__ import annotations

from .base import OPTIMIZERS, OptimizerOptions, OptimizerOutcome, Problem, Termination, register

__all__ = ["OPTIMIZERS", "OptimizerOptions", "OptimizerOutcome", "Problem", "Termination", "register"]
