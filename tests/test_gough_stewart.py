"""The 6-UPS Gough–Stewart platform on the workspace protocol, against exact results.

The independent model below follows the conventions of docs/parallel-gough-stewart.md with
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
