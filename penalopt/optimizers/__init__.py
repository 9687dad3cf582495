"""Optimiser registry: a YAML ``optimizer: {name: …}`` resolves here."""

from __future__ import annotations

from . import simplex  # noqa: F401  (registers)
from . import genetic, evolution  # noqa: F401  (register)
from . import cmaes, differential, lbfgsb, bfgs  # noqa: F401  (register)
from . import nsga2, smsemoa  # noqa: F401  (register; pymoo is imported when a run starts)
from .base import OPTIMIZERS, OptimizerOptions, OptimizerOutcome, Problem, Termination, register

__all__ = ["OPTIMIZERS", "OptimizerOptions", "OptimizerOutcome", "Problem", "Termination", "register"]
