"""The 6-UPS Gough–Stewart platform on the workspace protocol, against exact results.

The independent model below follows the conventions of docs/parallel.md with
numpy and scipy's Rotation (none of the robot's compiled code): the cubic configuration's
leg lengths and κ₂, the leg lengths at random poses, the twist Jacobian by finite differences
along small rotations about the world axes, and 1/κ₂ through the CLI at one pose.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from conftest import CONFIGS
from penalopt.mechanisms.base import AssemblySettings
from penalopt.mechanisms.gough_stewart import GoughStewart
from penalopt_cli.app import app

STUDY = CONFIGS / "gough-stewart.yaml"
A = 300.0  # the cube's edge, mm
CUBIC = np.array([A * math.sqrt(2 / 3), A * math.sqrt(2 / 3), 0.0, 0.0, A / math.sqrt(3)])  # Rb, Rp, ab, ap, H
RNG_SEED = 21


def mechanism(workspace, objective: str = "worst_inverse_condition", **options) -> GoughStewart:
    return GoughStewart(objective, AssemblySettings(), {"workspace": workspace, **options})


# -- the independent model ------------------------------------------------------------------
def joints(design, h0: float) -> tuple[np.ndarray, np.ndarray]:
    """Base joints B_i (6, 3) and platform joints p_i from the moving reference point (6, 3)."""
    rb, rp, ab, ap, _ = design
    b, p = [], []
    for k in range(3):
        b.append(np.radians(120 * k - ab / 2))  # pairs with platform 120k − 60 + ap/2
        p.append(np.radians(120 * k - 60 + ap / 2))
        b.append(np.radians(120 * k + ab / 2))  # pairs with platform 120k + 60 − ap/2
        p.append(np.radians(120 * k + 60 - ap / 2))
    b, p = np.array(b), np.array(p)
    base = np.stack([rb * np.cos(b), rb * np.sin(b), np.zeros(6)], axis=1)
    plat = np.stack([rp * np.cos(p), rp * np.sin(p), np.full(6, h0)], axis=1)
    return base, plat


def rotation(pose) -> np.ndarray:
    # extrinsic x, then y, then z about the world axes: R = R_z R_y R_x
    return Rotation.from_euler("xyz", pose[3:], degrees=True).as_matrix()


def leg_vectors(design, pose, h0: float, rot: np.ndarray | None = None) -> np.ndarray:
    base, plat = joints(design, h0)
    rot = rotation(pose) if rot is None else rot
    t = np.array([pose[0], pose[1], design[4] - h0 + pose[2]])
    return t + plat @ rot.T - base


def leg_lengths(design, pose, h0: float, rot: np.ndarray | None = None) -> np.ndarray:
    return np.linalg.norm(leg_vectors(design, pose, h0, rot), axis=1)


def twist_jacobian_fd(design, pose, h0: float, step: float = 1e-4) -> np.ndarray:
    """∂ρ/∂(t, θ) along twists by central differences: a translation of the reference point
    along a world axis, or a rotation by θ about a world axis applied to R (R ← exp(θ e_j) R),
    per mm and per radian."""
    rot = rotation(pose)
    out = np.empty((6, 6))
    for j in range(3):
        dt = np.zeros(6)
        dt[j] = step
        out[:, j] = (leg_lengths(design, pose + dt, h0) - leg_lengths(design, pose - dt, h0)) / (2 * step)
        spin = np.zeros(3)
        spin[j] = step * 1e-2  # radians; the rotation lever is ~100 mm, so this is ~1e-4 mm as well
        plus = Rotation.from_rotvec(spin).as_matrix() @ rot
        minus = Rotation.from_rotvec(-spin).as_matrix() @ rot
        out[:, 3 + j] = (leg_lengths(design, pose, h0, plus) - leg_lengths(design, pose, h0, minus)) / (2 * spin[j])
    return out


def inverse_condition(jac: np.ndarray, length: float) -> float:
    """1/κ₂ of J with its angular columns (per radian) divided by L."""
    sv = np.linalg.svd(jac * np.array([1, 1, 1, 1 / length, 1 / length, 1 / length]), compute_uv=False)
    return sv[-1] / sv[0]


def random_poses(rng, n: int) -> np.ndarray:
    return np.column_stack([rng.uniform(-40, 40, (n, 3)), rng.uniform(-20, 20, (n, 3))])


def random_design(rng) -> np.ndarray:
    return np.array([rng.uniform(150, 250), rng.uniform(80, 180), rng.uniform(10, 60), rng.uniform(10, 60),
                     rng.uniform(150, 300)])


def run(mech: GoughStewart, design) -> dict:
    return mech.run(np.atleast_2d(design))


# -- the cubic configuration ----------------------------------------------------------------
@pytest.mark.parametrize("ratio", [0.3, 0.5, 0.6, 0.8, 1.0, 1.5, 2.0])
def test_cubic_configuration_has_legs_of_length_a_and_the_known_condition(ratio):
    # Rb = Rp = a√(2/3), ab = ap = 0, H = a/√3, the reference point at the cube's centre (h0 = H/2):
    # the legs are six edges of a cube of side a, two along each cube axis. By hand: JᵀJ has the
    # translational block 2·I (σ = √2, three times), no coupling, and the rotational block with
    # σ = a/(√2 L) about the two axes across the body diagonal and √2·a/L about it (torsion 4×
    # bending in σ²), so κ₂ = max(a/L, 2, 2L/a): 2 for L in [a/2, a], 4 at L = 2a
    mech = mechanism([0.0] * 6, h0=CUBIC[4] / 2, characteristic_length=ratio * A)
    out = run(mech, CUBIC)
    assert out["feasible"][0]
    # the leg lengths need one Newton step (h is linear in v): float rounding of ~300 mm only
    np.testing.assert_allclose(out["v"][0, 0], A, rtol=0, atol=1e-9)
    kappa = 1.0 / mech.evaluate(CUBIC[None]).value[0]
    # an SVD of a 6 × 6 matrix of unit-sized entries: backward error ~1e-15, κ ≤ 4
    assert kappa == pytest.approx(max(1 / ratio, 2.0, 2 * ratio), rel=1e-9)


# -- the inverse kinematics and the Jacobians ----------------------------------------------------
def test_leg_lengths_at_random_poses_match_the_closed_form():
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(3):
        design, h0 = random_design(rng), rng.uniform(-40, 80)
        poses = np.vstack([np.zeros(6), random_poses(rng, 30)])
        out = run(mechanism(poses.tolist(), h0=h0), design)
        assert out["feasible"][0]
        want = np.array([leg_lengths(design, u, h0) for u in poses])
        # Newton stops at |h| ≤ nr_tol = 1e-10 mm; one step is exact up to rounding of ~300 mm lengths
        np.testing.assert_allclose(out["v"][0], want, rtol=0, atol=1e-8)


def test_kinematic_jacobian_is_the_twist_jacobian_by_finite_differences():
    rng = np.random.default_rng(RNG_SEED + 1)
    for _ in range(10):
        design, h0 = random_design(rng), rng.uniform(-40, 80)
        pose = random_poses(rng, 1)[0]
        c = mechanism([0.0] * 6, h0=h0).c
        jac = np.empty((6, 6))
        GoughStewart.kinematic_jacobian(design, pose, np.zeros(6), np.eye(6), np.empty((6, 6)), c, jac)
        fd = twist_jacobian_fd(design, pose, h0)
        # J is per degree of rotation (the kernel's unit of u); FD per radian. Central differences
        # with steps 1e-4 mm and 1e-6 rad: rounding ~1e-16·300 mm / step ≤ 3e-8, truncation ≤ 1e-9
        jac[:, 3:] *= 180.0 / math.pi
        np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-6)


def test_jac_u_is_the_derivative_along_the_pose_coordinates():
    # the predictor's ∂h/∂u: per mm and per degree of the Euler angles (not the twist)
    rng = np.random.default_rng(RNG_SEED + 2)
    design, h0 = random_design(rng), 25.0
    c = mechanism([0.0] * 6, h0=h0).c
    for pose in random_poses(rng, 5):
        ju = np.empty((6, 6))
        GoughStewart.jac_u(design, pose, np.zeros(6), c, ju)
        fd = np.empty((6, 6))
        for j in range(6):
            d = np.zeros(6)
            d[j] = 1e-5  # mm or degrees
            fd[:, j] = (leg_lengths(design, pose + d, h0) - leg_lengths(design, pose - d, h0)) / 2e-5
        # rounding ~1e-16·300 / 1e-5 = 3e-9, truncation ~1e-10·|ρ'''| ≪ that
        np.testing.assert_allclose(ju, fd, rtol=0, atol=1e-6)


def test_the_kernels_index_is_one_over_kappa_of_the_twist_jacobian_normalised_by_L():
    # at combined rotations the twist Jacobian and ∂ρ/∂(rx, ry, rz) differ; the index is the former
    rng = np.random.default_rng(RNG_SEED + 3)
    design, h0, length = random_design(rng), 30.0, 120.0
    tilted = np.array([10.0, -20.0, 15.0, 25.0, -35.0, 30.0])
    for pose in [tilted, *random_poses(rng, 4)]:
        got = mechanism(pose.tolist(), h0=h0, characteristic_length=length).evaluate(design[None]).value[0]
        want = inverse_condition(twist_jacobian_fd(design, pose, h0), length)
        # FD entries good to ~1e-8 of entries ~1–200; 1/κ moves by about that relative amount
        assert got == pytest.approx(want, rel=1e-6)
    # for contrast, ∂ρ/∂(x, y, z, rx, ry, rz) per mm and radian at the tilted pose gives another
    # 1/κ (0.3 % off here), far outside the comparison's 1e-6: the test tells the two apart
    euler = np.empty((6, 6))
    for j in range(6):
        d = np.zeros(6)
        d[j] = 1e-5
        per = 1.0 if j < 3 else math.pi / 180.0
        euler[:, j] = (leg_lengths(design, tilted + d, h0) - leg_lengths(design, tilted - d, h0)) / (2e-5 * per)
    twist = inverse_condition(twist_jacobian_fd(design, tilted, h0), length)
    assert abs(inverse_condition(euler, length) - twist) > 1e-3 * twist


# -- the stroke and joint checks ------------------------------------------------------------
def joint_angles(design, pose, h0: float) -> tuple[np.ndarray, np.ndarray]:
    """Each leg's angle (deg) from its zero-pose direction: at the base (world frame) and at the
    platform (platform frame, Rᵀ s)."""
    s = leg_vectors(design, pose, h0)
    s /= np.linalg.norm(s, axis=1, keepdims=True)
    s0 = leg_vectors(design, np.zeros(6), h0)
    s0 /= np.linalg.norm(s0, axis=1, keepdims=True)
    local = s @ rotation(pose)  # rows Rᵀ s_i
    angle = lambda a, b: np.degrees(np.arccos(np.clip(np.sum(a * b, axis=1), -1, 1)))  # noqa: E731
    return angle(s, s0), angle(local, s0)


def test_check_margins_are_the_stroke_and_joint_cone_margins():
    rng = np.random.default_rng(RNG_SEED + 4)
    limits = dict(rho_min=180.0, rho_max=320.0, base_joint_max=25.0, platform_joint_max=30.0)
    design, h0 = random_design(rng), 20.0
    c = mechanism([0.0] * 6, h0=h0, **limits).c
    for pose in random_poses(rng, 8):
        rho = leg_lengths(design, pose, h0)
        base, plat = joint_angles(design, pose, h0)
        out = np.empty(4)
        GoughStewart.checks(design, pose, rho, np.eye(6), np.empty((6, 6)), c, out)
        want = [rho.min() - 180.0, 320.0 - rho.max(), 25.0 - base.max(), 30.0 - plat.max()]
        # arccos near a few degrees loses ~1e-8 deg; lengths are exact to rounding
        np.testing.assert_allclose(out, want, rtol=0, atol=1e-6)


@pytest.mark.parametrize("limit, reason", [({"rho_max": 1.0}, "leg_too_long"), ({"rho_min": 1e4}, "leg_too_short"),
                                           ({"base_joint_max": 1.0}, "base_joint_angle"),
                                           ({"platform_joint_max": 1.0}, "platform_joint_angle")])
def test_a_limit_that_every_design_breaks_is_the_reason_given(limit, reason):
    # a one-degree cone is left at the second pose (rx = 10°); a leg of 1 mm or 10 m at the first
    mech = mechanism([[0.0] * 6, [0.0, 0.0, 0.0, 10.0, 0.0, 0.0]], objective="gdi", **limit)
    res = mech.evaluate(np.array([[200.0, 100.0, 20.0, 20.0, 200.0]]))
    assert not res.feasible[0]
    assert res.reason[0].split("@")[0] == reason
    assert res.margin[0] < 0


def test_the_limits_are_off_by_default():
    mech = mechanism(random_poses(np.random.default_rng(RNG_SEED + 5), 20).tolist(), objective="gdi")
    assert mech.evaluate(np.array([[200.0, 100.0, 20.0, 20.0, 200.0]])).feasible[0]


def test_a_stroke_that_is_empty_is_refused_naming_the_field():
    result = CliRunner().invoke(app, ["validate", str(STUDY), "--set", "mechanism.options.rho_min=400"])
    assert result.exit_code == 2
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "mechanism.options.rho_max" in lines[0] and "rho_min (400.0)" in lines[0]


# -- the shipped study, the CLI and the drawing ------------------------------------------------------
def evaluate_cli(*args: str) -> dict:
    result = CliRunner().invoke(app, ["evaluate", str(STUDY), *args])
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_evaluate_at_one_pose_gives_one_over_kappa_there():
    design = np.array([180.0, 110.0, 25.0, 35.0, 220.0])
    pose = np.array([12.0, -8.0, 10.0, 6.0, -7.0, 9.0])
    record = evaluate_cli(*[f"--design={n}={x}" for n, x in zip(("Rb", "Rp", "ab", "ap", "H"), design)],
                          "--set", "mechanism.objective=worst_inverse_condition",
                          "--set", f"mechanism.options.workspace=[{', '.join(map(str, pose))}]")
    assert record["feasible"] is True
    h0 = yaml.safe_load(STUDY.read_text())["mechanism"]["options"]["h0"]
    length = yaml.safe_load(STUDY.read_text())["mechanism"]["options"]["characteristic_length"]
    # FD twist Jacobian good to ~1e-8 relative (see above)
    assert record["value"] == pytest.approx(inverse_condition(twist_jacobian_fd(design, pose, h0), length), rel=1e-6)


def test_the_drawing_puts_the_legs_between_the_joints_at_home():
    pytest.importorskip("matplotlib")
    from penalopt.drawing import figure

    h0 = 15.0
    mech = mechanism([[0.0] * 6, [20.0, 0.0, -10.0, 0.0, 0.0, 5.0]], objective="gdi", h0=h0)
    designs = [CUBIC, np.array([180.0, 110.0, 25.0, 35.0, 220.0])]
    fig = figure(13.0, 7.6)
    mech.draw(fig, designs, ["G", "X"])
    assert len(fig.axes) == 2
    for ax, design in zip(fig.axes, designs):
        base, plat = joints(design, h0)
        top = plat + np.array([0.0, 0.0, design[4] - h0])  # A_i at the zero pose
        legs = [np.array(line.get_data_3d()).T for line in ax.lines if line.get_gid() == "leg"]
        assert len(legs) == 6
        # drawn from the compiled geometry: equal to the independent joints up to rounding
        for i, leg in enumerate(legs):
            np.testing.assert_allclose(leg, np.array([base[i], top[i]]), atol=1e-9)


def test_plot_design_draws_g_and_the_best_of_a_run(tmp_path):
    pytest.importorskip("matplotlib")
    from matplotlib.image import imread

    from penalopt import plots
    from penalopt.config import load_study
    from penalopt.study import build_study, run_study

    # one pose and a few evaluations: the drawing, not the optimum, is under test
    spec = load_study(STUDY, ["optimizer.max_evaluations=16", "mechanism.options.workspace=[0, 0, 0, 0, 0, 0]"])
    run_study(build_study(spec, file=str(STUDY)), tmp_path / "run")
    png = plots.plot_design(tmp_path / "run", tmp_path / "design.png")
    img = imread(png)
    assert img.ndim == 3 and img.shape[0] > 100 and float(np.var(img[..., :3])) > 0.0


def independent_gdi(design, options: dict) -> tuple[float, bool]:
    """(GDI in %, least 1/κ₂) over the study's grid from the FD twist Jacobian, and whether
    every pose keeps the study's stroke and joint cones."""
    grid = options["workspace"]["grid"]
    axes = [np.arange(lo, hi + step / 2, step) for lo, hi, step in (grid[n] for n in ("x", "y", "z", "rx", "ry", "rz"))]
    poses = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 6)
    h0, length = options["h0"], options["characteristic_length"]
    inv, inside = [], True
    for pose in poses:
        inv.append(inverse_condition(twist_jacobian_fd(design, pose, h0), length))
        rho = leg_lengths(design, pose, h0)
        base, plat = joint_angles(design, pose, h0)
        inside &= bool(rho.min() >= options["rho_min"] and rho.max() <= options["rho_max"]
                       and base.max() <= options["base_joint_max"] and plat.max() <= options["platform_joint_max"])
    return 100 * float(np.mean(inv)), inside


# the optimum of `penalopt run configs/gough-stewart.yaml` (seed 1), as docs/parallel.md gives it
OPTIMUM = {"Rb": 199.518, "Rp": 110.805, "ab": 10.021, "ap": 10.005, "H": 164.015}
OPTIMUM_GDI = 54.360  # %


def test_the_study_improves_on_g_as_documented():
    study = yaml.safe_load(STUDY.read_text())
    options = study["mechanism"]["options"]
    g = np.array([study["penalty"]["G"][n] for n in OPTIMUM])
    at_g = evaluate_cli()
    want, inside = independent_gdi(g, options)
    assert at_g["feasible"] is True and inside
    # FD twist Jacobians: 1/κ good to ~1e-8 relative at each of the 729 poses
    assert at_g["value"] == pytest.approx(want, rel=1e-6)
    best = evaluate_cli(*[f"--design={n}={x}" for n, x in OPTIMUM.items()])
    assert best["feasible"] is True
    # the documented figure has three decimals; the design is rounded to 1e-3 mm / deg
    assert best["value"] == pytest.approx(OPTIMUM_GDI, abs=2e-3)
    assert best["value"] > at_g["value"] + 10.0
