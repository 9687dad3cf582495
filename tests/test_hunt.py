"""The Hunt platform (section 5): closure, inverse Jacobian, κ, workspace and GDI."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import HUNT_G, HUNT_LOWER, HUNT_OPT, HUNT_UPPER
from penalopt.engine.tree import split_subtrees
from penalopt.mechanisms import AssemblySettings, HuntPlatform
from penalopt.mechanisms.hunt import Workspace, leg_geometry, make_workspace, rotation_rp
from penalopt.penalty import PenalisedObjective, PenaltySettings

SETTINGS = AssemblySettings(eps={"det": 1e-3})  # the shipped configs/hunt.yaml values
DESIGNS = {"G": HUNT_G, "optimum": HUNT_OPT}


def hunt(**options) -> HuntPlatform:
    return HuntPlatform("gdi", SETTINGS, options)


@pytest.fixture(scope="module")
def full() -> HuntPlatform:
    return hunt()  # the default 1125-pose workspace


def wrap(a):
    return np.angle(np.exp(1j * np.asarray(a)))


def custom_poses(mech: HuntPlatform, offsets: np.ndarray, rotations: np.ndarray) -> HuntPlatform:
    """Point a mechanism at an arbitrary list of poses (only the closed-form solver needs no tree)."""
    p = len(offsets)
    mech.workspace = Workspace(offsets, rotations, np.zeros(p, dtype=np.int64), (np.arange(p),),
                               np.array([f"pose{j}" for j in range(p)], dtype=object))
    return mech


def inverse_kappa(mech: HuntPlatform, design: np.ndarray) -> np.ndarray:
    """1/κ at every pose of mech's workspace, through the model's own pipeline."""
    d = design[None, :]
    geom = leg_geometry(d)
    phi, ok, _ = mech.solve_closure(d, geom)
    assert ok.all()
    s, _, rvec, _, trans = mech.jacobian_terms(d, geom, phi)
    return mech.inverse_condition(mech.inverse_jacobian(s, rvec, trans), d[:, 9])[0]


# -- the workspace -------------------------------------------------------------------------------
def test_rotation_matches_scipys_intrinsic_zyx():
    rng = np.random.default_rng(0)
    roll, pitch, yaw = rng.uniform(-1.0, 1.0, (3, 20))
    ours = rotation_rp(roll, pitch, yaw)
    ref = Rotation.from_euler("ZYX", np.stack([yaw, pitch, roll], axis=1)).as_matrix()
    np.testing.assert_allclose(ours, ref, atol=1e-15)  # products of cosines: exact to round-off


def test_default_workspace_is_1125_poses_in_a_continuation_tree(full):
    ws = full.workspace
    assert ws.n_poses == 1125 == 5**3 * 3**2
    # recover each pose's grid coordinates from its geometry: 15 mm steps, 15° steps
    pos = np.rint(ws.offsets / 15.0).astype(int)
    np.testing.assert_allclose(ws.offsets, pos * 15.0, atol=1e-12)
    roll = np.degrees(np.arctan2(ws.rotations[:, 2, 1], ws.rotations[:, 2, 2]))
    pitch = np.degrees(-np.arcsin(ws.rotations[:, 2, 0]))
    yaw = np.degrees(np.arctan2(ws.rotations[:, 1, 0], ws.rotations[:, 0, 0]))
    ang = np.rint(np.stack([roll, pitch], axis=1) / 15.0).astype(int)
    np.testing.assert_allclose(np.stack([roll, pitch], axis=1), ang * 15.0, atol=1e-9)
    np.testing.assert_allclose(yaw, 0.0, atol=1e-9)
    grid = np.concatenate([pos, ang], axis=1)
    assert set(map(tuple, grid)) == {(a, b, c, d, e) for a in range(-2, 3) for b in range(-2, 3)
                                     for c in range(-2, 3) for d in (-1, 0, 1) for e in (-1, 0, 1)}
    # ring 0 is the home pose alone: the centre of the cube, platform level
    assert len(ws.rings[0]) == 1
    home = int(ws.rings[0][0])
    assert np.all(grid[home] == 0)
    np.testing.assert_allclose(ws.rotations[home], np.eye(3), atol=1e-15)
    # the rings partition the poses, ring r = Chebyshev distance r from home
    all_poses = np.concatenate(ws.rings)
    assert sorted(all_poses.tolist()) == list(range(1125))
    ring_of = np.empty(1125, dtype=int)
    for r, ring in enumerate(ws.rings):
        ring_of[ring] = r
    np.testing.assert_array_equal(ring_of, np.max(np.abs(grid), axis=1))
    # every pose but home is seeded by a neighbour (one grid step) in the previous ring
    others = np.flatnonzero(ring_of > 0)
    parents = ws.parent[others]
    np.testing.assert_array_equal(ring_of[parents], ring_of[others] - 1)
    assert np.max(np.abs(grid[others] - grid[parents])) == 1


def test_smaller_workspaces_for_cheap_tests():
    ws = make_workspace(20.0, 3, [0.0])
    assert ws.n_poses == 27 and len(ws.rings) == 2
    single = make_workspace(0.0, 1, [0.0])
    assert single.n_poses == 1 and np.all(single.parent == 0)


# -- the closure ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name", DESIGNS)
def test_closed_form_closes_every_leg_and_agrees_with_reach(full, name):
    d = DESIGNS[name][None, :]
    geom = leg_geometry(d)
    points, _ = full.platform_points(d, geom)
    phi, closable = full.closed_form(d, geom, points)
    assert closable.all()
    tip = full.crank_tip(d, geom, phi)
    rod = np.linalg.norm(points - tip, axis=-1)
    # rods of 200–300 mm reproduced to 1e-9 mm: the arccos is well inside (−1, 1) here
    np.testing.assert_allclose(rod, d[0, 2], atol=1e-9)
    crank = np.linalg.norm(tip - geom.pivot[:, None], axis=-1)
    np.testing.assert_allclose(crank, d[0, 1], atol=1e-9)
    # each tip lies in its actuator's plane (⟂ to the axis e through the pivot)
    np.testing.assert_allclose(np.einsum("npia,nia->npi", tip - geom.pivot[:, None], geom.axis), 0.0, atol=1e-9)


def test_closable_is_the_reach_of_the_crank_circle():
    # a leg closes iff LS lies between the nearest and farthest points of the crank's circle
    mech = hunt(grid=3, orientations_deg=[-15.0, 15.0])
    rng = np.random.default_rng(5)
    d = rng.uniform(HUNT_LOWER, HUNT_UPPER, (40, 10))
    geom = leg_geometry(d)
    points, _ = mech.platform_points(d, geom)
    _, closable = mech.closed_form(d, geom, points)
    rel = points - geom.pivot[:, None]
    axial = np.einsum("npia,nia->npi", rel, geom.axis)
    radial = np.linalg.norm(rel - axial[..., None] * geom.axis[:, None], axis=-1)
    li, ls = d[:, 1][:, None, None], d[:, 2][:, None, None]
    near = np.hypot(axial, radial - li)
    far = np.hypot(axial, radial + li)
    margin = np.minimum(ls - near, far - ls)
    decided = np.abs(margin) > 1e-9  # leave out legs within round-off of tangency
    np.testing.assert_array_equal(closable[decided], (margin >= 0)[decided])
    assert closable.any() and (~closable).any()


@pytest.mark.parametrize("name", DESIGNS)
def test_newton_raphson_matches_the_closed_form_over_the_whole_workspace(full, name):
    d = DESIGNS[name][None, :]
    geom = leg_geometry(d)
    phi_nr, conv, iters = full.solve_closure(d, geom)
    phi_cf, ok, _ = hunt(solver="closed_form").solve_closure(d, geom)
    assert conv.all() and ok.all()
    assert phi_nr.shape == (1, 1125, 6)
    assert iters.max() < SETTINGS.iter_max and iters.sum() > 0  # the continuation did real work
    # NR stops at |h|/LS² ≤ 1e-10; |∂h/∂φ|/LS² ≳ 0.2 here, so |δφ| ≲ 5e-10 rad
    np.testing.assert_allclose(wrap(phi_nr - phi_cf), 0.0, atol=1e-8)


# -- the inverse Jacobian --------------------------------------------------------------------
def crank_angles(design: np.ndarray, geom, centre: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Knee-out crank angles for one platform pose (centre in mm, rot a 3×3), by the closed form."""
    pts = centre + geom.platform_joint[0] @ rot.T
    phi, ok = HuntPlatform.closed_form(design[None, :], geom, pts[None, None])
    assert ok.all()
    return phi[0, 0]


@pytest.mark.parametrize("name", DESIGNS)
def test_inverse_jacobian_matches_finite_differences_of_the_closure(full, name):
    design = DESIGNS[name]
    d = design[None, :]
    geom = leg_geometry(d)
    phi, conv, _ = full.solve_closure(d, geom)
    s, _, rvec, _, trans = full.jacobian_terms(d, geom, phi)
    a_inv = full.inverse_jacobian(s, rvec, trans)[0]
    ws = full.workspace
    step = 1e-6  # mm for translations, rad for rotations
    for j in (int(ws.rings[0][0]), 17, 400, 777, 1124):
        centre = ws.offsets[j] + np.array([0.0, 0.0, design[0]])
        rot = ws.rotations[j]
        fd = np.empty((6, 6))
        for k in range(6):
            twist = np.zeros(6)
            twist[k] = step
            # a small motion: translate by v·dt, turn by ω·dt about the world axes (spatial ω)
            plus = crank_angles(design, geom, centre + twist[:3], Rotation.from_rotvec(twist[3:]).as_matrix() @ rot)
            minus = crank_angles(design, geom, centre - twist[:3], Rotation.from_rotvec(-twist[3:]).as_matrix() @ rot)
            fd[:, k] = wrap(plus - minus) / (2 * step)
        # entries are ~5e-3 rad/mm and ~0.5 rad/rad; central differences: truncation ~ step²·φ''' ≈ 1e-12,
        # round-off of the arccos ~ 1e-16/step ≈ 1e-10
        np.testing.assert_allclose(a_inv[j], fd, rtol=1e-6, atol=1e-8)


# -- κ ------------------------------------------------------------------------------------------
def test_inverse_condition_is_that_of_the_normalised_forward_jacobian(full):
    d = HUNT_G[None, :]
    geom = leg_geometry(d)
    phi, _, _ = full.solve_closure(d, geom)
    s, _, rvec, _, trans = full.jacobian_terms(d, geom, phi)
    a_inv = full.inverse_jacobian(s, rvec, trans)[0, ::50]
    lc = HUNT_G[9]
    got = full.inverse_condition(a_inv, lc)
    # eq. (25): ẋ = J q̇ with J = A_inv⁻¹; the position rows are divided by the characteristic
    # length 1/LC; κ is the 2-norm condition number of what results
    j = np.linalg.inv(a_inv)
    j_norm = np.diag([lc, lc, lc, 1.0, 1.0, 1.0]) @ j
    ref = 1.0 / np.linalg.cond(j_norm)
    np.testing.assert_allclose(got, ref, rtol=1e-9)  # two SVDs of 6×6 matrices with κ ≲ 1e2


def test_kappa_is_one_for_an_isotropic_normalised_jacobian():
    rng = np.random.default_rng(2)
    q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    lc = 0.0061
    a_inv = q @ np.diag([lc, lc, lc, 1.0, 1.0, 1.0])  # normalises to the orthogonal matrix q
    assert HuntPlatform.inverse_condition(a_inv, lc) == pytest.approx(1.0, abs=1e-12)  # σ's of q are 1
    # and with prescribed singular values the ratio is read back
    u, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    sig = np.array([4.0, 3.0, 2.5, 2.0, 1.5, 0.8])
    a_inv = (u * sig) @ q.T @ np.diag([lc, lc, lc, 1.0, 1.0, 1.0])
    assert HuntPlatform.inverse_condition(a_inv, lc) == pytest.approx(0.8 / 4.0, rel=1e-12)
    # a singular Jacobian has 1/κ = 0, not NaN
    assert HuntPlatform.inverse_condition(np.zeros((6, 6)), lc) == 0.0


def random_poses(n: int, seed: int):
    rng = np.random.default_rng(seed)
    offsets = rng.uniform(-30.0, 30.0, (n, 3))
    rotations = rotation_rp(*np.radians(rng.uniform(-15.0, 15.0, (3, n))))
    return offsets, rotations


@pytest.mark.parametrize("name", DESIGNS)
def test_inverse_kappa_is_unchanged_by_the_designs_120_degree_symmetry(name):
    design = DESIGNS[name]
    offsets, rotations = random_poses(60, seed=4)
    base = inverse_kappa(custom_poses(hunt(solver="closed_form"), offsets, rotations), design)
    # the legs come in three pairs 120° apart: turning the pose about z by 120° permutes the legs
    # and turns every row of A_inv by the same rotation, which the normalisation commutes with
    rz = rotation_rp(0.0, 0.0, np.radians(120.0))
    turned = inverse_kappa(custom_poses(hunt(solver="closed_form"), offsets @ rz.T, rz @ rotations @ rz.T), design)
    np.testing.assert_allclose(turned, base, rtol=1e-9)  # SVD round-off on κ ≲ 1e2
    assert np.ptp(base) > 0.01  # the poses are genuinely different from one another
    # 60° is not a symmetry of this geometry: the values do change
    r60 = rotation_rp(0.0, 0.0, np.radians(60.0))
    other = inverse_kappa(custom_poses(hunt(solver="closed_form"), offsets @ r60.T, r60 @ rotations @ r60.T), design)
    assert np.max(np.abs(other - base)) > 1e-3


def test_gdi_is_invariant_under_a_change_of_length_unit():
    # scale every length by λ (cube too) and the inverse length LC by 1/λ: κ of the normalised
    # Jacobian is dimensionless, so the GDI cannot change
    lam = 2.5
    lengths = np.array([1, 1, 1, 1, 1, 1, 0, 0, 0, 0], dtype=bool)
    scaled = np.where(lengths, HUNT_OPT * lam, HUNT_OPT)
    scaled[9] = HUNT_OPT[9] / lam
    a = hunt(grid=3, cube_side_mm=60.0).evaluate(HUNT_OPT[None, :])
    b = hunt(grid=3, cube_side_mm=60.0 * lam).evaluate(scaled[None, :])
    assert a.feasible[0] and b.feasible[0]
    assert b.value[0] == pytest.approx(a.value[0], rel=1e-9)  # round-off of 243 SVDs
    # whereas LC alone does matter: it is a genuine design parameter
    c = hunt(grid=3).evaluate(np.where(np.arange(10) == 9, HUNT_OPT[9] * 2, HUNT_OPT)[None, :])
    assert abs(c.value[0] - a.value[0]) > 1.0


# -- the GDI ---------------------------------------------------------------------------------------
def test_gdi_at_g_and_at_the_papers_optimum(full):
    res = full.evaluate(np.stack([HUNT_G, HUNT_OPT]))
    assert res.feasible.all()
    g, opt = res.value
    # our model's values; the computation is deterministic, 1e-6 % leaves room for LAPACK builds only
    assert g == pytest.approx(25.684516, abs=1e-6)
    assert opt == pytest.approx(58.610833, abs=1e-6)
    # Table II gives 26.45 % at G and 58.12 % at the optimum: we are 0.77 points below at G and
    # 0.49 above at the optimum. The paper's figures of the geometry and its workspace are
    # missing, so both are our reconstruction (docs/hunt.md); a point of GDI bounds that gap.
    assert g == pytest.approx(26.45, abs=1.0)
    assert opt == pytest.approx(58.12, abs=1.0)
    # GDI is a mean of 1/κ ∈ (0, 1], in %
    d = HUNT_G[None, :]
    geom = leg_geometry(d)
    phi, _, _ = full.solve_closure(d, geom)
    s, _, rvec, _, trans = full.jacobian_terms(d, geom, phi)
    per_pose = full.inverse_condition(full.inverse_jacobian(s, rvec, trans), d[:, 9])[0]
    assert np.all((per_pose > 0) & (per_pose <= 1))
    assert 100 * per_pose.mean() == pytest.approx(g, rel=1e-12)  # eq. (26) over equal-volume poses


def test_newton_and_closed_form_solvers_give_the_same_gdi(full):
    designs = np.stack([HUNT_G, HUNT_OPT])
    a = full.evaluate(designs)
    b = hunt(solver="closed_form").evaluate(designs)
    # φ agrees to 1e-8 rad (see above), which moves 1/κ by ≲ 1e-8
    np.testing.assert_allclose(a.value, b.value, rtol=1e-8)


def test_population_in_one_call_equals_one_at_a_time():
    mech = hunt(grid=3, chunk_designs=2)  # chunks of two: the batch crosses chunk boundaries
    rng = np.random.default_rng(9)
    designs = np.vstack([HUNT_G, HUNT_OPT, rng.uniform(HUNT_LOWER, HUNT_UPPER, (5, 10)),
                         np.where(np.arange(10) == 2, 50.0, HUNT_G)])
    together = mech.evaluate(designs)
    single = hunt(grid=3)
    apart = [single.evaluate(row[None, :]) for row in designs]
    np.testing.assert_array_equal(together.feasible, [r.feasible[0] for r in apart])
    np.testing.assert_array_equal(together.reason, [r.reason[0] for r in apart])
    # the NR work of designs whose loops close everywhere (failing ones: see the test below)
    closes = np.isfinite(together.raw_value)
    np.testing.assert_array_equal(together.nr_iterations[closes], np.array([r.nr_iterations[0] for r in apart])[closes])
    # per-design arithmetic is the same either way; 1e-12 only allows for BLAS blocking differences
    np.testing.assert_allclose(together.raw_value, [r.raw_value[0] for r in apart], rtol=1e-12)
    np.testing.assert_allclose(together.conditioning, [r.conditioning[0] for r in apart], rtol=1e-12)
    assert together.feasible.sum() >= 2 and (~together.feasible).sum() >= 1


def test_nr_iterations_of_a_failing_design_do_not_depend_on_its_batch():
    import numba

    if numba.get_num_threads() < 2:
        pytest.skip("with one thread the kernel never shares out poses")
    mech = hunt(grid=3)
    # closes at the home pose but not at a pose of the outer ring
    bad = np.array([248.0526, 201.4847, 169.4325, 168.9287, 79.2630, 15.6028, 2.5304, 48.1391, 10.9749, 0.2261])
    assert mech.evaluate(bad[None, :]).reason[0].startswith("nr_not_converged@")
    assert mech.evaluate(bad[None, :]).reason[0] != f"nr_not_converged@{mech.workspace.labels[mech.workspace.rings[0][0]]}"
    alone = mech.evaluate(bad[None, :])
    crowd = mech.evaluate(np.vstack([bad] + [HUNT_G] * numba.get_num_threads()))
    assert alone.reason[0] == crowd.reason[0]
    assert alone.nr_iterations[0] == crowd.nr_iterations[0]


def first_failing_in_continuation_order(mech: HuntPlatform, failing: np.ndarray) -> str:
    """Label of the first failing pose the continuation meets (home outward, ring by ring)."""
    order = np.concatenate(mech.workspace.rings)
    return mech.workspace.labels[order[np.flatnonzero(failing[order])[0]]]


def test_near_singular_transmission_is_reported():
    design = np.array([132.529, 268.807, 285.427, 89.28, 51.815, 53.471, 3.654, 48.582, 45.396, 0.961])
    mech = hunt()
    res = mech.evaluate(design[None, :])
    # the product over the legs of |cos| of the angle between the rod and the crank-tip velocity
    # direction e × c, computed here from the tips at every pose; below ε = 1e-3 at the home pose
    d = design[None, :]
    geom = leg_geometry(d)
    points, _ = mech.platform_points(d, geom)
    phi, _ = mech.closed_form(d, geom, points)
    tip = mech.crank_tip(d, geom, phi)[0]  # (poses, legs, 3)
    s = points[0] - tip
    ec = np.cross(geom.axis[0][None], tip - geom.pivot[0][None])
    cosines = np.abs(np.sum(s * ec, axis=-1)) / (np.linalg.norm(s, axis=-1) * np.linalg.norm(ec, axis=-1))
    per_pose = np.prod(cosines, axis=1)
    home = int(mech.workspace.rings[0][0])
    assert per_pose[home] < 1e-3
    assert res.reason[0] == f"det_jv_below_eps@{first_failing_in_continuation_order(mech, per_pose < 1e-3)}"
    # the recorded conditioning is the worst pose's; same quantity, so round-off only
    assert res.conditioning[0] == pytest.approx(per_pose.min(), rel=1e-9)


def test_an_unassemblable_design_gets_a_finite_penalised_value(full):
    objective = PenalisedObjective(full, HUNT_LOWER, HUNT_UPPER, PenaltySettings(reference=HUNT_G))
    inside = np.where(np.arange(10) == 2, 50.0, HUNT_G)  # LS at its lower bound: rods far too short
    outside = np.where(np.arange(10) == 2, 1.0, HUNT_G)  # LS tiny, below its bound as well
    batch = objective(np.stack([inside, outside]))
    assert np.all(np.isfinite(batch.value))
    assert not batch.feasible.any()
    home = int(full.workspace.rings[0][0])
    # the continuation starts at the home pose, and fails there already
    assert batch.reason[0] == f"nr_not_converged@{full.workspace.labels[home]}"
    assert batch.reason[1] == "below_lower@LS"
    # at the home pose no leg can reach: the rod is shorter than the gap to the crank circle
    d = inside[None, :]
    geom = leg_geometry(d)
    points, _ = full.platform_points(d, geom)
    rel = points[0, home] - geom.pivot[0]
    axial = np.sum(rel * geom.axis[0], axis=1)
    radial = np.linalg.norm(rel - axial[:, None] * geom.axis[0], axis=1)
    assert np.all(np.hypot(axial, radial - inside[1]) > inside[2])
    # the GDI is maximised: the penalised value is the border's minus slope·d, d in bound ranges
    for i, x in enumerate((inside, outside)):
        border = batch.border[i]
        d_ref = np.linalg.norm((x - border) / (HUNT_UPPER - HUNT_LOWER))
        assert batch.distance[i] == pytest.approx(d_ref, rel=1e-9)  # same line, round-off
        assert batch.value[i] == pytest.approx(batch.border_value[i] - 100.0 * d_ref, rel=1e-9)
        assert batch.value[i] < batch.border_value[i]
        again = full.evaluate(border[None, :])
        assert again.feasible[0] and again.value[0] == pytest.approx(batch.border_value[i], rel=1e-12)


def test_compiled_and_numpy_kernels_agree(full):
    rng = np.random.default_rng(21)
    designs = np.vstack([
        HUNT_G, HUNT_OPT,
        [132.529, 268.807, 285.427, 89.28, 51.815, 53.471, 3.654, 48.582, 45.396, 0.961],  # det fails
        np.where(np.arange(10) == 2, 50.0, HUNT_G),  # does not close
        rng.uniform(HUNT_LOWER, HUNT_UPPER, (12, 10)),
    ])
    a = full.evaluate(designs)  # compiled, the default
    b = hunt(kernel="numpy").evaluate(designs)
    np.testing.assert_array_equal(a.feasible, b.feasible)
    np.testing.assert_array_equal(a.reason, b.reason)
    # NR work agrees wherever the loops close at every pose (where they do not, the two paths
    # count the updates of the failed poses differently, which says nothing about the design)
    closes = np.isfinite(b.raw_value)
    np.testing.assert_array_equal(a.nr_iterations[closes], b.nr_iterations[closes])
    # the compiled path gets κ from the eigenvalues of M Mᵀ, the numpy path from an SVD: the GDI
    # (a mean of 1125 values of 1/κ) agrees to 1e-9 % absolute, the squaring costing a few digits
    np.testing.assert_allclose(a.raw_value, b.raw_value, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.value, b.value, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.conditioning, b.conditioning, rtol=1e-9)  # same products of cosines
    assert a.feasible.sum() >= 3 and {r.split("@")[0] for r in a.reason} >= {"", "nr_not_converged", "det_jv_below_eps"}


@pytest.mark.parametrize("kernel", ["compiled", "numpy"])
def test_feasibility_alone_matches_the_full_evaluation(kernel):
    # the bisection asks only "feasible?" (need_value=False); that answer must not change
    # (the reason may name another failing pose: the contract leaves it incomplete there)
    rng = np.random.default_rng(8)
    designs = np.vstack([HUNT_G, HUNT_OPT, rng.uniform(HUNT_LOWER, HUNT_UPPER, (10, 10))])
    mech = hunt(kernel=kernel, grid=3)
    full_eval = mech.evaluate(designs)
    quick = mech.evaluate(designs, need_value=False)
    np.testing.assert_array_equal(quick.feasible, full_eval.feasible)
    assert full_eval.feasible.any() and not full_eval.feasible.all()
    np.testing.assert_array_equal(quick.reason == "", full_eval.reason == "")


@pytest.mark.parametrize("parts", [2, 3])
def test_one_design_shared_among_threads_gives_the_sequential_sweep_bit_for_bit(full, parts):
    """evaluate_design_split (a single design's poses shared among threads) against the
    sequential kernel: every output equal bit for bit (same arithmetic per pose, verdict at the
    first failing pose in the global order), with and without the value and the probe."""
    from penalopt.mechanisms import hunt_kernel as hk

    ws = full.workspace
    rng = np.random.default_rng(5)
    near = HUNT_G + rng.normal(0.0, 0.06, (25, 10)) * (HUNT_UPPER - HUNT_LOWER)
    x = np.clip(np.vstack([HUNT_G, near, rng.uniform(HUNT_LOWER, HUNT_UPPER, (25, 10))]), HUNT_LOWER, HUNT_UPPER)
    split, lengths = split_subtrees(ws.order, ws.parent, parts)
    # every pose but home in exactly one part, after its parent (home or the same part)
    members = split[split >= 0]
    assert sorted(members.tolist()) == sorted(ws.order[1:].tolist()) and lengths.sum() == len(ws.order) - 1
    home = ws.order[0]
    for k in range(parts):
        row = split[k, : lengths[k]].tolist()
        seen = {home}
        for q in row:
            assert ws.parent[q] in seen
            seen.add(q)
    checked_fail = 0
    for need_value in (True, False):
        probe = full.evaluate(x, need_value=False).fail_index if not need_value else np.full(len(x), -1)
        ref = hk.evaluate_designs(x, ws.offsets, ws.rotations, ws.order, ws.parent, True, 20, 1e-10, 1e-3,
                                  need_value, probe)
        for i in range(len(x)):
            got = hk.evaluate_design_split(x[i : i + 1], ws.offsets, ws.rotations, ws.order, ws.parent, split,
                                           lengths, True, 20, 1e-10, 1e-3, need_value, probe[i : i + 1])
            for a, b in zip(ref, got):
                np.testing.assert_array_equal(a[i : i + 1], b)
        checked_fail += int((~ref[0]).sum())
        assert ref[0].sum() >= 10
    assert checked_fail >= 20  # failing designs, whose verdict and counts depend on where the sweep stops
