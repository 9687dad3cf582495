"""The 3-RPR's design drawing: `penalopt plot --kind design` writes it, and what it draws is the robot."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

pytest.importorskip("matplotlib")

from penalopt.config import load_study  # noqa: E402
from penalopt.drawing import figure  # noqa: E402
from penalopt.study import build_study, run_study  # noqa: E402

from test_plots import assert_png_drawn  # noqa: E402

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "rpr3.yaml"
COARSE = "mechanism.options.workspace={grid: {x: [-40, 40, 40], y: [-40, 40, 40], phi: [-20, 20, 20]}}"


def _study(overrides):
    return build_study(load_study(CONFIG, [COARSE, *overrides]), file=str(CONFIG))


@pytest.fixture(scope="module")
def rpr3_run(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("runs") / "rpr3"
    run_study(_study(["optimizer.max_evaluations=24"]), folder)
    return folder


def test_cli_plot_design_writes_the_figure(rpr3_run, tmp_path):
    from penalopt_cli.app import app

    res = CliRunner().invoke(app, ["plot", str(rpr3_run), "--out", str(tmp_path / "p"), "--kind", "design"])
    assert res.exit_code == 0, res.output
    (line,) = res.stdout.strip().splitlines()
    assert line.endswith("design-rpr3.png")
    assert_png_drawn(Path(line))


def test_drawn_legs_are_the_kernels_leg_lengths():
    """Each drawn leg runs from a base joint on the Rb circle at 90° + 120°·k to a platform joint at rp
    from the home pose, and is as long as the kernel's ρ_k there (Newton–Raphson on the residual)."""
    study = _study([])
    mech = study.mechanism
    designs = [np.array([200.0, 60.0, 30.0]), np.array([150.0, 110.0, -55.0])]
    fig = figure(13.0, 7.0)
    mech.draw(fig, designs, ["a", "b"])
    home = mech.home_pose()
    root = int(mech.order[0])
    for ax, design in zip(fig.axes, designs):
        legs = [np.column_stack(line.get_data()) for line in ax.get_lines() if line.get_linewidth() == 3.0]
        assert len(legs) == 3
        rho = mech.run(design[None])["v"][0, root]
        for k, seg in enumerate(legs):
            a = math.radians(90.0 + 120.0 * k)
            # exact geometry: atol 1e-9 mm covers rounding of sums of ~200 mm terms
            np.testing.assert_allclose(seg[0], design[0] * np.array([math.cos(a), math.sin(a)]), atol=1e-9)
            arm = seg[1] - home[:2]
            assert np.hypot(*arm) == pytest.approx(design[1], abs=1e-9)
            turn = math.atan2(arm[1], arm[0]) - a - math.radians(design[2] + home[2])  # at α_k + β + φ
            assert math.remainder(turn, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
            # NR converges to tol 1e-10 on the scaled residual: the lengths agree far below 1e-6 mm
            assert np.hypot(*(seg[1] - seg[0])) == pytest.approx(rho[k], abs=1e-6)


def test_geometry_gives_the_kernels_leg_lengths_at_every_pose():
    """Away from home too (x, y, φ ≠ 0, where a mirrored β would show): |A_k − B_k| = the kernel's ρ_k."""
    study = _study([])
    mech = study.mechanism
    design = np.array([180.0, 70.0, 25.0])
    rho = mech.run(design[None])["v"][0]
    for pose, want in zip(mech.u, rho):
        geom = mech.geometry(design, pose)
        # NR to 1e-10 on the scaled residual: far below 1e-6 mm
        np.testing.assert_allclose(np.linalg.norm(geom["joints"] - geom["base"], axis=1), want, atol=1e-6)


def test_tangent_legs_drawn_perpendicular_to_the_platform_radius():
    """cos β = rp/Rb makes every leg tangent to the platform circle at the centre pose (issue's κ₂ = 1 case)."""
    study = _study(["mechanism.options.workspace=[0.0, 0.0, 0.0]"])
    mech = study.mechanism
    rb, rp = 200.0, 100.0
    geom = mech.geometry(np.array([rb, rp, math.degrees(math.acos(rp / rb))]), np.zeros(3))
    for b, a in zip(geom["base"], geom["joints"]):
        radius, leg = a - geom["centre"], a - b
        # orthogonal to rounding: dot of ~100 mm and ~170 mm vectors
        assert float(radius @ leg) == pytest.approx(0.0, abs=1e-9)
