"""Quasi-Newton runs on the penalised objective, with batched finite-difference gradients.

Shared by ``lbfgsb`` and ``bfgs``. scipy's method runs in unit coordinates
z = (x − lower)/(upper − lower); every value it asks for comes with a
gradient, and the point and its finite-difference stencil go to the penalised
objective as one batch:

- ``forward``: z and z + h·e_i, n + 1 designs, g_i = (f_i − f_0)/h;
- ``central``: z and z ± h·e_i, 2n + 1 designs, g_i = (f_i⁺ − f_i⁻)/(2h).

Where the box is enforced (L-BFGS-B with ``bounds: true``) a forward step that
would leave [0, 1] is taken backwards instead, and a central pair that would
leave it becomes the one-sided three-point stencil z, z ∓ h, z ∓ 2h,
g_i = ∓(3f_0 − 4f_i^1 + f_i^2)/(2h), second order like the central one. The penalised objective is
continuous but has kinks at the border (the slope changes from the
objective's to the penalty's) and the bisection leaves a jitter of about
s·bisection_tol there, so h should stay well above bisection_tol.

Each scipy iteration is closed with ``problem.end_iteration()`` in its callback.
A restart (after scipy stops on its own) starts a fresh run, with a fresh
curvature model, from the best design so far; a restart that improves the
cost by less than ``restart_tol`` (relative) ends the run.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import Field
from scipy.optimize import minimize

from .base import OptimizerOptions, OptimizerOutcome, Problem


class GradientOptions(OptimizerOptions):
    fd_step: float = Field(1e-5, gt=0, le=0.1, description="finite-difference step h, unit coordinates")
    fd_scheme: Literal["forward", "central"] = Field("forward", description="forward: n + 1 designs; central: 2n + 1")
    gtol: float = Field(1e-5, ge=0, description="scipy's gtol: stop when the (projected) gradient is below this")
    restarts: int = Field(0, ge=0, description="fresh runs from the best design after scipy stops")
    restart_tol: float = Field(1e-9, ge=0, description="a restart that improves the cost by less (relative) ends the run")


class _Stop(Exception):
    pass


def stencil(z: np.ndarray, h: float, scheme: str, keep_inside: bool) -> tuple[np.ndarray, np.ndarray]:
    """The designs of one gradient (rows, z first) and the signed offsets along each coordinate:
    one row of them for ``forward``, two (the first and the second half of the stencil) for ``central``."""
    n = z.size
    eye = np.eye(n)
    if scheme == "forward":
        step = np.full(n, h)
        if keep_inside:
            step = np.where(z + h > 1.0, -h, step)
        return np.vstack([z, z + step[:, None] * eye]), step
    near, far = np.full(n, h), np.full(n, -h)
    if keep_inside:  # one-sided (z, z ∓ h, z ∓ 2h) where z ± h would leave [0, 1]
        up = z + h > 1.0
        down = ~up & (z - h < 0.0)
        near = np.where(up, -h, near)
        far = np.where(up, -2.0 * h, np.where(down, 2.0 * h, far))
    return np.vstack([z, z + near[:, None] * eye, z + far[:, None] * eye]), np.vstack([near, far])


def gradient(costs: np.ndarray, step: np.ndarray, scheme: str) -> np.ndarray:
    n = step.shape[-1]
    if scheme == "forward":
        return (costs[1 : n + 1] - costs[0]) / step
    # the derivative at 0 of the parabola through (0, f_0), (a, f_a), (b, f_b): the central
    # difference for b = −a, the one-sided three-point formula for b = 2a
    a, b = step
    return (-(a + b) / (a * b) * costs[0] + b / (a * (b - a)) * costs[1 : n + 1]
            - a / (b * (b - a)) * costs[n + 1 :])


def run_quasi_newton(problem: Problem, options: GradientOptions, method: str, method_options: dict[str, Any],
                     bounds: list[tuple[float, float]] | None) -> tuple[str, int, list[str]]:
    """Run scipy's ``method`` with restarts; returns (stop reason, restarts done, scipy's messages)."""
    o = options
    n = problem.dim
    size = n + 1 if o.fd_scheme == "forward" else 2 * n + 1
    keep_inside = bounds is not None

    def fun_and_grad(z: np.ndarray) -> tuple[float, np.ndarray]:
        remaining = problem.remaining_evaluations()
        if remaining is not None and remaining < size:
            raise _Stop
        rows, step = stencil(np.asarray(z, float), o.fd_step, o.fd_scheme, keep_inside)
        costs = problem.evaluate(problem.from_unit(rows))
        big = np.finfo(float).max / 4  # scipy's line searches need finite numbers
        costs = np.minimum(costs, big)
        return float(costs[0]), gradient(costs, step, o.fd_scheme)

    closed = [problem.n_evaluations]  # evaluations at the last closed iteration

    def callback(intermediate_result=None):
        closed[0] = problem.n_evaluations
        if problem.end_iteration():
            raise StopIteration

    def close_partial_iteration() -> bool:
        """Close the evaluations after scipy's last iteration (a final, failed line search) as one
        iteration, so that the history ends on the best design; True if the run must stop."""
        if problem.n_evaluations > closed[0]:
            closed[0] = problem.n_evaluations
            return problem.end_iteration()
        return problem.stop_reason is not None

    z = problem.to_unit(problem.x0)
    if keep_inside:
        z = np.clip(z, 0.0, 1.0)
    messages: list[str] = []
    restarts = 0
    for attempt in range(o.restarts + 1):
        before = problem.best_cost
        try:
            res = minimize(fun_and_grad, z, jac=True, method=method, bounds=bounds, callback=callback,
                           options={**method_options, "maxiter": 10**9})
            messages.append(str(res.message))
        except _Stop:
            messages.append("evaluation budget cannot hold another gradient")
            close_partial_iteration()
            return problem.stop_reason or "max_evaluations", restarts, messages
        if problem.stop_reason is not None or close_partial_iteration():
            return problem.stop_reason, restarts, messages
        if attempt > 0 and before - problem.best_cost <= o.restart_tol * max(1.0, abs(before)):
            break
        if attempt == o.restarts or problem.best_x is None:
            break
        restarts += 1
        z = problem.to_unit(problem.best_x)
    return "converged", restarts, messages




class QuasiNewton:
    """What the scipy quasi-Newton optimisers share: a subclass names scipy's ``method``, the
    options it passes (``scipy_options``) and, if it keeps to the box, its ``bounds``."""

    method: ClassVar[str]
    population_at_once = False
    rank_based = False  # differences of costs matter: no +inf, no feasibility order
    self_terminating = True

    def __init__(self, options: GradientOptions):
        self.options = options

    def scipy_options(self) -> dict[str, Any]:
        raise NotImplementedError

    def bounds(self, problem: Problem) -> list[tuple[float, float]] | None:
        return None

    def run(self, problem: Problem, rng: np.random.Generator) -> OptimizerOutcome:
        reason, restarts, messages = run_quasi_newton(problem, self.options, self.method, self.scipy_options(),
                                                      self.bounds(problem))
        problem.stop_reason = reason
        return OptimizerOutcome(stop_reason=reason, restarts=restarts, extra={"scipy": messages})
