"""The compiled continuation engine: a mechanism's scalar functions, closed over a configuration tree.

    from penalopt.engine import EngineMechanism, jit, sequence_tree, grid_tree

``EngineMechanism`` is the base of a mechanism written as per-design scalar functions
(residual, optional Jacobians, checks returning margins, per-configuration quantities with
reducers); penalopt compiles them with numba into one kernel per mechanism, which runs
Newton–Raphson with the predictor of eq. (8) over the tree, the conditioning test, the
checks and the first failure in tree order, in parallel over designs (docs/engine.md).
"""

from .build import jit
from .mechanism import EngineMechanism
from .tree import grid_points, grid_tree, sequence_tree, tree_order

__all__ = ["EngineMechanism", "grid_points", "grid_tree", "jit", "sequence_tree", "tree_order"]
