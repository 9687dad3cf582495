"""An offset slider-crank driven through a full crank turn: the largest stroke at a least transmission angle.

Crank O→A (radius r, angle θ, the input), rod A→B (length l, angle φ), slider pin B = (s, e)
on a line at offset e from the crank pivot. v = (φ, s), 72 crank angles over a full turn.
Objective: the stroke (largest minus smallest s over the turn), maximised, subject to a
minimum transmission angle μ = acos |sin φ| (the angle between the rod and the normal to the
slide) at every crank angle.

The same mechanism is written twice: ``SliderStroke`` on the numpy protocol (a boolean check)
and ``SliderStrokeEngine`` as compiled scalar functions (penalopt.engine; the check returns a
margin, l·(cos μ_min − |sin φ|) in mm, so that the border search interpolates instead of
bisecting). As l·sin φ = e − r sin θ, that margin is linear in the design at each crank angle:
interpolation finds its zero in about one step, where μ − μ_min, curved in the design, takes
about three calls more per infeasible design.
tests/test_engine.py holds the two equal.
"""

import math

import numpy as np
from pydantic import Field

from penalopt.engine import EngineMechanism
from penalopt.mechanisms import LoopMechanism, MechanismOptions, Objective, Parameter, Threshold

DEG = np.pi / 180.0


class StrokeOptions(MechanismOptions):
    min_transmission_deg: float = Field(40.0, ge=0, lt=90, description="least transmission angle allowed over the turn")
    angles: int = Field(72, ge=2, description="crank angles over the full turn")


class SliderStroke(LoopMechanism):
    name = "slider-stroke"
    parameters = (Parameter("r", "mm", "crank radius |OA|"), Parameter("l", "mm", "rod length |AB|"),
                  Parameter("e", "mm", "offset of the slide from the crank pivot"))
    objectives = {"stroke": Objective("stroke", "max", "mm", "largest minus smallest slider position over the turn")}
    det_threshold = Threshold("det", "mm", 1.0, "|det J_v| = l·|cos φ| at every crank angle")
    reasons = {"transmission_below_min": "the transmission angle is below its minimum at {where}"}
    Options = StrokeOptions
    n_dependent, input_name, input_unit = 2, "theta", "deg"

    def inputs(self):  # crank angles in degrees, a full turn
        return np.arange(self.config.angles) * (360.0 / self.config.angles)

    def input_labels(self):
        return [f"theta={t:.4g}deg" for t in self.inputs()]

    def residual(self, p, u, v):  # the loop O → A → B closes on the slide, mm
        r, l, e = p[:, :1], p[:, 1:2], p[:, 2:]
        th, ph, s = u * DEG, v[:, :1], v[:, 1:]
        return np.hstack([r * np.cos(th) + l * np.cos(ph) - s, r * np.sin(th) + l * np.sin(ph) - e])

    def jacobian_v(self, p, u, v):  # ∂h/∂(φ, s), (n, 2, 2)
        l, ph = p[:, 1], v[:, 0]
        z, one = np.zeros_like(l), np.ones_like(l)
        return np.stack([np.stack([-l * np.sin(ph), -one], -1), np.stack([l * np.cos(ph), z], -1)], -2)

    def jacobian_u(self, p, u, v):  # ∂h/∂θ in mm/deg, (n, 2, 1)
        r, th = p[:, 0], u[:, 0] * DEG
        return np.stack([-r * np.sin(th) * DEG, r * np.cos(th) * DEG], -1)[:, :, None]

    def initial_guess(self, p):  # θ = 0: the rod toward +x, sin φ = e / l
        r, l, e = p.T
        ph = np.arcsin(np.clip(e / l, -1.0, 1.0))
        return np.stack([ph, r + l * np.cos(ph)], -1)

    def checks(self, p, closure):  # μ = acos |sin φ| ≥ μ_min at every crank angle: |sin φ| ≤ cos μ_min
        bound = np.cos(np.radians(self.config.min_transmission_deg))
        return [("transmission_below_min", np.abs(np.sin(closure.v[..., 0])) <= bound)]

    def objective_value(self, name, p, closure):
        s = closure.v[..., 1]
        return s.max(axis=1) - s.min(axis=1)


# -- the same mechanism as compiled scalar functions ---------------------------------------------
# each function takes one design p = (r, l, e), one crank angle u = (θ in degrees,), the dependent
# coordinates v = (φ, s) and the constants c = (cos μ_min,), and fills out


class SliderStrokeEngine(EngineMechanism):
    name = "slider-stroke-engine"
    parameters = SliderStroke.parameters
    objectives = SliderStroke.objectives
    det_threshold = SliderStroke.det_threshold
    reasons = SliderStroke.reasons
    Options = SliderStroke.Options
    n_dependent, input_name, input_unit = 2, "theta", "deg"
    check_codes = ("transmission_below_min",)
    reducers = ("max", "min")  # of the slider position s: the stroke is their difference

    def inputs(self):
        return np.arange(self.config.angles) * (360.0 / self.config.angles)

    def input_labels(self):
        return [f"theta={t:.4g}deg" for t in self.inputs()]

    def constants(self):
        return np.array([np.cos(np.radians(self.config.min_transmission_deg))])

    @staticmethod
    def initial_guess(p, u, c, out):
        ph = math.asin(min(1.0, max(-1.0, p[2] / p[1])))
        out[0] = ph
        out[1] = p[0] + p[1] * math.cos(ph)

    @staticmethod
    def residual(p, u, v, c, out):
        th = u[0] * DEG
        out[0] = p[0] * math.cos(th) + p[1] * math.cos(v[0]) - v[1]
        out[1] = p[0] * math.sin(th) + p[1] * math.sin(v[0]) - p[2]

    @staticmethod
    def jac_v(p, u, v, c, out):
        out[0, 0] = -p[1] * math.sin(v[0])
        out[0, 1] = -1.0
        out[1, 0] = p[1] * math.cos(v[0])
        out[1, 1] = 0.0

    @staticmethod
    def jac_u(p, u, v, c, out):
        th = u[0] * DEG
        out[0, 0] = -p[0] * math.sin(th) * DEG
        out[1, 0] = p[0] * math.cos(th) * DEG

    @staticmethod
    def checks(p, u, v, jv, ju, c, out):  # l·(cos μ_min − |sin φ|) in mm: ≥ 0 exactly where μ ≥ μ_min
        out[0] = p[1] * (c[0] - abs(math.sin(v[0])))

    @staticmethod
    def quantities(p, u, v, jv, ju, c, out):
        out[0] = v[1]
        out[1] = v[1]

    @staticmethod
    def values(p, r, c, out):
        out[0] = r[0] - r[1]
