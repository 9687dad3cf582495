"""The compiled continuation engine: a mechanism's scalar functions, closed over a configuration tree.

    from penalopt.engine import EngineMechanism, jit, sequence_tree, grid_tree

``EngineMechanism`` is the base of a mechanism written as per-design scalar functions
(residual, optional Jacobians, checks returning margins, per-configuration quantities with
reducers); penalopt compiles them with numba into one kernel per mechanism, which runs
Newton–Raphson with the predictor of eq. (8) over the tree, the conditioning test, the
checks and the first failure in tree order, in parallel over designs (docs/engine.md).

The names are imported on first use, so that the compiled helpers of ``penalopt.engine.linalg``
can be imported by the mechanisms' own kernels without importing the mechanisms first.
"""

_LAZY = {
    "EngineMechanism": "mechanism",
    "jit": "build",
    "grid_points": "tree",
    "grid_tree": "tree",
    "sequence_tree": "tree",
    "split_subtrees": "tree",
    "tree_order": "tree",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
