"""The generic loop-closure tools of penalopt.assembly on systems whose answers are known."""

from __future__ import annotations

import numpy as np
import pytest

from penalopt.assembly import coupling_matrix, det_jv, newton_raphson, smallest_singular_value


# -- a circle and a line: x² + y² = r², y = m x + c ----------------------------------------
def circle_line(r: float, m: float, c: float, log: list | None = None):
    def residual(v):
        x, y = v[..., 0], v[..., 1]
        h = np.stack([x**2 + y**2 - r**2, y - m * x - c], axis=-1)
        jv = np.empty(v.shape[:-1] + (2, 2))
        jv[..., 0, 0], jv[..., 0, 1] = 2 * x, 2 * y
        jv[..., 1, 0], jv[..., 1, 1] = -m, 1.0
        if log is not None:
            log.append(v.copy())
        return h, jv

    return residual


def circle_line_roots(r: float, m: float, c: float) -> np.ndarray:
    # substitute the line into the circle: (1+m²) x² + 2mc x + c² − r² = 0
    a, b, cc = 1 + m**2, 2 * m * c, c**2 - r**2
    disc = np.sqrt(b**2 - 4 * a * cc)
    xs = np.array([(-b + disc) / (2 * a), (-b - disc) / (2 * a)])
    return np.stack([xs, m * xs + c], axis=1)


def test_circle_line_converges_to_the_analytic_root_quadratically():
    r, m, c = 2.0, 0.5, 0.3
    root = circle_line_roots(r, m, c)[0]  # the x > 0 intersection
    log: list = []
    res = newton_raphson(circle_line(r, m, c, log), np.array([1.5, 1.5]), iter_max=20, tol=1e-14)
    assert res.converged
    # 1e-12: a converged Newton iterate of a well-conditioned 2×2 system is exact to round-off
    np.testing.assert_allclose(res.v, root, atol=1e-12)
    errors = np.array([np.linalg.norm(v - root) for v in log])
    # keep the steps still above round-off (1e-9) to see the asymptotic rate
    e = errors[errors > 1e-9]
    assert len(e) >= 3
    ratios = e[1:] / e[:-1] ** 2
    # quadratic convergence: e_{k+1} ≤ C e_k²; C = |h''|/(2|J|) is O(1) for this system,
    # so a bound of 10 fails any linear rate (for which the ratio grows like 1/e_k)
    assert np.all(ratios < 10.0), ratios
    # and each step at least squares the number of correct digits from the second on
    assert e[-1] < e[-2] ** 1.5


def test_batched_solve_finds_each_rows_own_root():
    r, m, c = 2.0, 0.5, 0.3
    roots = circle_line_roots(r, m, c)
    starts = np.array([[1.5, 1.5], [-1.5, -1.0], [1.0, 1.0]])
    res = newton_raphson(circle_line(r, m, c), starts, tol=1e-13)
    assert res.converged.all()
    # atol 1e-12: converged to round-off as above; starts 0 and 2 lie in the first root's basin
    np.testing.assert_allclose(res.v, roots[[0, 1, 0]], atol=1e-12)
    assert res.v.shape == (3, 2) and res.iterations.shape == (3,)


# -- the iteration cap --------------------------------------------------------------------------
def scalar(fn, dfn):
    def residual(v):
        return fn(v), dfn(v)

    return residual


def test_iter_below_iter_max_counts_as_converged_and_equal_does_not():
    # h(v) = v³ − 2 from v = 3: Newton needs a fixed number n of updates for tol 1e-12
    res_free = newton_raphson(scalar(lambda v: v**3 - 2, lambda v: 3 * v**2), np.array([[3.0]]),
                              iter_max=100, tol=1e-12, diagonal=True)
    n = int(res_free.iterations[0])
    assert res_free.converged[0] and n >= 3
    # 1e-12 on h → |δv| ≤ 1e-12/(3 v²) ≈ 2e-13 at the cube root of 2
    assert res_free.v[0, 0] == pytest.approx(2 ** (1 / 3), abs=1e-12)
    ok = newton_raphson(scalar(lambda v: v**3 - 2, lambda v: 3 * v**2), np.array([[3.0]]),
                        iter_max=n + 1, tol=1e-12, diagonal=True)
    cap = newton_raphson(scalar(lambda v: v**3 - 2, lambda v: 3 * v**2), np.array([[3.0]]),
                         iter_max=n, tol=1e-12, diagonal=True)
    assert ok.converged[0] and ok.iterations[0] == n  # n < n + 1: converged
    assert not cap.converged[0] and cap.iterations[0] == n  # n updates used up the cap: iter ≥ iter_M


def test_start_on_the_root_needs_no_update():
    res = newton_raphson(scalar(lambda v: v - 1.0, lambda v: np.ones_like(v)), np.array([[1.0]]),
                         iter_max=1, diagonal=True)
    assert res.converged[0] and res.iterations[0] == 0


def test_no_root_is_reported_not_converged_after_iter_max():
    # v² + 1 = 0 has no real root: Newton wanders without ever meeting the tolerance
    res = newton_raphson(scalar(lambda v: v**2 + 1, lambda v: 2 * v), np.array([[0.7], [3.0]]),
                         iter_max=20, diagonal=True)
    assert not res.converged.any()
    np.testing.assert_array_equal(res.iterations, [20, 20])
    assert np.all(res.residual >= 1.0)  # |v² + 1| ≥ 1 for every real v


def test_singular_jacobian_is_not_converged_and_raises_nothing():
    # diagonal form: J_v = 2v is zero at the start v = 0
    res = newton_raphson(scalar(lambda v: v**2 - 1, lambda v: 2 * v), np.array([[0.0], [2.0]]), diagonal=True)
    assert not res.converged[0]
    assert res.iterations[0] == 0  # stopped before taking the non-finite step
    assert res.converged[1]  # the regular row of the same batch is unaffected
    assert res.v[1, 0] == pytest.approx(1.0, abs=1e-10)  # |h| ≤ 1e-10 → |δv| ≤ 1e-10/2

    # full form: a J_v that is singular everywhere (rank 1) for a 2×2 system
    def rank_one(v):
        h = np.stack([v[..., 0] + v[..., 1] - 1, 2 * (v[..., 0] + v[..., 1]) - 5], axis=-1)
        jv = np.broadcast_to(np.array([[1.0, 1.0], [2.0, 2.0]]), v.shape[:-1] + (2, 2)).copy()
        return h, jv

    res = newton_raphson(rank_one, np.array([[0.0, 0.0]]))
    assert not res.converged[0]
    assert np.isfinite(res.v).all()


def test_diagonal_and_full_forms_agree():
    # three decoupled equations v_i³ + v_i − c_i = 0, given once as a diagonal J_v and once as a full one
    c = np.array([[1.0, -3.0, 10.0], [0.5, 2.0, -7.0]])

    def diag(v):
        return v**3 + v - c, 3 * v**2 + 1

    def full(v):
        h, d = diag(v)
        return h, d[..., :, None] * np.eye(3)

    v0 = np.zeros_like(c)
    a = newton_raphson(diag, v0, diagonal=True, tol=1e-13)
    b = newton_raphson(full, v0, diagonal=False, tol=1e-13)
    assert a.converged.all() and b.converged.all()
    np.testing.assert_array_equal(a.iterations, b.iterations)
    # 1e-14: the same Newton sequence, a division against a 3×3 solve of a diagonal matrix
    np.testing.assert_allclose(a.v, b.v, rtol=0, atol=1e-14)
    np.testing.assert_allclose(a.v**3 + a.v, c, atol=1e-12)  # it is the root
    # the conditioning measures of the two forms agree too; 1e-12 relative: det and SVD round-off
    np.testing.assert_allclose(det_jv(a.jv, diagonal=True), det_jv(b.jv), rtol=1e-12)
    np.testing.assert_allclose(smallest_singular_value(a.jv, diagonal=True), smallest_singular_value(b.jv), rtol=1e-12)


def test_conditioning_measures_on_known_matrices():
    jv = np.array([[[3.0, 0.0], [0.0, -0.5]], [[1.0, 2.0], [2.0, 4.0]]])
    np.testing.assert_allclose(det_jv(jv), [1.5, 0.0], atol=1e-14)  # |3·(−0.5)|, a rank-1 matrix
    # singular values of diag(3, −0.5) are 3 and 0.5; the rank-1 matrix has σ_min = 0
    np.testing.assert_allclose(smallest_singular_value(jv), [0.5, 0.0], atol=1e-14)


# -- the coupling matrix against an implicit function ---------------------------------------
def implicit_h(u, v):
    """A 2-equation loop in 2 dependent and 2 independent coordinates."""
    h = np.stack([
        v[..., 0] ** 2 + v[..., 1] - u[..., 0] - 2.0,
        v[..., 0] + np.sin(v[..., 1]) - u[..., 0] * u[..., 1],
    ], axis=-1)
    jv = np.empty(v.shape[:-1] + (2, 2))
    jv[..., 0, 0], jv[..., 0, 1] = 2 * v[..., 0], 1.0
    jv[..., 1, 0], jv[..., 1, 1] = 1.0, np.cos(v[..., 1])
    ju = np.empty(v.shape[:-1] + (2, 2))
    ju[..., 0, 0], ju[..., 0, 1] = -1.0, 0.0
    ju[..., 1, 0], ju[..., 1, 1] = -u[..., 1], -u[..., 0]
    return h, jv, ju


def solve_v(u, v0):
    res = newton_raphson(lambda v: implicit_h(u, v)[:2], v0, tol=1e-13, iter_max=50)
    assert res.converged.all()
    return res.v


def test_coupling_matrix_matches_finite_differences_of_the_implicit_function():
    # pick the configurations, then the u that makes them closed: u1 = v1² + v2 − 2, u2 = (v1 + sin v2)/u1
    v_true = np.array([[1.5, 0.5], [1.8, 0.2]])
    u1 = v_true[:, 0] ** 2 + v_true[:, 1] - 2.0
    u = np.stack([u1, (v_true[:, 0] + np.sin(v_true[:, 1])) / u1], axis=1)
    v = solve_v(u, v_true + 0.05)
    np.testing.assert_allclose(v, v_true, atol=1e-12)  # NR lands back on the chosen configuration
    _, jv, ju = implicit_h(u, v)
    b = coupling_matrix(ju, jv)
    step = 1e-6
    fd = np.empty_like(b)
    for k in range(2):
        du = np.zeros_like(u)
        du[:, k] = step
        fd[:, :, k] = (solve_v(u + du, v) - solve_v(u - du, v)) / (2 * step)
    # central differences: truncation ~ step²·|v'''| ≈ 1e-12, round-off ~ 1e-13/step = 1e-7 at worst
    np.testing.assert_allclose(b, fd, rtol=0, atol=2e-7)
    # and it is the velocity relation of eq. (8): J_u + J_v B_vu = 0
    np.testing.assert_allclose(ju + jv @ b, 0.0, atol=1e-13)
