"""The planar ball ejector of section 4, modelled as a slider-crank.

A ball (radius R, mass M) rolls up a slope of 30°; an arm of length l, pivoted
at P = (−x, z) (eq. 15's sign convention), pushes it at the contact point S over the stroke u ∈ [0, L].
Independent coordinate u = |OC| (ball position), dependent coordinate v (arm
angle). Loop closure, eq. (15):

    h(u, v) = (u√3/2 + x + l cos v)² + (u/2 − z + l sin v)² − R²

Designs are given in cm (as in Table I) and computed in SI units.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from numba import njit
from pydantic import Field, field_validator

from .base import Capabilities, MechanismOptions, Objective, Parameter, Threshold
from .loop import Closure, LoopMechanism

SQRT3 = np.sqrt(3.0)
CM = 0.01  # m per cm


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
        "compiled", description="compiled (numba continuation) or numpy (the generic loop-closure protocol)")

    @field_validator("slope_deg")
    @classmethod
    def _thirty(cls, v: float) -> float:
        if float(v) != 30.0:
            # eq. (15) hard-codes the 30° slope (√3/2, 1/2); other slopes would need the general form
            raise ValueError("only 30 is supported (eq. 15 is written for a 30° slope)")
        return v


class PlanarEjector(LoopMechanism):
    name = "ejector"
    runs = "compiled"  # its numba kernel; mechanism.options.kernel: numpy is the reference path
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
    thresholds = (
        Threshold("ju", "m", 1e-3, "J_u (eq. 16) must stay at or above this: the arm pushes, never pulls (eq. 23)"),
    )
    reasons = {
        "ju_below_eps": "J_u is below its ε (the arm would pull the ball) at {where}",
        "ball_stalls": "the ball stops before the end of the stroke at {where}",
    }
    Options = EjectorOptions
    # what `penalopt init ejector` writes: the shipped studies' box (the paper gives none) and its start point
    default_bounds = {"x": (-10.0, 10.0), "z": (0.0, 20.0), "l": (2.0, 20.0)}
    default_reference = {"x": -2.0, "z": 12.0, "l": 12.0}
    n_dependent = 1
    input_name = "u"
    input_unit = "m"
    constraint_names = ("l<=0",)
    constraint_code = "invalid_design"

    def __init__(self, objective, settings, options=None):
        super().__init__(objective, settings, options)
        self.stroke = self.u[:, 0]

    # -- the protocol: inputs, residual, Jacobians, branch, objective ----------------------
    def inputs(self) -> np.ndarray:
        return np.linspace(0.0, float(self.config.stroke_m), int(self.config.stroke_points))

    def input_labels(self) -> list[str]:
        return [f"u={u:.4f}m" for u in self.inputs()]

    def residual(self, p, u, v):
        x, z, l = (p[:, i : i + 1] * CM for i in range(3))
        return self.h(u, v, x, z, l)

    def residual_scale(self, p):
        return self.config.ball_radius_m ** 2  # h/R² is dimensionless

    def coordinate_scales(self):
        return np.array([self.config.stroke_m, 1.0])  # u over the stroke, v in radians

    def jacobian_v(self, p, u, v):
        x, z, l = (p[:, i : i + 1] * CM for i in range(3))
        return self.jacobians(u, v, x, z, l)[1][..., None]

    def jacobian_u(self, p, u, v):
        x, z, l = (p[:, i : i + 1] * CM for i in range(3))
        return self.jacobians(u, v, x, z, l)[0][..., None]

    def initial_guess(self, p):
        x, z, l = (p[:, i] * CM for i in range(3))
        return self.start_configuration(x, z, l)[:, None]

    def constraints(self, p):
        return np.finfo(float).tiny - p[:, 2:3]  # the arm needs a length: l > 0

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

    def solve(self, p: np.ndarray) -> Closure:
        """The compiled continuation (default) or the protocol's generic one (``kernel: numpy``).

        Both do the same arithmetic in the same order: eq. (11) on h/R², the predictor
        dv = B_vu du (eq. 8). The compiled loop avoids numpy's per-call overhead, which
        dominates for this one-equation loop. Tests hold them equal.
        """
        if self.config.kernel == "numpy":
            return super().solve(p)
        dm = p * CM
        x, z, l = (np.ascontiguousarray(c) for c in dm.T)
        v0 = self.start_configuration(x, z, l)
        v, ju, jv, converged, iterations = _stroke_kernel(x, z, l, np.ascontiguousarray(self.stroke), v0,
                                                          float(self.config.ball_radius_m) ** 2,
                                                          int(self.settings.iter_max), float(self.settings.nr_tol))
        return Closure(self.u, v[..., None], jv[..., None, None], ju[..., None, None], converged, iterations)

    def solve_stroke(self, designs_m: np.ndarray):
        """(v, J_u, J_v, converged, iterations), each (n, K), for designs in metres."""
        c = self.solve(np.asarray(designs_m, dtype=float) / CM)
        return c.v[..., 0], c.ju[..., 0, 0], c.jv[..., 0, 0], c.converged, c.iterations

    # -- drawing (Figure 7) ---------------------------------------------------------------
    def positions(self, design: np.ndarray, positions: int = 5) -> dict[str, np.ndarray]:
        """Ball centres, arm pivot and contacts (cm) at ``positions`` points of the stroke."""
        return _positions(self, design, positions)

    def draw(self, fig, designs, titles, positions: int = 5, **_):
        """Ball and arm at several positions of the stroke, one panel per design."""
        _draw(self, fig, designs, titles, positions)

    # -- the loop, eqs. (15)-(17) -----------------------------------------------------------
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
    def jacobians(u, v, x, z, l):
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
            ju1, _ = self.jacobians(0.0, v1, x, z, l)
            ju2, _ = self.jacobians(0.0, v2, x, z, l)
        v = np.where(ju1 >= ju2, v1, v2)
        towards_ball = np.arctan2(z, -x)
        return np.where(exists, v, towards_ball)

    # -- objectives ----------------------------------------------------------------
    def _force_needed(self) -> float:
        """M(ü + g sin α) for the constant-acceleration ramp of max_torque (eq. 19)."""
        o = self.config
        accel = o.final_speed_m_s ** 2 / (2 * o.stroke_m)
        return o.ball_mass_kg * (accel + o.gravity_m_s2 / 2)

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


@njit(cache=True, nogil=True, error_model="numpy")
def _stroke_kernel(x, z, l, stroke, v0, rr2, iter_max, tol):  # pragma: no cover - compiled
    """Compiled continuation + Newton–Raphson along the stroke, one design at a time.

    Same steps as the numpy path: eq. (11) updates on h/R², convergence when
    |h|/R² ≤ tol in fewer than iter_max updates, predictor dv = B_vu du (eq. 8).
    """
    n, k = x.size, stroke.size
    v = np.full((n, k), np.nan)
    ju = np.full((n, k), np.nan)
    jv = np.full((n, k), np.nan)
    converged = np.zeros((n, k), dtype=np.bool_)
    iterations = np.zeros((n, k), dtype=np.int64)
    for d in range(n):
        guess = v0[d]
        xd, zd, ld = x[d], z[d], l[d]
        for i in range(k):
            u = stroke[i]
            vv = guess
            it = 0
            ok = False
            while True:
                a = u * SQRT3 / 2 + xd + ld * np.cos(vv)
                b = u / 2 - zd + ld * np.sin(vv)
                h = (a * a + b * b - rr2) / rr2
                dh = (ld * ((-u * SQRT3 - 2 * xd) * np.sin(vv) + (u - 2 * zd) * np.cos(vv))) / rr2
                if abs(h) <= tol:
                    ok = it < iter_max
                    break
                if it >= iter_max:
                    break
                step = h / dh
                if not np.isfinite(step):
                    break
                vv = vv - step
                it += 1
            jud = 2 * u + SQRT3 * xd - zd + ld * (SQRT3 * np.cos(vv) + np.sin(vv))
            jvd = ld * ((-u * SQRT3 - 2 * xd) * np.sin(vv) + (u - 2 * zd) * np.cos(vv))
            v[d, i] = vv
            ju[d, i] = jud
            jv[d, i] = jvd
            converged[d, i] = ok
            iterations[d, i] = it
            if not ok:
                break
            if i + 1 < k and jvd != 0.0:
                guess = vv - jud / jvd * (stroke[i + 1] - u)
            else:
                guess = vv
    return v, ju, jv, converged, iterations
