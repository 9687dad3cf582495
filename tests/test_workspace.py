"""The workspace protocol (penalopt.engine.workspace) on the planar 3-RPR robot, against closed forms.

Independent checks: the 3-RPR's Jacobian written from its textbook rows [e_kᵀ, (R(φ) p_k × e_k)_z]
in numpy, its leg lengths from the geometry, the isotropic design of the literature (legs
tangent to the platform circle, cos β = rp/Rb: κ₂ = 1 at the centre with L = √2·rp) and the
radial design (β = 0: a parallel singularity at the centre).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from penalopt.engine.linalg import GRAM_FLOOR, MEAN_FLOOR
from penalopt.engine.tree import grid_points, grid_tree, tree_order
from penalopt.engine.workspace import nearest_earlier_tree
from penalopt.mechanisms import MECHANISMS, AssemblySettings
from penalopt.mechanisms.base import MechanismOptionError

REPO = Path(__file__).resolve().parent.parent
RPR3 = MECHANISMS.resolve("rpr3")
SETTINGS = AssemblySettings()


def robot(objective="gdi", **options):
    return RPR3(objective, SETTINGS, options)


def textbook(design, poses, L):
    """(ρ (P, 3), J (P, 3, 3)) of a 3-RPR from its geometry, the angular column per radian / L."""
    rb, rp, beta = design
    a = np.radians(90.0 + 120.0 * np.arange(3))
    base = rb * np.stack([np.cos(a), np.sin(a)], -1)
    plat = rp * np.stack([np.cos(a + np.radians(beta)), np.sin(a + np.radians(beta))], -1)
    rho, jac = [], []
    for x, y, phi in poses:
        c, s = math.cos(math.radians(phi)), math.sin(math.radians(phi))
        q = plat @ np.array([[c, s], [-s, c]])  # rows R(φ) p_k
        d = np.array([x, y]) + q - base
        n = np.linalg.norm(d, axis=1)
        e = d / n[:, None]
        rho.append(n)
        jac.append(np.column_stack([e, (q[:, 0] * e[:, 1] - q[:, 1] * e[:, 0]) / L]))
    return np.array(rho), np.array(jac)


def inverse_condition(j):
    sv = np.linalg.svd(j, compute_uv=False)
    return sv[..., -1] / sv[..., 0]


def test_the_isotropic_3rpr_has_unit_condition_number_and_the_radial_one_is_singular():
    rb, rp = 200.0, 80.0
    beta = math.degrees(math.acos(rp / rb))  # legs tangent to the platform circle
    mech = robot("worst_inverse_condition", workspace=[0.0, 0.0, 0.0], characteristic_length=math.sqrt(2) * rp)
    r = mech.evaluate(np.array([[rb, rp, beta], [rb, rp, -beta], [rb, rp, 0.0]]))
    # κ₂ = 1 exactly in exact arithmetic; the SVD of a 3×3 matrix of O(1) entries is good to a
    # few ulps, 1e-12 leaves room for any LAPACK
    assert r.feasible[:2].all()
    assert np.allclose(r.value[:2], 1.0, atol=1e-12)
    assert not r.feasible[2]
    assert r.reason[2] == "inverse_condition_below_eps@x=0mm,y=0mm,phi=0deg"
    assert r.margin[2] < 0  # a graded margin, for the border search's interpolation


def test_gdi_and_worst_index_equal_the_textbook_jacobian_over_the_grid():
    grid = {"x": [-40.0, 40.0, 20.0], "y": [-30.0, 30.0, 30.0], "phi": [-20.0, 20.0, 10.0]}
    designs = np.array([[200.0, 60.0, 30.0], [180.0, 90.0, 55.0], [250.0, 40.0, -40.0]])
    gdi = robot("gdi", workspace={"grid": grid}, characteristic_length=120.0)
    worst = robot("worst_inverse_condition", workspace={"grid": grid}, characteristic_length=120.0)
    poses = grid_points([np.arange(-40, 41, 20.0), [-30.0, 0.0, 30.0], np.arange(-20, 21, 10.0)])
    assert np.array_equal(gdi.u, poses)
    rg, rw = gdi.evaluate(designs), worst.evaluate(designs)
    assert rg.feasible.all() and rw.feasible.all()
    for i, design in enumerate(designs):
        rho, jac = textbook(design, poses, 120.0)
        ik = inverse_condition(jac)
        # both sides are SVDs of the same matrices, built by different formulae: 1e-9 relative
        # covers the rounding of the legs' unit vectors
        assert rg.value[i] == pytest.approx(100.0 * ik.mean(), rel=1e-9)
        assert rw.value[i] == pytest.approx(ik.min(), rel=1e-9)
        v = gdi.run(design[None])["v"][0]  # the engine's inverse kinematics: the leg lengths
        assert np.allclose(v, rho, rtol=1e-12, atol=1e-9)


def test_a_parameter_as_characteristic_length_is_the_same_as_that_length_fixed():
    # L a design parameter (as the Hunt platform's LC): here rp, so that the isotropic design
    # stays isotropic whatever its size
    designs = np.array([[200.0, 60.0, 30.0], [150.0, 90.0, 50.0]])
    by_name = robot("gdi", characteristic_length="rp").evaluate(designs).value
    for i, d in enumerate(designs):
        fixed = robot("gdi", characteristic_length=float(d[1])).evaluate(d[None]).value[0]
        assert by_name[i] == pytest.approx(fixed, rel=1e-12)  # the same arithmetic but one power


def test_candidate_region_counts_the_poses_reached_from_home_that_are_dexterous():
    grid = {"x": [-120.0, 120.0, 20.0], "y": [-120.0, 120.0, 20.0], "phi": 0.0}
    opts = dict(workspace={"grid": grid}, region="candidate", threshold=0.3, rho_min=60.0, rho_max=230.0,
                characteristic_length=100.0)
    mech = robot("workspace_fraction", **opts)
    design = np.array([200.0, 120.0, 20.0])
    got = mech.evaluate(design[None]).value[0]
    # independently: a pose is inside when its legs are within the stroke and 1/κ ≥ ε, and it is
    # reached when its whole path from home (the grid tree) is inside
    poses = mech.u
    rho, jac = textbook(design, poses, 100.0)
    ik = inverse_condition(jac)
    inside = (rho.min(axis=1) >= 60.0) & (rho.max(axis=1) <= 230.0) & (ik >= mech.eps["inverse_condition"])
    parent = grid_tree((13, 13, 1), (6, 6, 0))
    reached = inside.copy()
    for i in tree_order(parent)[1:]:
        reached[i] &= reached[parent[i]]
    expected = np.mean(reached & (ik >= 0.3))
    assert 0.05 < expected < 0.95  # the stroke and the threshold both bite on this grid
    assert np.mean(inside & (ik >= 0.3)) > expected  # and a dexterous pose lies behind one outside
    assert got == pytest.approx(expected, abs=1e-12)  # a count over 169 poses: exact
    assert mech.evaluate(np.array([[200.0, 60.0, 0.0]])).feasible[0] == np.False_  # home singular: infeasible


def test_workspace_options_are_refused_with_the_field_named():
    with pytest.raises(MechanismOptionError, match=r"workspace.home.x.*not on the grid"):
        robot(workspace={"grid": {"x": [-10, 10, 10]}, "home": {"x": 5.0}})
    with pytest.raises(MechanismOptionError, match=r"\['z'\] are not pose coordinates"):
        robot(workspace={"grid": {"z": [0, 1, 1]}})
    with pytest.raises(MechanismOptionError, match=r"workspace.grid.x.*min ≤ max"):
        robot(workspace={"grid": {"x": [10, -10, 5]}})
    with pytest.raises(MechanismOptionError, match=r"a pose has 3 coordinates"):
        robot(workspace=[0.0, 0.0])
    with pytest.raises(MechanismOptionError, match=r"region.*candidate"):
        robot("workspace_fraction")
    with pytest.raises(MechanismOptionError, match=r"region.*required"):
        robot("gdi", region="candidate")
    with pytest.raises(MechanismOptionError, match=r"characteristic_length.*'Lx'"):
        robot(characteristic_length="Lx")


def test_a_pose_list_is_followed_from_its_first_pose_by_nearest_predecessor():
    poses = np.array([[0.0, 0, 0], [30, 0, 0], [5, 0, 0], [28, 2, 0]])
    assert nearest_earlier_tree(poses, np.ones(3)).tolist() == [-1, 0, 0, 1]
    mech = robot(workspace=poses.tolist())
    assert np.array_equal(mech.u, poses) and mech.tree().tolist() == [-1, 0, 0, 1]


def test_evaluate_with_one_pose_from_the_command_line_gives_that_poses_index(tmp_path):
    design = [200.0, 60.0, 30.0]
    pose = [15.0, -10.0, 5.0]
    cmd = [str(Path(sys.executable).parent / "penalopt"), "evaluate", str(REPO / "configs" / "rpr3.yaml"),
           *[f"--design={n}={x}" for n, x in zip(("Rb", "rp", "beta"), design)],
           "--set", "mechanism.objective=worst_inverse_condition",
           "--set", f"mechanism.options.workspace=[{','.join(map(str, pose))}]"]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, check=True).stdout
    got = json.loads(out)
    _, jac = textbook(design, [pose], 100.0)  # configs/rpr3.yaml's L
    assert got["feasible"] and got["value"] == pytest.approx(inverse_condition(jac)[0], rel=1e-9)


@pytest.mark.parametrize("shape", [(3, 3), (6, 6), (6, 4), (3, 5)])
def test_the_compiled_inverse_condition_equals_lapacks_svd(shape):
    from penalopt.engine.linalg import inverse_condition as compiled

    rng = np.random.default_rng(sum(shape))
    for decades in (0, 3, 8):  # well conditioned, κ ~ 1e3, κ ~ 1e8
        u, _ = np.linalg.qr(rng.normal(size=(shape[0], shape[0])))
        v, _ = np.linalg.qr(rng.normal(size=(shape[1], shape[1])))
        s = np.logspace(0, -decades, min(shape))
        j = u[:, :len(s)] @ np.diag(s) @ v[:len(s)]
        w = rng.uniform(0.5, 2.0, shape[1])
        expected = inverse_condition(j * w)
        # one-sided Jacobi keeps σ_min to high relative accuracy: 1e-7 relative at κ = 1e8 leaves
        # room for LAPACK's own error, which grows with κ
        assert compiled(np.ascontiguousarray(j), w) == pytest.approx(expected, rel=1e-7 if decades == 8 else 1e-12)
    assert compiled(np.zeros(shape), np.ones(shape[1])) == 0.0  # singular: 0, not NaN
    bad = np.ones(shape)
    bad[0, 0] = np.nan
    assert compiled(bad, np.ones(shape[1])) == 0.0


@pytest.fixture(scope="module")
def lanes_against_scalar():
    """A compiled loop giving each matrix's 1/κ₂ alone (inverse_condition_in) and through the lanes
    (lane_put, flushed when full and after counts[k] matrices in turn, partial flushes included)."""
    from numba import njit

    from penalopt.engine.linalg import inverse_condition, lane_arrays, lane_flush, lane_put

    @njit(cache=False)
    def both(J, w, counts, floor):
        n, m, k = J.shape
        nc, nr = min(m, k), max(m, k)
        alone, together = np.empty(n), np.full(n, -1.0)
        a, gram, d, e = np.empty((nc, nr)), np.empty((nc, nc)), np.empty(nc), np.empty(nc)
        lanes = lane_arrays(nc, nr)
        put = 0
        c = 0
        for i in range(n):
            alone[i] = inverse_condition(J[i], w)
            lane_put(lanes, i, J[i], w, together, a, gram, d, e, floor)
            put += 1
            if put == counts[c % counts.size]:
                lane_flush(lanes, together, a, gram, d, e, floor)
                put, c = 0, c + 1
        lane_flush(lanes, together, a, gram, d, e, floor)
        return alone, together

    return both


@pytest.mark.parametrize("shape", [(6, 6), (3, 3), (6, 3), (2, 5), (4, 4)])
def test_jacobians_in_lanes_give_each_its_own_inverse_condition_bit_for_bit(lanes_against_scalar, shape):
    """The lanes run inverse_condition_in's operations in its order, matrix by matrix: the same
    1/κ₂ to the bit on matrices of every kind (the unrolled 6 × 6 and 3 × 3 reductions and the
    generic one; tall and wide), those below the Gram floor finished by Jacobi, those whose
    reduction would scale a row (tiny or huge entries) recomputed alone, non-finite ones 0, and
    whatever the number of matrices in a flush. Planted once: a lane's Gram sum in another order
    (r descending) — the equality fails."""
    rng = np.random.default_rng(sum(shape))
    n = 400
    J = rng.standard_normal((n, *shape)) * 50.0
    w = rng.uniform(0.5, 2.0, shape[1])
    J[40:80] *= 1e-80  # h below 1e-150: the scaled-row branch
    J[80:120] *= 1e80  # and above 1e150
    J[120:130, 0, 1] = np.nan  # not a number: 1/κ = 0
    J[130:140, -1, 0] = np.inf
    J[140:150] = J[140:141]  # equal matrices side by side
    nc = min(shape)
    for i in range(150, 160):  # nearly singular (σ from 1 to 1e-9): below the Gram floor, Jacobi
        u, _ = np.linalg.qr(rng.standard_normal((shape[0], shape[0])))
        v, _ = np.linalg.qr(rng.standard_normal((shape[1], shape[1])))
        J[i] = u[:, :nc] @ np.diag(np.logspace(0, -9, nc)) @ v[:nc] / w
    J[160:170, :, 0] = 0.0  # a zero column
    for i in range(170, 180):  # orthogonal: κ = 1 (λ_min a rounding above λ_max, clipped to 1)
        q, _ = np.linalg.qr(rng.standard_normal((max(shape), max(shape))))
        J[i] = q[:shape[0], :shape[1]] / w
    counts = np.array([8, 3, 1, 8, 5, 8, 7, 2])
    alone, together = lanes_against_scalar(np.ascontiguousarray(J), w, counts, GRAM_FLOOR)
    assert np.all(together >= 0.0)  # every matrix was flushed
    assert np.array_equal(alone, together)  # bit for bit, NaN-free (0 where not finite)
    assert np.all(alone[120:140] == 0.0)
    assert alone[150:160].max() < 1e-6 and alone[150:160].min() > 0.0  # Jacobi's small σ_min, kept
    assert 0.0 < alone[40:120].min()  # the scaled rows still have a condition number


@pytest.mark.parametrize("shape", [(6, 6), (3, 3), (6, 3)])
def test_lanes_of_a_mean_keep_the_gram_route_down_to_its_floor_within_its_error(lanes_against_scalar, shape):
    """With MEAN_FLOOR (1/κ₂ only averaged: the GDI alone) the lanes take the Gram route down to
    1/κ₂ = 1e-4 instead of Jacobi below 0.05. Against numpy's SVD its error is absolute, about
    ε/(1/κ₂) (observed ≤ 0.75 ε/(1/κ₂) from 1 down to 1e-8, on 6 × 6, 3 × 3 and 6 × 3): asserted
    ≤ 8 ε/(1/κ₂), and ≤ 1e-11 down to the floor (2.2e-12 at the floor by that model; a GDI in %
    moves by less than 1e-9 of a percent). Below the floor, Jacobi's answer, the scalar
    routine's to the bit. Planted once: MEAN_FLOOR = 1e-12 — the matrices near 1e-6 break the
    1e-11 bound."""
    rng = np.random.default_rng(7 + sum(shape))
    nc = min(shape)
    n = 160
    w = np.ones(shape[1])
    J = np.empty((n, *shape))
    inv_kappa = np.logspace(0, -6, n)  # 1 … 1e-6, through the band between the two floors and below
    for i in range(n):
        u, _ = np.linalg.qr(rng.standard_normal((shape[0], shape[0])))
        v, _ = np.linalg.qr(rng.standard_normal((shape[1], shape[1])))
        sigma = np.linspace(1.0, inv_kappa[i], nc) * rng.uniform(0.1, 10.0)
        J[i] = u[:, :nc] @ np.diag(sigma) @ v[:nc]
    counts = np.array([8, 5, 8, 3])
    alone, mean = lanes_against_scalar(np.ascontiguousarray(J), w, counts, MEAN_FLOOR)
    sv = np.linalg.svd(J, compute_uv=False)
    exact = sv[:, -1] / sv[:, 0]
    gram = exact >= MEAN_FLOOR * (1 + 1e-6)
    band = gram & (exact < GRAM_FLOOR)
    assert band.sum() > 30  # matrices that changed route
    err = np.abs(mean[gram] - exact[gram])
    assert np.all(err <= 8 * np.finfo(float).eps / exact[gram]) and err.max() <= 1e-11
    below = exact < MEAN_FLOOR * (1 - 1e-6)
    assert below.sum() > 10 and np.array_equal(mean[below], alone[below])  # Jacobi, as the scalar routine
    assert np.array_equal(mean[exact >= GRAM_FLOOR], alone[exact >= GRAM_FLOOR])  # above both floors: the same route


def _outputs_one_by_one(mech, designs, **kw):
    rows = [mech.run(d[None], **kw) for d in designs]
    return {key: np.concatenate([r[key] for r in rows]) for key in rows[0]}


@pytest.mark.parametrize("parts", [2, 3])
def test_one_design_shared_among_threads_gives_the_unshared_outputs_bit_for_bit(monkeypatch, parts):
    """A single design's configurations split among threads (whole subtrees of the root each,
    then read in tree order) give every output of the one-thread sweep bit for bit: on a
    candidate region (subtrees cut off at a failing pose) and a required one, with and without
    the value. ``parts`` 3 on 2 cores: more rows than threads."""
    import penalopt.engine.mechanism as engine_mechanism

    grid = {"x": [-120.0, 120.0, 20.0], "y": [-120.0, 120.0, 20.0], "phi": [-10.0, 10.0, 10.0]}
    candidate = robot("workspace_fraction", workspace={"grid": grid}, region="candidate", threshold=0.3,
                      rho_min=60.0, rho_max=230.0, characteristic_length=100.0)
    small = {"x": [-40.0, 40.0, 10.0], "y": [-40.0, 40.0, 10.0], "phi": [-10.0, 10.0, 10.0]}  # 243 poses
    required = robot("gdi", workspace={"grid": small}, rho_min=60.0, rho_max=230.0, characteristic_length=100.0)
    rng = np.random.default_rng(8)
    designs = np.column_stack([rng.uniform(150, 260, 12), rng.uniform(60, 140, 12), rng.uniform(0, 60, 12)])
    for mech in (candidate, required):
        mech.split_from = 8  # below the default (256): these workspaces are smaller than the Hunt platform's
        monkeypatch.setattr(engine_mechanism, "numba_threads", lambda: 1)
        alone = {nv: _outputs_one_by_one(mech, designs, need_value=nv) for nv in (True, False)}
        monkeypatch.setattr(engine_mechanism, "numba_threads", lambda: parts)
        rows, lengths = mech._split(parts)
        assert rows.shape[0] == parts and np.count_nonzero(lengths) >= 2  # it does split
        for nv in (True, False):
            shared = _outputs_one_by_one(mech, designs, need_value=nv)
            for key, value in alone[nv].items():
                assert np.array_equal(value, shared[key], equal_nan=True), (mech.objective.name, nv, key)
        monkeypatch.undo()
        assert 0 < np.count_nonzero(alone[True]["feasible"]) < len(designs)  # both kinds in the sample
