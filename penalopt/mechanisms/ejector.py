"""The planar ball ejector of section 4, modelled as a slider-crank.

A ball (radius R, mass M) rolls up a slope of 30°; an arm of length l, pivoted
at P = (−x, z) (eq. 15's sign convention), pushes it at the contact point S over the stroke u ∈ [0, L].
Independent coordinate u = |OC| (ball position), dependent coordinate v (arm
angle). Loop closure, eq. (15):

    h(u, v) = (u√3/2 + x + l cos v)² + (u/2 − z + l sin v)² − R²

Designs are given in cm (as in Table I) and computed in SI units. The model is written twice:
``PlanarEjector`` (the mechanism ``ejector``) as the compiled engine's scalar functions
(penalopt.engine, docs/engine.md), and ``EjectorReference`` on the numpy loop-closure protocol,
the reference that ``mechanism.options.kernel: numpy`` runs; tests/test_ejector.py holds them equal.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from pydantic import Field, field_validator

from ..engine.build import jit
from ..engine.mechanism import EngineMechanism
from .base import Capabilities, MechanismOptions, Objective, Parameter, Threshold
from .loop import Closure, LoopMechanism

SQRT3 = np.sqrt(3.0)
CM = 0.01  # m per cm
TINY = float(np.finfo(float).tiny)


class EjectorOptions(MechanismOptions):
    ball_radius_m: float = Field(0.07, gt=0, description="ball radius R")
    ball_mass_kg: float = Field(0.3, gt=0, description="ball mass M")
    stroke_m: float = Field(0.2, gt=0, description="stroke L over which the arm pushes")
    slope_deg: float = Field(30.0, description="slope of the ball's track (eq. 15 is written for 30°)")
    gravity_m_s2: float = Field(9.81, gt=0)
    final_speed_m_s: float = Field(0.4, description="max_torque: constant acceleration reaching this speed at the stroke end")
    torque_n_m: float = Field(1.4, description="final_velocity: constant arm torque")
    stroke_points: int = Field(101, ge=2, description="configurations along the stroke")
    kernel: Literal["compiled", "numpy"] = Field(
        "compiled", description="compiled (the engine, penalopt.engine) or numpy (the loop-closure protocol, the reference)")

    @field_validator("slope_deg")
    @classmethod
    def _thirty(cls, v: float) -> float:
        if float(v) != 30.0:
            # eq. (15) hard-codes the 30° slope (√3/2, 1/2); other slopes would need the general form
            raise ValueError("only 30 is supported (eq. 15 is written for a 30° slope)")
        return v


THRESHOLDS = (Threshold("ju", "m", 1e-3, "J_u (eq. 16) must stay at or above this: the arm pushes, never pulls (eq. 23)"),)


class _Ejector:
    """What both versions share: the declarations, the stroke, the numpy formulas of eqs. (15)–(17)
    (the reference's physics, and the tests' and the drawing's), the drawing."""

    name = "ejector"
    capabilities = Capabilities(drawing=True)
    description = "planar ball ejector (slider-crank), section 4 of the method"
    parameters = (
        Parameter("x", "cm", "horizontal coordinate of the arm pivot P (eq. 15 sign convention)"),
        Parameter("z", "cm", "vertical coordinate of the arm pivot P"),
        Parameter("l", "cm", "arm length |PS|"),
    )
    objectives = {
        "max_torque": Objective(
            "max_torque", "min", "N·m", "largest arm torque over the stroke for a constant acceleration (eq. 20)"
        ),
        "final_velocity": Objective(
            "final_velocity", "max", "m/s", "ball speed at the end of the stroke under a constant torque (eq. 21)"
        ),
    }
    det_threshold = Threshold("jv", "m²", 6e-3, "|J_v| (eq. 17) must stay at or above this over the stroke (eq. 22)")
    reasons = {
        "ju_below_eps": "J_u is below its ε (the arm would pull the ball) at {where}",
        "ball_stalls": "the ball stops before the end of the stroke at {where}",
    }
    # what `penalopt init ejector` writes: the shipped studies' box (the paper gives none) and its start point
    default_bounds = {"x": (-10.0, 10.0), "z": (0.0, 20.0), "l": (2.0, 20.0)}
    default_reference = {"x": -2.0, "z": 12.0, "l": 12.0}
    n_dependent = 1
    input_name = "u"
    input_unit = "m"
    constraint_names = ("l<=0",)
    constraint_code = "invalid_design"

    @property
    def stroke(self) -> np.ndarray:
        return self.u[:, 0]

    def inputs(self) -> np.ndarray:
        return np.linspace(0.0, float(self.config.stroke_m), int(self.config.stroke_points))

    def input_labels(self) -> list[str]:
        return [f"u={u:.4f}m" for u in self.inputs()]

    def coordinate_scales(self):
        return np.array([self.config.stroke_m, 1.0])  # u over the stroke, v in radians

    # -- drawing (Figure 7) ---------------------------------------------------------------
    def positions(self, design: np.ndarray, positions: int = 5) -> dict[str, np.ndarray]:
        """Ball centres, arm pivot and contacts (cm) at ``positions`` points of the stroke."""
        return _positions(self, design, positions)

    def draw(self, fig, designs, titles, positions: int = 5, **_):
        """Ball and arm at several positions of the stroke, one panel per design."""
        _draw(self, fig, designs, titles, positions)

    # -- the loop, eqs. (15)-(17), batched in numpy ---------------------------------------------
    @staticmethod
    def _terms(u, v, x, z, l):
        a = u * SQRT3 / 2 + x + l * np.cos(v)
        b = u / 2 - z + l * np.sin(v)
        return a, b

    def h(self, u, v, x, z, l):
        """Eq. (15), in m²."""
        a, b = self._terms(u, v, x, z, l)
        return a**2 + b**2 - float(self.config.ball_radius_m) ** 2

    @staticmethod
    def jacobian_pair(u, v, x, z, l):
        """(J_u, J_v) of eqs. (16) and (17), in m and m²."""
        ju = 2 * u + SQRT3 * x - z + l * (SQRT3 * np.cos(v) + np.sin(v))
        jv = l * ((-u * SQRT3 - 2 * x) * np.sin(v) + (u - 2 * z) * np.cos(v))
        return ju, jv

    def closed_form(self, u, x, z, l):
        """Both roots of h = 0 in v (circle–circle intersection) and whether they exist.

        With W = (u√3/2 + x, u/2 − z) = ρ(cos ω, sin ω), h = 0 reads
        ρ cos(v − ω) = (R² − l² − ρ²)/(2l), so v = ω ± arccos(·).
        """
        rr = float(self.config.ball_radius_m)
        wx, wy = u * SQRT3 / 2 + x, u / 2 - z
        rho = np.hypot(wx, wy)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = (rr**2 - l**2 - rho**2) / (2 * l * rho)
        exists = np.abs(ratio) <= 1.0
        omega = np.arctan2(wy, wx)
        delta = np.arccos(np.clip(ratio, -1.0, 1.0))
        return omega + delta, omega - delta, exists

    def start_configuration(self, x, z, l):
        """Arm angle at u = 0 on the pushing branch (J_u > 0), the continuation's seed.

        Of the two closed-form roots the one with the larger J_u is taken (the
        arm behind the ball); where the loop has no root at u = 0 the guess
        points the arm at the ball, and Newton–Raphson then reports the failure.
        """
        with np.errstate(invalid="ignore", divide="ignore"):
            v1, v2, exists = self.closed_form(0.0, x, z, l)
            ju1, _ = self.jacobian_pair(0.0, v1, x, z, l)
            ju2, _ = self.jacobian_pair(0.0, v2, x, z, l)
        v = np.where(ju1 >= ju2, v1, v2)
        towards_ball = np.arctan2(z, -x)
        return np.where(exists, v, towards_ball)

    # -- the objectives' loads --------------------------------------------------------------
    def _force_needed(self) -> float:
        """M(ü + g sin α) for the constant-acceleration ramp of max_torque (eq. 19)."""
        o = self.config
        accel = o.final_speed_m_s ** 2 / (2 * o.stroke_m)
        return o.ball_mass_kg * (accel + o.gravity_m_s2 / 2)


class EjectorReference(_Ejector, LoopMechanism):
    """The ejector on the numpy loop-closure protocol: the reference (``kernel: numpy``)."""

    thresholds = THRESHOLDS
    Options = EjectorOptions

    def residual(self, p, u, v):
        x, z, l = (p[:, i : i + 1] * CM for i in range(3))
        return self.h(u, v, x, z, l)

    def residual_scale(self, p):
        return self.config.ball_radius_m ** 2  # h/R² is dimensionless

    def jacobian_v(self, p, u, v):
        x, z, l = (p[:, i : i + 1] * CM for i in range(3))
        return self.jacobian_pair(u, v, x, z, l)[1][..., None]

    def jacobian_u(self, p, u, v):
        x, z, l = (p[:, i : i + 1] * CM for i in range(3))
        return self.jacobian_pair(u, v, x, z, l)[0][..., None]

    def initial_guess(self, p):
        x, z, l = (p[:, i] * CM for i in range(3))
        return self.start_configuration(x, z, l)[:, None]

    def constraints(self, p):
        return TINY - p[:, 2:3]  # the arm needs a length: l > 0

    def checks(self, p, closure: Closure):
        ju, jv = closure.ju[..., 0, 0], closure.jv[..., 0, 0]
        tests = [("ju_below_eps", ju >= self.eps["ju"])]
        if self.objective.name == "final_velocity":
            v2 = self.speed_squared_profile(ju, jv)
            # the ball must keep moving: u̇² > 0 everywhere after the start
            tests.append(("ball_stalls", np.concatenate([np.ones((v2.shape[0], 1), bool), v2[:, 1:] > 0], axis=1)))
        return tests

    def objective_value(self, name, p, closure: Closure):
        ju, jv = closure.ju[..., 0, 0], closure.jv[..., 0, 0]
        if name == "max_torque":
            return np.max(self.torque_profile(ju, jv), axis=1)
        return np.sqrt(np.maximum(self.speed_squared_profile(ju, jv)[:, -1], 0.0))

    def torque_profile(self, ju: np.ndarray, jv: np.ndarray) -> np.ndarray:
        """|Q_P| over the stroke, eq. (19): Q_P = B_vu⁻¹ M(ü + g/2), B_vu = −J_u/J_v."""
        return np.abs(jv / ju) * self._force_needed()

    def speed_squared_profile(self, ju: np.ndarray, jv: np.ndarray) -> np.ndarray:
        """v_ball² over the stroke under a constant torque (eq. 21 integrated in u).

        M ü = Q_P |B_vu| − M g/2; since d(u̇²/2)/du = ü, u̇²(u) = 2∫₀ᵘ ü du
        (trapezoidal rule on the stroke grid) – the time integral of eq. (21)
        written in the ball position, which needs no time stepping.
        """
        o = self.config
        accel = o.torque_n_m * np.abs(ju / jv) / o.ball_mass_kg - o.gravity_m_s2 / 2
        du = np.diff(self.stroke)
        cum = np.concatenate([np.zeros((accel.shape[0], 1)), np.cumsum(0.5 * (accel[:, 1:] + accel[:, :-1]) * du, axis=1)], axis=1)
        return 2 * cum

    def solve_stroke(self, designs_m: np.ndarray):
        """(v, J_u, J_v, converged, iterations), each (n, K), for designs in metres."""
        c = self.solve(np.asarray(designs_m, dtype=float) / CM)
        return c.v[..., 0], c.ju[..., 0, 0], c.jv[..., 0, 0], c.converged, c.iterations


# -- the compiled engine's scalar functions (one design p = (x, z, l) in cm, one stroke point u) ----
# c = (R², ε_ju, M(a + g/2) of max_torque, the torque of final_velocity, M, g): EjectorEngine.constants
@jit
def _ju_jv(u, v, x, z, l):  # pragma: no cover - compiled
    """(J_u, J_v) of eqs. (16) and (17), in m and m², x, z, l in m."""
    ju = 2 * u + SQRT3 * x - z + l * (SQRT3 * math.cos(v) + math.sin(v))
    jv = l * ((-u * SQRT3 - 2 * x) * math.sin(v) + (u - 2 * z) * math.cos(v))
    return ju, jv


class PlanarEjector(_Ejector, EngineMechanism):
    """The ejector on the compiled engine; ``kernel: numpy`` runs ``EjectorReference`` instead."""

    name = "ejector"  # declared here too: the registered class is the one that names itself
    thresholds = THRESHOLDS
    Options = EjectorOptions
    check_codes = ("ju_below_eps",)
    # the torque |J_v/J_u|·M(a + g/2) (eq. 19), its peak; the ball's acceleration under a constant
    # torque (eq. 21), integrated along the stroke: u̇²/2, since d(u̇²/2)/du = ü
    reducers = ("max", "integral")

    def __init__(self, objective, settings, options=None):
        if objective == "final_velocity":  # the ball must keep moving: u̇²/2 ≥ 0 after the start
            self.path_checks = (("ball_stalls", 1),)
        super().__init__(objective, settings, options)
        self.reference = EjectorReference(objective, settings, options) if self.config.kernel == "numpy" else None

    def constants(self) -> np.ndarray:
        o = self.config
        return np.array([float(o.ball_radius_m) ** 2, self.eps["ju"], self._force_needed(), o.torque_n_m,
                         o.ball_mass_kg, o.gravity_m_s2])

    def evaluate(self, designs, need_value: bool = True):
        if self.reference is not None:
            return self.reference.evaluate(designs, need_value)
        return super().evaluate(designs, need_value)

    def solve_stroke(self, designs_m: np.ndarray):
        """(v, J_u, J_v, converged, iterations), each (n, K), for designs in metres."""
        if self.reference is not None:
            return self.reference.solve_stroke(designs_m)
        dm = np.atleast_2d(np.asarray(designs_m, dtype=float))
        r = self.run(dm / CM, need_value=False)
        v = r["v"][..., 0]
        failed = np.zeros_like(v, dtype=bool)  # the configuration where Newton–Raphson stopped, not converged
        nr = np.flatnonzero(r["code"] == 3)
        failed[nr, r["where"][nr]] = True
        x, z, l = (dm[:, i : i + 1] for i in range(3))
        with np.errstate(invalid="ignore"):
            ju, jv = self.jacobian_pair(self.stroke, v, x, z, l)
        return v, ju, jv, np.isfinite(v) & ~failed, r["iterations_at"]

    # -- the compiled functions -------------------------------------------------------------
    @staticmethod
    def initial_guess(p, u, c, out):
        """The pushing branch at u = 0 (closed form, the root with the larger J_u), else the arm
        pointed at the ball (Newton–Raphson then reports the failure)."""
        x, z, l = p[0] * CM, p[1] * CM, p[2] * CM
        wx, wy = 0.0 * SQRT3 / 2 + x, 0.0 / 2 - z
        rho = math.hypot(wx, wy)
        ratio = (c[0] - l * l - rho * rho) / (2 * l * rho)
        if abs(ratio) <= 1.0:
            omega = math.atan2(wy, wx)
            delta = math.acos(ratio)
            ju1, _ = _ju_jv(0.0, omega + delta, x, z, l)
            ju2, _ = _ju_jv(0.0, omega - delta, x, z, l)
            out[0] = omega + delta if ju1 >= ju2 else omega - delta
        else:
            out[0] = math.atan2(z, -x)

    @staticmethod
    def residual(p, u, v, c, out):  # eq. (15), m²
        x, z, l = p[0] * CM, p[1] * CM, p[2] * CM
        a = u[0] * SQRT3 / 2 + x + l * math.cos(v[0])
        b = u[0] / 2 - z + l * math.sin(v[0])
        out[0] = a * a + b * b - c[0]

    @staticmethod
    def residual_scale(p, c, out):
        out[0] = c[0]  # h/R² is dimensionless

    @staticmethod
    def jac_v(p, u, v, c, out):
        out[0, 0] = _ju_jv(u[0], v[0], p[0] * CM, p[1] * CM, p[2] * CM)[1]

    @staticmethod
    def jac_u(p, u, v, c, out):
        out[0, 0] = _ju_jv(u[0], v[0], p[0] * CM, p[1] * CM, p[2] * CM)[0]

    @staticmethod
    def constraints(p, c, out):
        out[0] = TINY - p[2]  # the arm needs a length: l > 0

    @staticmethod
    def checks(p, u, v, jv, ju, c, out):  # eq. (23), J_u ≥ ε_ju, relative to ε as the conditioning's margin
        out[0] = (ju[0, 0] - c[1]) / c[1] if c[1] > 0 else ju[0, 0] - c[1]

    @staticmethod
    def quantities(p, u, v, jv, ju, c, out):
        out[0] = abs(jv[0, 0] / ju[0, 0]) * c[2]  # |Q_P| for the ramp, eq. (19)
        out[1] = c[3] * abs(ju[0, 0] / jv[0, 0]) / c[4] - c[5] / 2  # ü = Q_P |B_vu| / M − g/2, eq. (21)

    @staticmethod
    def values(p, r, c, out):
        out[0] = r[0]
        s = 2.0 * r[1]  # u̇² at the end of the stroke
        out[1] = math.sqrt(0.0 if s < 0.0 else s)


def _positions(mech, design: np.ndarray, positions: int = 5) -> dict[str, np.ndarray]:
    """Ball centres C, arm pivot P, contacts S (cm) at ``positions`` points of the stroke.

    Eq. (15): C = u(√3/2, 1/2), P = (−x, z), S = P − l(cos v, sin v), so that
    |C − S| = R; v comes from the mechanism's own continuation along the stroke.
    """
    x, z, l = (float(c) for c in design)
    v, ju, jv, converged, _ = mech.solve_stroke(np.asarray(design, dtype=float)[None, :] * CM)
    k = mech.stroke.size
    idx = np.unique(np.round(np.linspace(0, k - 1, max(2, positions))).astype(int))
    u = mech.stroke[idx] / CM
    vv = v[0, idx]
    ok = converged[0, idx]
    centres = np.stack([u * SQRT3 / 2, u / 2], axis=1)
    pivot = np.array([-x, z])
    contacts = pivot - l * np.stack([np.cos(vv), np.sin(vv)], axis=1)
    return {"u": u, "centres": centres, "pivot": pivot, "contacts": contacts, "ok": ok,
            "radius": float(mech.options["ball_radius_m"]) / CM, "stroke": float(mech.options["stroke_m"]) / CM,
            "all_converged": bool(converged[0].all())}


def _draw(mech, fig, designs: list[np.ndarray], titles: list[str], positions: int) -> None:
    """Figure 7 for the ejector: ball and arm at several positions of the stroke, one panel per design."""
    from matplotlib.patches import Circle

    from ..drawing import collect_legend, figure_legend, fmt, param_text

    fig.set_size_inches(13.0, 7.4)
    axes = np.atleast_1d(fig.subplots(1, len(designs)))
    geoms = [_positions(mech, d, positions) for d in designs]
    r = geoms[0]["radius"]
    xs = np.concatenate([np.r_[g["centres"][:, 0] - r, g["centres"][:, 0] + r, g["pivot"][0], g["contacts"][g["ok"], 0]]
                         for g in geoms])
    ys = np.concatenate([np.r_[g["centres"][:, 1] - r, g["centres"][:, 1] + r, g["pivot"][1], g["contacts"][g["ok"], 1]]
                         for g in geoms])
    pad = 0.06 * max(xs.max() - xs.min(), ys.max() - ys.min())
    xlim, ylim = (xs.min() - pad, xs.max() + pad), (ys.min() - pad, ys.max() + pad)
    colors = ["#1f77b4", "#2a9d8f", "#c9a227", "#f4a261", "#d62728", "#9b5de5", "#6a4c93"]
    n_hat = np.array([-0.5, math.sqrt(3) / 2])  # upward normal of the slope
    d_hat = np.array([math.sqrt(3) / 2, 0.5])  # direction of the ball's motion
    legend: dict[str, Any] = {}
    for ax, design, geom, title in zip(axes, designs, geoms, titles):
        # the ball's centre moves on the 30° line through O; the surface lies R below it
        s = np.array([-3 * r, geom["stroke"] + 3 * r])
        surface = s[:, None] * d_hat - r * n_hat
        ax.plot(surface[:, 0], surface[:, 1], color="0.3", lw=2.0, label="slope (30°)")
        path = np.array([0.0, geom["stroke"]])[:, None] * d_hat
        ax.plot(path[:, 0], path[:, 1], color="0.6", lw=0.8, ls="--",
                label=f"ball centre path O → L, L = {fmt(geom['stroke'])} cm")
        for i, (u, c, sp, ok) in enumerate(zip(geom["u"], geom["centres"], geom["contacts"], geom["ok"])):
            color = colors[i % len(colors)]
            ax.add_patch(Circle(c, r, fill=False, color=color, lw=1.4, alpha=0.9))
            ax.plot(*c, marker="+", color=color, ms=6)
            if ok:
                ax.plot([geom["pivot"][0], sp[0]], [geom["pivot"][1], sp[1]], color=color, lw=2.6,
                        label=f"ball and arm at u = {fmt(u, 3)} cm")
                ax.plot(*sp, marker="o", color=color, ms=4)
            else:
                ax.plot([], [], color=color, lw=2.6, ls=":", label=f"u = {fmt(u, 3)} cm: the loop does not close")
        ax.plot(*geom["pivot"], marker="^", color="black", ms=10, ls="none", label="arm pivot P = (−x, z), eq. 15")
        ax.plot(0, 0, marker="x", color="black", ms=7, ls="none", label="O (ball centre at u = 0)")
        ax.plot([], [], marker="o", color="0.3", ms=4, ls="none", label="contact S (roller on the arm tip)")
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal")
        ax.set_xlabel("horizontal [cm]")
        ax.set_ylabel("vertical [cm]")
        extra = "" if geom["all_converged"] else "\n(the loop does not close over the whole stroke)"
        ax.set_title(title + extra, fontsize="medium")
        ax.grid(True, alpha=0.3)
        ax.text(0.5, -0.11, param_text(mech.parameter_names, mech.units, design), transform=ax.transAxes, ha="center", va="top",
                fontsize="small", family="monospace")
        collect_legend(ax, legend)
    figure_legend(fig, legend)
    fig.subplots_adjust(left=0.06, right=0.98, top=0.88, bottom=0.25, wspace=0.15)
