"""Mechanism plug-ins from outside the package, end to end through the command line.

Every loading route (a file beside the study, module:attribute, an installed package's
entry point) runs a study; every broken plug-in gives exit 2 and one line naming the
study file and the field, and writes nothing; a plug-in that fails for some designs
only has those designs marked infeasible, with the reason.
"""

from __future__ import annotations

import json
import shutil
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import REPO
from test_config_cli import assert_one_error, invoke, write

EXAMPLE = REPO / "examples" / "slider_crank"
PLUGIN_SOURCE = (EXAMPLE / "slider_crank.py").read_text(encoding="utf-8")


# -- an independent model of the example: the circle–circle intersection in closed form --
def press_torque(r, l, *, e=30.0, s0=100.0, stroke=50.0, force=1000.0, points=11, eps=100.0):
    """(peak crank torque N·m, inf where infeasible; smallest |det J_v| mm²) for crank r, rod l (mm).

    The crank pin A is where the circle of radius r about the pivot meets the circle of
    radius l about the slider pin B = (s, e); of the two, the one counter-clockwise
    from O→B (the example's branch). |det J_v| = r·l·|sin(φ − θ)| is twice the area of
    the triangle O, A, B; the torque is F·|ds/dθ| = F·r·|sin(φ − θ)| / |cos φ|.
    """
    s = np.linspace(s0, s0 + stroke, points)
    r, l = np.asarray(r, float)[..., None], np.asarray(l, float)[..., None]
    rho, omega = np.hypot(s, e), np.arctan2(e, s)
    cos_gap = (r**2 + rho**2 - l**2) / (2 * r * rho)  # law of cosines at O
    with np.errstate(invalid="ignore"):
        theta = omega + np.arccos(cos_gap)
    phi = np.arctan2(e - r * np.sin(theta), s - r * np.cos(theta))
    det = r * l * np.abs(np.sin(phi - theta))
    ok = (np.abs(cos_gap) <= 1).all(-1) & (det >= eps).all(-1)
    torque = force * 1e-3 * (r * np.abs(np.sin(phi - theta) / np.cos(phi))).max(-1)
    return np.where(ok, torque, np.inf), det.min(-1)


def grid_optimum(lower, upper):
    """Brute force: the best grid point over the box, then twice a finer grid around it."""
    center, half, counts = None, None, (281, 601)  # 0.25 mm steps over the whole box first
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    for level in range(3):
        r, l = np.meshgrid(np.linspace(lo[0], hi[0], counts[0]), np.linspace(lo[1], hi[1], counts[1]), indexing="ij")
        torque, det = press_torque(r, l)
        i = np.unravel_index(np.argmin(torque), torque.shape)
        center, half, counts = np.array([r[i], l[i]]), (1.0, 0.05)[min(level, 1)], (401, 401)
        lo, hi = center - half, center + half
    return float(torque[i]), center, float(det[i])


# -- the shipped example -------------------------------------------------------------------
def test_example_study_finds_the_brute_force_optimum(tmp_path, monkeypatch):
    """`penalopt run examples/slider_crank/study.yaml` as a user types it, checked against a grid."""
    monkeypatch.chdir(tmp_path)  # the study writes to results/ under the working directory
    study = yaml.safe_load((EXAMPLE / "study.yaml").read_text(encoding="utf-8"))
    result = invoke("run", EXAMPLE / "study.yaml", "--quiet")
    assert result.exit_code == 0, result.output
    summary = json.loads(next((tmp_path / "results").glob("*/*/summary.json")).read_text(encoding="utf-8"))
    best = summary["best"]
    assert best["feasible"] and summary["status"] == "completed"
    lower = [study["parameters"][n]["lower"] for n in ("r", "l")]
    upper = [study["parameters"][n]["upper"] for n in ("r", "l")]
    f_grid, x_grid, det_grid = grid_optimum(lower, upper)
    # the border matters: the brute-force optimum sits on |det J_v| = ε (within the grid's step),
    # and a good part of what the optimiser tried could not close its loop or was too close to it
    assert det_grid == pytest.approx(100.0, rel=0.02)
    assert summary["outcomes"]["nr_not_converged"] + summary["outcomes"]["det_jv_below_eps"] > 0.2 * summary["n_evaluations"]
    # the run's value is the closed form's at its design (Newton–Raphson to 1e-10 of a mm)
    f_closed, det_best = press_torque(best["design"]["r"], best["design"]["l"])
    assert best["value"] == pytest.approx(float(f_closed), rel=1e-7)
    assert det_best >= 100.0
    # and it is as good as the finest grid point near the optimum: the last grid has 0.25 µm
    # steps and |∇f| ≈ 1 N·m/mm, so the grid's own error is below 1e-3 N·m; the ES stops on
    # a stall at 1e-6 N·m but approaches a border point from inside, hence 5e-3 N·m
    assert abs(best["value"] - f_grid) <= 5e-3, (best, f_grid, x_grid)
    np.testing.assert_allclose([best["design"]["r"], best["design"]["l"]], x_grid, atol=0.05)


# -- the three loading routes --------------------------------------------------------------
def tiny_study(tmp_path: Path, mechanism: dict, name: str = "press") -> dict:
    """The example's study with a budget of a few batches, writing under tmp_path."""
    data = yaml.safe_load((EXAMPLE / "study.yaml").read_text(encoding="utf-8"))
    data["name"] = name
    data["mechanism"] = {**mechanism, "objective": "max_torque", "options": data["mechanism"]["options"]}
    data["optimizer"] = {"name": "es", "parents": 2, "offspring": 6, "max_generations": 2}
    data["output"] = str(tmp_path / "results")
    return data


def run_and_check(tmp_path: Path, study: Path) -> dict:
    out = tmp_path / "run"
    result = invoke("run", study, "--out", out, "--quiet")
    assert result.exit_code == 0, (result.output, result.exception)
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["status"] == "completed" and summary["n_evaluations"] == 12
    evals = (out / "evaluations.csv").read_text(encoding="utf-8").splitlines()
    assert len(evals) == 13
    # the value at G, recomputed in closed form, proves the plug-in's own physics ran
    record = invoke("evaluate", study)
    assert record.exit_code == 0, record.output
    value = json.loads(record.stdout)["value"]
    assert value == pytest.approx(float(press_torque(40.0, 120.0)[0]), rel=1e-7)
    return summary


@pytest.fixture(scope="module")
def plugin_dir(tmp_path_factory):
    """A folder on sys.path holding the example as module ``press_linkages``, broken variants
    in ``bad_plugins``, and an installed distribution whose entry point names it."""
    import sys

    root = tmp_path_factory.mktemp("plugins")
    (root / "press_linkages.py").write_text(PLUGIN_SOURCE, encoding="utf-8")
    (root / "bad_plugins.py").write_text(BAD_PLUGINS, encoding="utf-8")
    pkg = root / "press_pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(PLUGIN_SOURCE, encoding="utf-8")
    # what pip writes for a package declaring, in its pyproject.toml,
    #   [project.entry-points."penalopt.mechanisms"]  crank-press = "press_pkg:SliderCrank"
    info = root / "press_pkg-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: press-pkg\nVersion: 1.0\n", encoding="utf-8")
    (info / "entry_points.txt").write_text("[penalopt.mechanisms]\ncrank-press = press_pkg:SliderCrank\n"
                                           "broken-press = press_pkg:NoSuchClass\n", encoding="utf-8")
    sys.path.insert(0, str(root))
    yield root
    sys.path.remove(str(root))
    for name in ("press_linkages", "bad_plugins", "press_pkg"):
        sys.modules.pop(name, None)


def test_route_file_relative_to_the_study(tmp_path):
    (tmp_path / "mechanisms").mkdir()
    shutil.copy(EXAMPLE / "slider_crank.py", tmp_path / "mechanisms" / "press.py")
    study = write(tmp_path, tiny_study(tmp_path, {"file": "mechanisms/press.py", "name": "SliderCrank"}))
    summary = run_and_check(tmp_path, study)
    assert summary["mechanism"] in ("slider-crank", "SliderCrank")


def test_route_module_attribute(tmp_path, plugin_dir):
    study = write(tmp_path, tiny_study(tmp_path, {"name": "press_linkages:SliderCrank"}))
    run_and_check(tmp_path, study)


def test_route_entry_point_of_an_installed_package(tmp_path, plugin_dir):
    from penalopt.mechanisms import MECHANISMS

    assert MECHANISMS.available()["crank-press"] == "entry point press_pkg:SliderCrank"
    study = write(tmp_path, tiny_study(tmp_path, {"name": "crank-press"}))
    run_and_check(tmp_path, study)


# -- broken plug-ins: exit 2, one line, nothing written ------------------------------------
BAD_PLUGINS = textwrap.dedent('''
    import numpy as np
    from penalopt.mechanisms import LoopMechanism, Objective, Parameter
    from press_linkages import SliderCrank

    def a_function():
        return SliderCrank

    class Plain:
        name = "plain"

    class NoResidual(LoopMechanism):
        name = "no-residual"
        parameters = SliderCrank.parameters
        objectives = SliderCrank.objectives
        n_dependent = 2
        inputs = SliderCrank.inputs
        initial_guess = SliderCrank.initial_guess
        objective_value = SliderCrank.objective_value

    class FlatResidual(SliderCrank):
        def residual(self, p, u, v):
            return super().residual(p, u, v).ravel()

    class WideGuess(SliderCrank):
        def initial_guess(self, p):
            return np.hstack([super().initial_guess(p), np.zeros((len(p), 1))])

    class ColumnObjective(SliderCrank):
        def objective_value(self, name, p, closure):
            return super().objective_value(name, p, closure)[:, None]

    class FirstDesignOnly(SliderCrank):
        """Right for one design, wrong for a batch: the objective of p[0] alone."""
        def objective_value(self, name, p, closure):
            return super().objective_value(name, p, closure)[:1]

    class BrokenInputs(SliderCrank):
        def inputs(self):
            return np.zeros((3, 2, 2))

    class Fragile(SliderCrank):
        """Raises for long cranks, gives NaN residuals for long rods, NaN torque for middling ones."""
        def residual(self, p, u, v):
            if (p[:, 0] > 50).any():
                raise ValueError("crank too long for this model")
            h = super().residual(p, u, v)
            return np.where(p[:, 1:2] > 150, np.nan, h)
        def objective_value(self, name, p, closure):
            t = super().objective_value(name, p, closure)
            return np.where(p[:, 1] > 125, np.nan, t)
''')

BAD_CASES = {
    # mechanism spec, field, fragment of what is wrong
    "module not importable": ({"name": "no_such_linkages:SliderCrank"}, "mechanism.name", "cannot import module 'no_such_linkages'"),
    "attribute missing": ({"name": "press_linkages:FiveBar"}, "mechanism.name", "has no attribute 'FiveBar'"),
    "not a class": ({"name": "bad_plugins:a_function"}, "mechanism.name", "is a function, not a class"),
    "not a Mechanism": ({"name": "bad_plugins:Plain"}, "mechanism.name", "does not derive from penalopt.mechanisms.Mechanism"),
    "no residual": ({"name": "bad_plugins:NoResidual"}, "mechanism.name", "does not define residual()"),
    "residual of the wrong shape": ({"name": "bad_plugins:FlatResidual"}, "mechanism.name",
                                    "FlatResidual.residual returned shape (2,) for 1 design(s); expected (1, 2)"),
    "initial guess of the wrong shape": ({"name": "bad_plugins:WideGuess"}, "mechanism.name",
                                         "WideGuess.initial_guess returned shape (1, 3) for 1 design(s); expected (1, 2)"),
    "objective of the wrong shape": ({"name": "bad_plugins:ColumnObjective"}, "mechanism.name",
                                     "ColumnObjective.objective_value returned shape (1, 1)"),
    "objective right for one design only": ({"name": "bad_plugins:FirstDesignOnly"}, "mechanism.name",
                                            "FirstDesignOnly.objective_value returned shape (1,) for 2 design(s)"),
    "inputs of the wrong shape": ({"name": "bad_plugins:BrokenInputs"}, "mechanism.name", "inputs() must give (K,) or (K, k)"),
    "file does not exist": ({"file": "mechanisms/none.py", "name": "SliderCrank"}, "mechanism.file",
                            "plug-in file 'none.py' not found"),
    "file raises on import": ({"file": "mechanisms/raises.py", "name": "SliderCrank"}, "mechanism.file",
                              "raises.py failed to import: ZeroDivisionError: division by zero"),
    "class missing from the file": ({"file": "mechanisms/press.py", "name": "FiveBar"}, "mechanism.name",
                                    "press.py has no attribute 'FiveBar'"),
    "entry point that cannot load": ({"name": "broken-press"}, "mechanism.name",
                                     "entry point 'broken-press' (press_pkg:NoSuchClass) cannot be loaded"),
}


@pytest.mark.parametrize("case", list(BAD_CASES))
@pytest.mark.parametrize("command", ["run", "validate"])
def test_a_broken_plugin_is_one_line_and_writes_nothing(case, command, tmp_path, plugin_dir, monkeypatch):
    monkeypatch.chdir(tmp_path)
    mechanism, field, fragment = BAD_CASES[case]
    (tmp_path / "mechanisms").mkdir()
    shutil.copy(EXAMPLE / "slider_crank.py", tmp_path / "mechanisms" / "press.py")
    (tmp_path / "mechanisms" / "raises.py").write_text("import numpy\nSCALE = 1 / 0\n", encoding="utf-8")
    study = write(tmp_path, tiny_study(tmp_path, mechanism))
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if "__pycache__" not in p.parts)
    result = invoke(command, study)
    line = assert_one_error(result, f"{study}: {field}: ", fragment)
    after = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if "__pycache__" not in p.parts)
    assert after == before, line
    assert not (tmp_path / "results").exists()


# -- faults of a plug-in for some designs are contained per design -----------------------
def test_a_plugin_that_raises_or_gives_nan_for_some_designs_is_contained(tmp_path, plugin_dir):
    study_data = tiny_study(tmp_path, {"name": "bad_plugins:Fragile"})
    study_data["optimizer"] = {"name": "es", "parents": 4, "offspring": 24, "max_generations": 2, "sigma0": 0.3}
    study = write(tmp_path, study_data)
    out = tmp_path / "run"
    result = invoke("run", study, "--out", out, "--quiet")
    assert result.exit_code == 0, (result.output, result.exception)
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["status"] == "completed"
    import pandas as pd

    ev = pd.read_csv(out / "evaluations.csv", keep_default_na=False)
    inside = (ev.r >= 10) & (ev.r <= 80) & (ev.l >= 50) & (ev.l <= 200)
    raised = inside & (ev.r > 50)
    nan_h = inside & ~raised & (ev.l > 150)
    nan_f = inside & ~raised & ~nan_h & (ev.l > 125)
    assert raised.sum() and nan_h.sum() and nan_f.sum(), "the run did not try the designs this test is about"
    assert (ev.reason[raised] == "model_error@residual:ValueError").all()
    assert ev.reason[nan_h].str.startswith("nr_not_converged@s=100mm").all()
    # NaN torque where the loop closes well: non_finite_value; where it does not close, that reason first
    closes = np.isfinite(press_torque(ev.r[nan_f].to_numpy(), ev.l[nan_f].to_numpy())[0])
    assert (ev.reason[nan_f][closes] == "non_finite_value").all() and closes.any()
    assert not ev.feasible[raised | nan_h | nan_f].astype(str).str.lower().eq("true").any()
    # every other design inside the box is judged as the plug-in without faults judges it
    rest = inside & ~raised & ~nan_h & ~nan_f
    expected = np.isfinite(press_torque(ev.r[rest].to_numpy(), ev.l[rest].to_numpy())[0])
    np.testing.assert_array_equal(ev.feasible[rest].astype(str).str.lower().eq("true").to_numpy(), expected)
