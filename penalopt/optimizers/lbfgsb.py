"""L-BFGS-B (scipy) on the penalised objective, gradients by batched finite differences.

Tests the claim that the continuous extension lets gradient methods work:
the penalised function is finite and continuous everywhere, but not
differentiable at the border, where constrained optima sit. See gradient.py
for the stencil. With ``bounds: true`` (default) L-BFGS-B keeps to the box in
unit coordinates; with ``false`` the penalty handles the bounds too.
"""

from __future__ import annotations

from pydantic import Field

from .base import Problem, register
from .gradient import GradientOptions, QuasiNewton


class LBFGSBOptions(GradientOptions):
    bounds: bool = Field(True, description="keep to the box (scipy's bounds, unit coordinates)")
    maxcor: int = Field(10, ge=1, description="scipy's maxcor: corrections kept in the limited-memory model")
    ftol: float = Field(2.220446049250313e-09, ge=0, description="scipy's ftol: relative reduction of the cost at stop")


@register
class LBFGSB(QuasiNewton):
    name = "lbfgsb"
    Options = LBFGSBOptions
    method = "L-BFGS-B"

    def scipy_options(self) -> dict:
        o = self.options
        return {"maxcor": o.maxcor, "ftol": o.ftol, "gtol": o.gtol, "maxfun": 10**9}

    def bounds(self, problem: Problem) -> list[tuple[float, float]] | None:
        return [(0.0, 1.0)] * problem.dim if self.options.bounds else None
