"""The planar ball ejector of section 4, modelled as a slider-crank.

A ball (radius R, mass M) rolls up a slope of 30°; an arm of length l, pivoted
at P = (−x, z) (eq. 15's sign convention), pushes it at the contact point S over the stroke u ∈ [0, L].
Independent coordinate u = |OC| (ball position), dependent coordinate v (arm
angle). Loop closure, eq. (15):

    h(u, v) = (u√3/2 + x + l cos v)² + (u/2 − z + l sin v)² − R²

Designs are given in cm (as in Table I) and computed in SI units.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from ..assembly import newton_raphson
from .base import AssemblySettings, Mechanism, MechanismResult, Objective, Parameter, Threshold, first_failure

SQRT3 = np.sqrt(3.0)
CM = 0.01  # m per cm


class PlanarEjector(Mechanism):
    name = "ejector"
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
    thresholds = (
        Threshold("jv", "m²", 6e-3, "|J_v| (eq. 17) must stay at or above this over the stroke (eq. 22)"),
        Threshold("ju", "m", 1e-3, "J_u (eq. 16) must stay at or above this: the arm pushes, never pulls (eq. 23)"),
    )
    default_options = {
        "ball_radius_m": 0.07,
        "ball_mass_kg": 0.3,
        "stroke_m": 0.2,
        "slope_deg": 30.0,
        "gravity_m_s2": 9.81,
        "final_speed_m_s": 0.4,  # max_torque: constant acceleration reaching this speed at the stroke end
        "torque_n_m": 1.4,  # final_velocity: constant arm torque
        "stroke_points": 101,
        "kernel": "compiled",  # "compiled" (numba loop) or "numpy" (the generic batched solver)
    }

    def __init__(self, objective: str, settings: AssemblySettings, options: dict[str, Any] | None = None):
        super().__init__(objective, settings, options)
        if float(self.options["slope_deg"]) != 30.0:
            # eq. (15) hard-codes the 30° slope (√3/2, 1/2); other slopes would need the general form
            raise ValueError("slope_deg: only 30 is supported (eq. 15 is written for a 30° slope)")
        if self.options["kernel"] not in ("compiled", "numpy"):
            raise ValueError("kernel must be 'compiled' or 'numpy'")
        if int(self.options["stroke_points"]) < 2:
            raise ValueError("stroke_points must be at least 2")
        for key in ("ball_radius_m", "ball_mass_kg", "stroke_m", "gravity_m_s2"):
            if not float(self.options[key]) > 0:
                raise ValueError(f"{key} must be > 0")
        self.stroke = np.linspace(0.0, float(self.options["stroke_m"]), int(self.options["stroke_points"]))
        self.labels = np.array([f"u={u:.4f}m" for u in self.stroke], dtype=object)

    # -- the loop ------------------------------------------------------------------
    @staticmethod
    def _terms(u, v, x, z, l):
        a = u * SQRT3 / 2 + x + l * np.cos(v)
        b = u / 2 - z + l * np.sin(v)
        return a, b

    def h(self, u, v, x, z, l):
        """Eq. (15), in m²."""
        a, b = self._terms(u, v, x, z, l)
        return a**2 + b**2 - float(self.options["ball_radius_m"]) ** 2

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
        rr = float(self.options["ball_radius_m"])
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
        v1, v2, exists = self.closed_form(0.0, x, z, l)
        ju1, _ = self.jacobians(0.0, v1, x, z, l)
        ju2, _ = self.jacobians(0.0, v2, x, z, l)
        v = np.where(ju1 >= ju2, v1, v2)
        towards_ball = np.arctan2(-(0.0 / 2 - z), -(x))
        return np.where(exists, v, towards_ball)

    def solve_stroke(self, designs_m: np.ndarray):
        """Continuation along the stroke: (v, J_u, J_v, converged, iterations), each (n, K).

        Two implementations of the same algorithm: the generic batched solver of
        penalopt.assembly stepping along the stroke (``kernel: numpy``), and a
        compiled loop (``kernel: compiled``, the default) that does the same
        arithmetic without numpy's per-call overhead, which dominates for this
        one-equation loop. Tests hold them equal.
        """
        if self.options["kernel"] == "compiled":
            x, z, l = (np.ascontiguousarray(c) for c in designs_m.T)
            v0 = self.start_configuration(x, z, l)
            return _stroke_kernel(x, z, l, np.ascontiguousarray(self.stroke), v0,
                                  float(self.options["ball_radius_m"]) ** 2, int(self.settings.iter_max),
                                  float(self.settings.nr_tol))
        return self._solve_stroke_numpy(designs_m)

    def _solve_stroke_numpy(self, designs_m: np.ndarray):
        x, z, l = designs_m.T
        rr2 = float(self.options["ball_radius_m"]) ** 2
        n, k = designs_m.shape[0], self.stroke.size
        v = np.full((n, k), np.nan)
        ju = np.full((n, k), np.nan)
        jv = np.full((n, k), np.nan)
        converged = np.zeros((n, k), dtype=bool)
        iterations = np.zeros((n, k), dtype=np.int64)
        alive = np.ones(n, dtype=bool)
        guess = self.start_configuration(x, z, l)
        for i, u in enumerate(self.stroke):
            idx = np.flatnonzero(alive)
            if idx.size == 0:
                break
            xi, zi, li = x[idx], z[idx], l[idx]

            def residual(vv, xi=xi, zi=zi, li=li, u=u):
                vv = vv[:, 0]
                # h is scaled by R² so that the tolerance is dimensionless
                return (self.h(u, vv, xi, zi, li) / rr2)[:, None], (self.jacobians(u, vv, xi, zi, li)[1] / rr2)[:, None]

            res = newton_raphson(
                residual, guess[idx][:, None], iter_max=self.settings.iter_max, tol=self.settings.nr_tol, diagonal=True
            )
            vi = res.v[:, 0]
            jui, jvi = self.jacobians(u, vi, xi, zi, li)
            v[idx, i], ju[idx, i], jv[idx, i] = vi, jui, jvi
            converged[idx, i] = res.converged
            iterations[idx, i] = res.iterations
            alive[idx] = res.converged
            if i + 1 < k:
                # predictor from the velocity-level coupling, eq. (8): dv = B_vu du
                du = self.stroke[i + 1] - u
                with np.errstate(divide="ignore", invalid="ignore"):
                    step = np.where(jvi != 0, -jui / jvi * du, 0.0)
                guess = guess.copy()
                guess[idx] = vi + np.where(np.isfinite(step), step, 0.0)
        return v, ju, jv, converged, iterations

    # -- objectives ----------------------------------------------------------------
    def _force_needed(self) -> float:
        """M(ü + g sin α) for the constant-acceleration ramp of max_torque (eq. 19)."""
        o = self.options
        accel = float(o["final_speed_m_s"]) ** 2 / (2 * float(o["stroke_m"]))
        return float(o["ball_mass_kg"]) * (accel + float(o["gravity_m_s2"]) / 2)

    def torque_profile(self, ju: np.ndarray, jv: np.ndarray) -> np.ndarray:
        """|Q_P| over the stroke, eq. (19): Q_P = B_vu⁻¹ M(ü + g/2), B_vu = −J_u/J_v."""
        return np.abs(jv / ju) * self._force_needed()

    def speed_squared_profile(self, ju: np.ndarray, jv: np.ndarray) -> np.ndarray:
        """v_ball² over the stroke under a constant torque (eq. 21 integrated in u).

        M ü = Q_P |B_vu| − M g/2; since d(u̇²/2)/du = ü, u̇²(u) = 2∫₀ᵘ ü du
        (trapezoidal rule on the stroke grid) – the time integral of eq. (21)
        written in the ball position, which needs no time stepping.
        """
        o = self.options
        accel = float(o["torque_n_m"]) * np.abs(ju / jv) / float(o["ball_mass_kg"]) - float(o["gravity_m_s2"]) / 2
        du = np.diff(self.stroke)
        cum = np.concatenate([np.zeros((accel.shape[0], 1)), np.cumsum(0.5 * (accel[:, 1:] + accel[:, :-1]) * du, axis=1)], axis=1)
        return 2 * cum

    def evaluate(self, designs: np.ndarray, need_value: bool = True) -> MechanismResult:
        # the objective costs nothing next to the closure here: computed either way
        designs = np.atleast_2d(np.asarray(designs, dtype=float))
        n = designs.shape[0]
        out = MechanismResult.empty(n)
        finite = np.all(np.isfinite(designs), axis=1) & (designs[:, 2] > 0)
        out.reason[~finite] = "invalid_design@l<=0"
        if not finite.any():
            return out
        dm = designs[finite] * CM
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            v, ju, jv, converged, iterations = self.solve_stroke(dm)
            tests = [
                ("nr_not_converged", converged),
                ("det_jv_below_eps", np.abs(jv) >= self.eps["jv"]),
                ("ju_below_eps", ju >= self.eps["ju"]),
            ]
            assembled = converged.all(axis=1)
            if self.objective.name == "max_torque":
                raw = np.max(self.torque_profile(ju, jv), axis=1)
            else:
                v2 = self.speed_squared_profile(ju, jv)
                # the ball must keep moving: u̇² > 0 everywhere after the start
                tests.append(("ball_stalls", np.concatenate([np.ones((v2.shape[0], 1), bool), v2[:, 1:] > 0], axis=1)))
                raw = np.sqrt(np.maximum(v2[:, -1], 0.0))
        feasible, reason = first_failure(tests, self.labels)
        raw = np.where(assembled & np.isfinite(raw), raw, np.nan)
        out.feasible[finite] = feasible
        out.raw_value[finite] = raw
        out.value[finite] = np.where(feasible, raw, np.nan)
        out.reason[finite] = reason
        out.nr_iterations[finite] = iterations.sum(axis=1)
        out.conditioning[finite] = np.where(assembled, np.nanmin(np.abs(jv), axis=1), np.nan)
        return out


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
