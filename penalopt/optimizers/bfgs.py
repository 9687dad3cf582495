"""BFGS (scipy) on the penalised objective, gradients by batched finite differences.

Unconstrained: the penalty is what keeps it in the box and on the feasible
side. See gradient.py for the stencil and lbfgsb.py for the bounded variant.
"""

from __future__ import annotations

from pydantic import Field

from .base import register
from .gradient import GradientOptions, QuasiNewton


class BFGSOptions(GradientOptions):
    xrtol: float = Field(0.0, ge=0, description="scipy's xrtol: relative step size at stop")


@register
class BFGS(QuasiNewton):
    name = "bfgs"
    Options = BFGSOptions
    method = "BFGS"

    def scipy_options(self) -> dict:
        return {"gtol": self.options.gtol, "xrtol": self.options.xrtol}
