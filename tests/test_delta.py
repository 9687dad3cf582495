"""Clavel's Delta robot on the workspace protocol: the isotropic pose, the inverse kinematics and
J against independent closed forms, the conditioning test as the serial singularity, the CLI's
pose-by-pose index, and the shipped study."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import yaml
from scipy.optimize import brentq
from typer.testing import CliRunner

from conftest import CONFIGS, REPO
from penalopt.mechanisms.base import AssemblySettings
from penalopt.mechanisms.delta import Delta
from penalopt_cli.app import app

STUDY = CONFIGS / "delta.yaml"
G = np.array([200.0, 50.0, 300.0, 550.0])  # configs/delta.yaml's reference design (R, r, La, Lb) mm
PENALOPT = [sys.executable, "-m", "penalopt_cli.app"]
runner = CliRunner()


def mechanism(objective: str = "worst_inverse_condition", **options) -> Delta:
    return Delta(objective, AssemblySettings(), options)


# -- the independent closed form: E cos θ + F sin θ + G = 0 per arm, by the tangent half angle ----
def both_roots(design, pose) -> np.ndarray:
    """(2, 3): per arm the two roots θ = 2 atan t of (G − E) t² + 2F t + (G + E) = 0, in world
    coordinates: with q = P_k − A_k = p + (r − R) u_k, |q − La (cos θ u_k − sin θ z)|² = Lb² gives
    E = −2 La q·u_k, F = 2 La q·z, G = |q|² + La² − Lb². The roots in the form without
    cancellation, t₁ = w/(G − E), t₂ = (G + E)/w with w = −F − sign(F) √(E² + F² − G²), through
    atan2 (t = ∞ is θ = π). NaN where the leg cannot close."""
    R, r, La, Lb = design
    out = np.full((2, 3), np.nan)
    for k in range(3):
        a = 2.0 * math.pi * k / 3.0
        uk = np.array([math.cos(a), math.sin(a), 0.0])
        q = np.asarray(pose, float) + (r - R) * uk
        e, f, g = -2.0 * La * (q @ uk), 2.0 * La * q[2], q @ q + La**2 - Lb**2
        disc = e * e + f * f - g * g
        if disc >= 0:
            w = -f - math.copysign(math.sqrt(disc), f)
            out[0, k] = 2.0 * math.atan2(w, g - e)
            out[1, k] = 2.0 * math.atan2(g + e, w)
    return out


def forearm_and_tangent(design, pose, theta):
    """Forearm vectors s_k (3, 3) and ∂E_k/∂θ_k (3, 3) at the arm angles theta."""
    R, r, La, _ = design
    s, t = np.empty((3, 3)), np.empty((3, 3))
    for k in range(3):
        a = 2.0 * math.pi * k / 3.0
        uk = np.array([math.cos(a), math.sin(a), 0.0])
        elbow = (R + La * math.cos(theta[k])) * uk - La * math.sin(theta[k]) * np.array([0.0, 0.0, 1.0])
        s[k] = np.asarray(pose, float) + r * uk - elbow
        t[k] = -La * math.sin(theta[k]) * uk - La * math.cos(theta[k]) * np.array([0.0, 0.0, 1.0])
    return s, t


def elbow_out(design, pose) -> np.ndarray:
    """Per arm the root with J_θ = s_k·∂E_k/∂θ_k > 0 (the elbow-out branch)."""
    roots = both_roots(design, pose)
    jtheta = np.array([np.einsum("ki,ki->k", *forearm_and_tangent(design, pose, th)) for th in roots])  # (2, 3)
    return roots[np.argmax(jtheta, axis=0), range(3)]


def fd_jacobian(design, pose, step=1e-3) -> np.ndarray:
    """∂θ/∂p of the closed-form elbow-out IK by central differences. Step 1e-3 mm: the truncation,
    ∝ step², is 6e-9 of |J| at step 1e-2 over the study's workspace, so 6e-11 here; rounding,
    ~1e-16 rad / step, is 1e-13 rad/mm against |J| ≈ 3e-3 rad/mm: about 1e-10 of |J| in all."""
    jac = np.empty((3, 3))
    for j in range(3):
        dp = np.zeros(3)
        dp[j] = step
        jac[:, j] = (elbow_out(design, np.asarray(pose) + dp) - elbow_out(design, np.asarray(pose) - dp)) / (2 * step)
    return jac


def inverse_condition(jac) -> float:
    sv = np.linalg.svd(jac, compute_uv=False)
    return sv[-1] / sv[0]


def wrapped(a):
    return np.angle(np.exp(1j * np.asarray(a)))


# -- the exact check ---------------------------------------------------------------------------
def test_isotropic_pose_has_condition_one():
    # arms horizontal (θ = 0), forearms at arccos(1/√3) from the vertical: R + La − r = 450 mm
    # radially, so z = −450/√2 and Lb = 450·√1.5; J's rows are then orthogonal and equal in length
    exact = mechanism(workspace=[0.0, 0.0, -450.0 / math.sqrt(2.0)])
    r = exact.run(np.array([[200.0, 50.0, 300.0, 450.0 * math.sqrt(1.5)]]))
    assert r["feasible"][0]
    np.testing.assert_allclose(r["v"][0, 0], 0.0, atol=1e-9)  # the elbow-out root is the horizontal arm
    # 1e-9: only Newton's stopping tolerance (1e-10 on h) and floating point separate it from 1
    assert abs(r["raw"][0, list(exact.objectives).index("worst_inverse_condition")] - 1.0) < 1e-9

    # the rounded numbers of docs/parallel.md (0.5e-3 mm on z and Lb, relative 1.6e-6 and 0.9e-6): 1/κ₂ moves
    # by the same order (1.05e-6 measured, with θ ≈ 0.94e-6 rad); 1e-5 leaves a factor 10
    rounded = mechanism(workspace=[0.0, 0.0, -318.198])
    res = rounded.evaluate(np.array([[200.0, 50.0, 300.0, 551.135]]))
    assert res.feasible[0]
    assert abs(res.value[0] - 1.0) < 1e-5
    assert res.value[0] == pytest.approx(inverse_condition(fd_jacobian([200, 50, 300, 551.135], [0, 0, -318.198])),
                                         abs=1e-8)  # FD's error, about 1e-10 of |J|, is far below


# -- the inverse kinematics and J against the closed form ---------------------------------------
DESIGNS = np.array([G, [120.0, 40.0, 420.0, 600.0], [250.0, 80.0, 300.0, 600.0], [160.0, 60.0, 380.0, 620.0]])


@pytest.fixture(scope="module")
def random_poses():
    rng = np.random.default_rng(21)
    return np.column_stack([rng.uniform(-150, 150, 40), rng.uniform(-150, 150, 40), rng.uniform(-520, -320, 40)])


def test_inverse_kinematics_follows_the_elbow_out_root(random_poses):
    # the engine follows the poses along its list tree (each from the nearest one before it, by
    # the predictor and Newton–Raphson), from the closed-form guess at the first
    mech = mechanism(workspace=random_poses.tolist(), theta_min=-180.0, theta_max=180.0)
    r = mech.run(DESIGNS)
    assert r["feasible"].all()
    for d, design in enumerate(DESIGNS):
        for i, pose in enumerate(random_poses):
            roots = both_roots(design, pose)
            assert np.all(np.isfinite(roots))
            s, t = forearm_and_tangent(design, pose, r["v"][d, i])
            jtheta = np.einsum("ki,ki->k", s, t)
            assert np.all(jtheta > 0)  # elbow-out, as the module defines it
            # 1e-8 rad: Newton stops at |h| ≤ 1e-10, h ≈ (|s| − Lb)/La, so θ is off by ~1e-10/cos∠ (cos∠ ≥ 0.35 here)
            which = np.argmin(np.abs(wrapped(roots - r["v"][d, i])), axis=0)
            np.testing.assert_allclose(wrapped(roots[which, range(3)] - r["v"][d, i]), 0.0, atol=1e-8)
            # the other root closes the leg too, on the other branch: its elbow is inside (J_θ < 0)
            other = roots[1 - which, range(3)]
            s2, t2 = forearm_and_tangent(design, pose, other)
            np.testing.assert_allclose(np.linalg.norm(s2, axis=1), design[3], rtol=1e-12)  # ~1e3 ulp of |s|²
            assert np.all(np.einsum("ki,ki->k", s2, t2) < 0)
            assert np.all(np.abs(wrapped(other - r["v"][d, i])) > 1e-3)


def test_kinematic_jacobian_is_the_derivative_of_the_closed_form(random_poses):
    # −J_v⁻¹ J_u of the mechanism's own jac_v, jac_u (what the kernel measures) = ∂θ/∂p
    c = mechanism().c
    for design in DESIGNS:
        for pose in random_poses[:12]:
            theta = elbow_out(design, pose)
            jv, ju = np.empty((3, 3)), np.empty((3, 3))
            Delta.jac_v(design, pose, theta, c, jv)
            Delta.jac_u(design, pose, theta, c, ju)
            jac = -np.linalg.solve(jv, ju)
            fd = fd_jacobian(design, pose)
            # 1e-8 of |J|: the FD error is about 1e-10 of it (θ here is the closed form's, no Newton)
            np.testing.assert_allclose(jac, fd, atol=1e-8 * np.abs(fd).max())
            # and the residual's own derivatives, by central differences on it
            h0 = np.empty(3)
            for j in range(3):
                dv = np.zeros(3)
                dv[j] = 1e-6
                hp, hm = np.empty(3), np.empty(3)
                Delta.residual(design, pose, theta + dv, c, hp)
                Delta.residual(design, pose, theta - dv, c, hm)
                np.testing.assert_allclose((hp - hm) / 2e-6, jv[:, j], atol=1e-8)  # FD: rounding 1e-10, truncation 1e-12
            Delta.residual(design, pose, theta, c, h0)
            np.testing.assert_allclose(h0, 0.0, atol=1e-13)  # the closed form closes the legs


def test_gdi_of_the_study_at_G_is_the_closed_form_mean():
    # configs/delta.yaml's workspace at G: the kernel's GDI and worst 1/κ₂ against the mean and
    # least of 1/κ₂ of the FD Jacobian of the closed form over the same 245 poses
    spec = yaml.safe_load(STUDY.read_text(encoding="utf-8"))
    options = spec["mechanism"]["options"]
    grid = options["workspace"]["grid"]
    axes = [np.arange(lo, hi + 1e-9, step) for lo, hi, step in (grid[n] for n in ("x", "y", "z"))]
    poses = np.array(np.meshgrid(*axes, indexing="ij")).reshape(3, -1).T
    ik = np.array([inverse_condition(fd_jacobian(G, pose)) for pose in poses])
    mech = Delta("gdi", AssemblySettings(eps=dict(spec["penalty"]["eps"])), options)
    assert len(mech.u) == len(poses) == 245
    r = mech.run(G[None])
    assert r["feasible"][0]
    names = list(mech.objectives)
    # 1e-6 %: the FD Jacobians' error (about 1e-10 of |J|) and Newton's tolerance are far below
    assert r["raw"][0, names.index("gdi")] == pytest.approx(100.0 * ik.mean(), abs=1e-6)
    assert r["raw"][0, names.index("worst_inverse_condition")] == pytest.approx(ik.min(), abs=1e-8)


# -- the conditioning test: J_v = −J_θ/(La Lb), the serial singularity ---------------------------
def stretched_pose(design, cos_angle: float) -> float:
    """z of the centre pose where every forearm makes cos∠(s_k, t_k) = cos_angle with its arm's
    tangent, near the full stretch (the arm and forearm almost aligned in the arm's plane)."""
    R, r, La, Lb = design
    delta = math.asin(cos_angle)  # in the arm's plane s = Lb (cos φ, sin φ), t = (−sin θ, cos θ): cos∠ = sin(φ − θ)
    theta = brentq(lambda th: La * math.cos(th) + Lb * math.cos(th + delta) - (r - R), 0.0, math.pi)
    return -(La * math.sin(theta) + Lb * math.sin(theta + delta))


def test_conditioning_test_is_the_serial_singularity():
    # near full stretch at the centre every J_θ shrinks alike, so J = J_θ⁻¹ J_x keeps the
    # condition number of J_x: the dexterity test passes and only |det J_v| = Π cos∠ catches it
    near = stretched_pose(G, 0.05)  # |det J_v| = 0.05³ = 1.25e-4 < ε = 1e-3
    away = stretched_pose(G, 0.2)   # 0.2³ = 8e-3 > ε
    mech = mechanism(workspace=[0.0, 0.0, near], theta_min=-180.0, theta_max=180.0)
    res = mech.evaluate(G[None])
    assert not res.feasible[0]
    assert res.reason[0].startswith("det_jv_below_eps@")
    assert res.conditioning[0] == pytest.approx(0.05**3, rel=1e-6)  # Newton's tolerance on θ, relative 1e-8
    assert res.raw_value[0] > 0.1  # 1/κ₂(J) alone would call it well conditioned
    ok = mechanism(workspace=[0.0, 0.0, away], theta_min=-180.0, theta_max=180.0).evaluate(G[None])
    assert ok.feasible[0] and ok.conditioning[0] == pytest.approx(0.2**3, rel=1e-6)


# -- from outside: the CLI's one-pose index ------------------------------------------------------
def test_cli_evaluate_gives_the_inverse_condition_at_one_pose():
    design = {"R": 170.0, "r": 45.0, "La": 340.0, "Lb": 590.0}
    pose = [40.0, -65.0, -430.0]
    done = subprocess.run(PENALOPT + ["evaluate", str(STUDY), *[f"--design={k}={v}" for k, v in design.items()],
                                      "--set", "mechanism.objective=worst_inverse_condition",
                                      "--set", f"mechanism.options.workspace={pose}"],
                          cwd=REPO, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    record = json.loads(done.stdout)
    assert record["feasible"] is True
    want = inverse_condition(fd_jacobian(list(design.values()), pose))
    assert record["value"] == pytest.approx(want, abs=1e-8)  # FD's error, about 1e-10 of |J|


def test_arm_travel_must_be_an_interval():
    result = runner.invoke(app, ["validate", str(STUDY), "--set", "mechanism.options.theta_min=80",
                                 "--set", "mechanism.options.theta_max=60"])
    assert result.exit_code == 2
    assert "mechanism.options.theta_max" in result.output and "greater than theta_min" in result.output
    assert len(result.output.strip().splitlines()) == 1


# -- the shipped study, short ------------------------------------------------------------------
def test_short_run_beats_G_and_evaluate_reproduces_it(tmp_path):
    out = tmp_path / "run"
    result = runner.invoke(app, ["run", str(STUDY), "--out", str(out), "-q", "--set", "optimizer.max_evaluations=300"])
    assert result.exit_code == 0, (result.output, result.exception)
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    best, g = summary["best"], summary["reference"]
    assert best["feasible"] is True
    assert g["value"] == pytest.approx(72.41694913, abs=1e-6)  # the closed-form mean at G (the test above)
    assert best["value"] > g["value"] + 5.0  # 300 evaluations already gain over 10 points of GDI
    again = runner.invoke(app, ["evaluate", str(STUDY), *[f"--design={k}={v!r}" for k, v in best["design"].items()]])
    assert again.exit_code == 0, again.output
    record = json.loads(again.stdout)
    assert record["feasible"] is True
    assert record["value"] == pytest.approx(best["value"], rel=1e-12)  # the same kernel on the same machine
    drawn = runner.invoke(app, ["plot", str(out), "--kind", "design", "--out", str(tmp_path / "fig")])
    assert drawn.exit_code == 0, drawn.output
    assert len(list((tmp_path / "fig").glob("*design*.png"))) == 1


def test_drawing_puts_the_elbows_of_the_closed_form():
    # the drawing's arms end at the elbows of the independent closed form at the home pose, and a
    # leg that cannot close there is drawn as such
    from penalopt.drawing import figure

    mech = mechanism(workspace={"grid": {"x": [-50.0, 50.0, 50.0], "y": [0.0], "z": [-450.0, -350.0, 50.0]}})
    home = mech.home_pose()
    np.testing.assert_allclose(home, [0.0, 0.0, -400.0])
    short = np.array([200.0, 50.0, 300.0, 100.0])  # Lb too short to reach 400 mm below the base
    fig = figure(13.0, 7.6)
    mech.draw(fig, [G, short], ["G", "short"])
    axes = fig.get_axes()
    assert len(axes) == 2
    theta = elbow_out(G, home)
    az = 2.0 * np.pi * np.arange(3) / 3.0
    uk = np.stack([np.cos(az), np.sin(az), np.zeros(3)], axis=1)
    elbows = (G[0] + G[2] * np.cos(theta))[:, None] * uk - (G[2] * np.sin(theta))[:, None] * np.array([0, 0, 1.0])
    arms = [ln for ln in axes[0].get_lines() if ln.get_color() == "tab:blue"]
    ends = np.array([np.array(ln.get_data_3d())[:, 1] for ln in arms])
    np.testing.assert_allclose(ends, elbows, atol=1e-9)  # the same closed form, up to rounding
    labels = [ln.get_label() for ln in axes[1].get_lines()]
    assert "leg does not close at home" in labels and not any(ln.get_color() == "tab:blue" for ln in axes[1].get_lines())
