"""Planar linkages from a description: assembly against closed forms, branches, refusals, objectives."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from penalopt.config import load_study, validate_study
from penalopt.errors import ConfigError
from penalopt.mechanisms import MECHANISMS, AssemblySettings, check_mechanism
from penalopt.mechanisms.planar import PlanarLinkage, path_error_free, stride
from penalopt.study import build_study, evaluate_design, run_study
from penalopt_cli.app import app

from conftest import CONFIGS


def fourbar_options(side="left", points=73, start=0.0, stop=360.0, **extra):
    """The four-bar of configs/fourbar-path.yaml with the side of B as given."""
    return {
        "length_unit": "-",
        "linkage": {
            "joints": {
                "O2": {"ground": ["x0", "y0"]},
                "O4": {"ground": {"from": "O2", "length": "r1", "angle_deg": "theta0"}},
                "A": {"crank": {"pivot": "O2", "length": "r2", "phase_deg": "theta0"}},
                "B": {"side": side, "of": ["A", "O4"]},
                "P": {"link": ["A", "B"], "along": "rcx", "left": "rcy"},
            },
            "links": {"coupler": ["A", "B", "r3"], "rocker": ["O4", "B", "r4"]},
            "driver": {"joint": "A", "angles_deg": {"start": start, "stop": stop, "points": points}},
        },
        "follow": "P",
        **extra,
    }


def make(objective="transmission", options=None, kernel="compiled", **kw):
    opts = copy.deepcopy(options or fourbar_options(**kw))
    opts["kernel"] = kernel
    return PlanarLinkage(objective, AssemblySettings(), opts)


def design(mech, **values):
    return np.array([[values[n] for n in mech.parameter_names]])


CRANK_ROCKER = dict(x0=1.0, y0=-2.0, r1=4.0, theta0=20.0, r2=1.0, rcx=1.5, rcy=0.8, r3=3.5, r4=3.0)


def closed_form_fourbar(d, theta_deg, sign):
    """B and P by circle intersection (the textbook construction), independent of the package."""
    t0 = math.radians(d["theta0"])
    o2 = np.array([d["x0"], d["y0"]])
    o4 = o2 + d["r1"] * np.array([math.cos(t0), math.sin(t0)])
    out_b, out_p = [], []
    for th in np.radians(theta_deg) + t0:
        a = o2 + d["r2"] * np.array([math.cos(th), math.sin(th)])
        w = o4 - a
        dist = math.hypot(*w)
        e = w / dist
        n = np.array([-e[1], e[0]])
        x = (dist**2 + d["r3"] ** 2 - d["r4"] ** 2) / (2 * dist)
        b = a + x * e + sign * math.sqrt(d["r3"] ** 2 - x * x) * n
        ec = (b - a) / d["r3"]
        out_b.append(b)
        out_p.append(a + d["rcx"] * ec + d["rcy"] * np.array([-ec[1], ec[0]]))
    return np.array(out_b), np.array(out_p)


# -- assembly ---------------------------------------------------------------------------------
@pytest.mark.parametrize("kernel", ["compiled", "numpy"])
@pytest.mark.parametrize("side,sign", [("left", 1.0), ("right", -1.0)])
def test_fourbar_assembly_matches_the_closed_form_over_a_full_turn(kernel, side, sign):
    mech = make(side=side, kernel=kernel)
    p = design(mech, **CRANK_ROCKER)
    closure = mech.solve(p)
    assert closure.converged.all()
    tr = mech.trajectories(p, closure)
    b, pt = closed_form_fourbar(CRANK_ROCKER, mech.u[:, 0], sign)
    # Newton stops at |h|/scale ≤ 1e-10 (scale ≈ 3): positions agree to ~1e-9 of the lengths
    np.testing.assert_allclose(tr["B"][0], b, atol=1e-8)
    np.testing.assert_allclose(tr["P"][0], pt, atol=1e-8)


def test_the_branch_of_g_is_kept_where_a_naive_solver_flips():
    """Near a fold (s + l close to p + q) Newton warm-started from the previous angle's
    solution, without the predictor, jumps to the other branch; the continuation of the
    protocol (predictor eq. 8) stays on the branch it started on over the whole turn."""
    d = dict(CRANK_ROCKER, r2=1.747, r3=1.889, r4=4.135)  # Grashof by a margin of 0.1: a narrow fold
    mech = make(points=25, side="left")
    p = design(mech, **d)
    assert mech.evaluate(p).feasible[0]
    closure = mech.solve(p)
    b_left, _ = closed_form_fourbar(d, mech.u[:, 0], 1.0)
    np.testing.assert_allclose(mech.trajectories(p, closure)["B"][0], b_left, atol=1e-8)

    from penalopt.assembly import newton_raphson

    v = mech.initial_guess(p)
    wrong = 0
    for i in range(mech.u.shape[0]):
        u = mech.u[i:i + 1]
        res = newton_raphson(lambda vv: (mech.residual(p, u, vv), mech.jacobian_v(p, u, vv)), v, iter_max=50)
        wrong += (not res.converged[0]) or not np.allclose(res.v[0], b_left[i], atol=1e-6)
        v = res.v
    assert wrong > 0  # the naive solver does lose the branch here: otherwise this test would prove nothing


def test_jansen_foot_path_matches_an_independent_circle_intersection():
    study = build_study(load_study(CONFIGS / "jansen.yaml"), file=str(CONFIGS / "jansen.yaml"))
    mech = study.mechanism
    g = study.objective.reference[None]
    closure = mech.solve(g)
    assert closure.converged.all()
    foot = mech.trajectories(g, closure)["G"][0]
    a, b, c, d, e, f, gg, h, i, j, k, l, m = 38, 41.5, 39.3, 40.1, 55.8, 39.4, 36.7, 65.7, 49, 50, 61.9, 7.8, 15

    def meet(p1, r1, p2, r2, pick):
        """Both intersections of two circles; ``pick`` chooses one by a geometric property."""
        w = p2 - p1
        dist = math.hypot(*w)
        x = (dist**2 + r1**2 - r2**2) / (2 * dist)
        hh = math.sqrt(r1**2 - x**2)
        base = p1 + x * w / dist
        nrm = np.array([-w[1], w[0]]) / dist
        return pick(base + hh * nrm, base - hh * nrm)

    higher = lambda s, t: s if s[1] > t[1] else t  # noqa: E731
    lower = lambda s, t: s if s[1] < t[1] else t  # noqa: E731
    lefter = lambda s, t: s if s[0] < t[0] else t  # noqa: E731
    ref = []
    for th in np.radians(mech.u[:, 0]):
        pa = np.array([m * math.cos(th), m * math.sin(th)])
        pb = np.array([-a, -l])
        pc = meet(pa, j, pb, b, higher)  # the upper joint
        pd = meet(pa, k, pb, c, lower)  # the lower joint
        pe = meet(pb, d, pc, e, lefter)  # the far corner of the upper triangle
        pf = meet(pe, f, pd, gg, lefter)  # the knee, outside
        ref.append(meet(pf, h, pd, i, lower))  # the foot
    np.testing.assert_allclose(foot, np.array(ref), atol=1e-7)  # Newton's tolerance on lengths of ~50
    # the published walking motion: a flat stretch of ground contact about 90 below the crank axle
    assert -93 < foot[:, 1].min() < -90


@pytest.mark.parametrize("cfg", ["fourbar-path.yaml", "fourbar-pyslvs.yaml", "fourbar-timed.yaml", "jansen.yaml",
                                 "strider.yaml"])
def test_engine_and_numpy_paths_agree_on_random_designs(cfg):
    """kernel: compiled (the engine, planar_kernel's functions) against kernel: numpy (the protocol's
    own continuation, planar_kinematics): the same verdicts, reasons and Newton updates on every
    design, and the same values, conditioning and coordinates."""
    out = {}
    for kernel in ("compiled", "numpy"):
        study = build_study(load_study(CONFIGS / cfg, [f"mechanism.options.kernel={kernel}"]), file=str(CONFIGS / cfg))
        rng = np.random.default_rng(3)
        x = study.objective.reference * (1 + rng.normal(0, 0.3, (40, len(study.names))))
        x = np.vstack([study.objective.reference, x])
        out[kernel] = study.mechanism.evaluate(x), study.mechanism.solve(x[:1])
    (a, ca), (b, cb) = out["compiled"], out["numpy"]
    assert a.feasible.any() and not a.feasible.all()  # both kinds of design are compared
    np.testing.assert_array_equal(a.feasible, b.feasible)
    np.testing.assert_array_equal(a.reason, b.reason)
    np.testing.assert_array_equal(a.nr_iterations, b.nr_iterations)
    # both stop Newton at |h|/scale ≤ 1e-10 after the same steps, which differ in rounding only
    # (h/scale per row against h, the determinant by our LU against numpy's): 1e-15 of the
    # lengths, amplified by J_v⁻¹ near the border; 1e-9 leaves room for that
    np.testing.assert_allclose(a.raw_value, b.raw_value, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(a.conditioning, b.conditioning, rtol=1e-9, atol=1e-12)
    assert ca.converged.all() and cb.converged.all()  # G: the whole motion
    np.testing.assert_allclose(ca.v, cb.v, atol=1e-9)
    np.testing.assert_allclose(ca.jv, cb.jv, atol=1e-9)


def test_a_study_compiles_its_linkage_once(monkeypatch):
    """The study file's check and the mechanism built from it share one compilation of the description."""
    from penalopt.mechanisms import planar

    planar._STRUCTURES.clear()
    calls = []
    real = planar.compile_linkage
    monkeypatch.setattr(planar, "compile_linkage", lambda cfg: calls.append(1) or real(cfg))
    study = build_study(load_study(CONFIGS / "fourbar-path.yaml"), file=str(CONFIGS / "fourbar-path.yaml"))
    assert study.mechanism.evaluate(study.objective.reference[None]).feasible[0]
    assert len(calls) == 1
    assert study.mechanism.config.structure is study.mechanism.structure


def test_kinematics_read_the_coordinates_they_are_given():
    """Pure functions of (structure, p, u, v), no cache by identity: coordinates changed in place
    give the positions (the coupler point too, which is not a view of v) of the new values."""
    from penalopt.mechanisms import planar_kinematics as kin

    mech = make(kernel="numpy")
    p = design(mech, **CRANK_ROCKER)
    v = mech.initial_guess(p)
    u = mech.u[:1, 0]
    before = kin.positions(mech.structure, p, u, v)[0]["P"].copy()
    kin.jacobian_v(mech.structure, p, u, v)
    v += 0.1  # the same array, other values
    after = kin.positions(mech.structure, p, u, v)[0]["P"]
    np.testing.assert_array_equal(after, kin.positions(mech.structure, p, u, v.copy())[0]["P"])
    assert np.abs(after - before).max() > 1e-3  # a real change: B moved, and P with it
    np.testing.assert_array_equal(mech.jacobian_v(p, mech.u[:1], v), mech.jacobian_v(p, mech.u[:1], v.copy()))


def test_jacobians_match_finite_differences_with_points_and_sliders():
    mech = make(options=slider_crank_options(), objective="transmission")
    strider = build_study(load_study(CONFIGS / "strider.yaml"), file=str(CONFIGS / "strider.yaml")).mechanism
    for m, p in ((mech, design(mech, r=1.0, px=0.5)), (strider, strider_g())):
        v = m.initial_guess(p) + 0.01
        u = m.u[:1] + 3.0
        step = 1e-6
        fd_v = np.stack([(m.residual(p, u, v + step * e) - m.residual(p, u, v - step * e)) / (2 * step)
                         for e in np.eye(v.shape[1])], axis=-1)
        fd_u = (m.residual(p, u + step, v) - m.residual(p, u - step, v)) / (2 * step)
        np.testing.assert_allclose(m.jacobian_v(p, u, v), fd_v, atol=1e-7)  # central differences: error O(step²)
        np.testing.assert_allclose(m.jacobian_u(p, u, v)[..., 0], fd_u, atol=1e-7)


def strider_g():
    study = build_study(load_study(CONFIGS / "strider.yaml"), file=str(CONFIGS / "strider.yaml"))
    return study.objective.reference[None]


def slider_crank_options():
    return {
        "length_unit": "mm",
        "linkage": {
            "joints": {
                "O": {"ground": [0, 0]},
                "A": {"crank": {"pivot": "O", "length": "r"}},
                "S": {"slider": {"through": "O", "angle_deg": 0}, "side": "ahead"},
                "P": {"link": ["A", "S"], "along": "px", "left": 0.0},
            },
            "links": {"rod": ["A", "S", 3.0]},
            "driver": {"joint": "A", "angles_deg": {"start": 0, "stop": 360, "points": 37}},
        },
        "follow": "S",
    }


def test_slider_crank_matches_the_closed_form():
    mech = make(options=slider_crank_options())
    r = 1.0
    p = design(mech, r=r, px=0.5)
    closure = mech.solve(p)
    assert closure.converged.all()
    th = np.radians(mech.u[:, 0])
    x = r * np.cos(th) + np.sqrt(9.0 - (r * np.sin(th)) ** 2)  # the slider-crank's textbook position
    np.testing.assert_allclose(mech.trajectories(p, closure)["S"][0, :, 0], x, atol=1e-9)


# -- objectives against hand computations -----------------------------------------------------
def test_path_error_free_by_hand():
    # a square path (closed polyline) and three targets: distances 0.5 (to an edge), 0 (on an edge)
    # and √(0.5² + 0.5²) (beyond a corner) → 0.25 + 0 + 0.5
    square = np.array([[[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]]], dtype=float)
    targets = np.array([[0.5, -0.5], [1.0, 0.3], [1.5, 1.5]])
    assert path_error_free(square, targets)[0] == pytest.approx(0.75, abs=1e-15)


def test_stride_by_hand():
    # y over the motion: 0 0.05 0.5 1 0.08 ; the lowest tenth (y ≤ 0.1) holds x = 0, 2, 9
    path = np.array([[[0, 0], [2, 0.05], [5, 0.5], [7, 1.0], [9, 0.08]]], dtype=float)
    assert stride(path, 0.1)[0] == pytest.approx(9.0)
    assert stride(path, 1.0)[0] == pytest.approx(9.0)
    assert stride(path, 0.07)[0] == pytest.approx(2.0)


def test_timed_and_free_path_errors_on_a_four_bar_by_hand():
    angles = [30.0, 45.0, 60.0]
    _, p_ref = closed_form_fourbar(CRANK_ROCKER, np.array(angles), 1.0)
    offsets = np.array([[0.1, 0.0], [0.0, -0.2], [0.05, 0.05]])
    targets = p_ref + offsets
    opts = fourbar_options(start=0, stop=90, points=7,
                           targets=[[a, *t] for a, t in zip(angles, targets.tolist())])
    mech = make("path_error_timed", options=opts)
    p = design(mech, **CRANK_ROCKER)
    assert list(mech.u[:, 0]) == [0, 15, 30, 45, 60, 75, 90]  # the target angles are on the grid already
    res = mech.evaluate(p)
    assert res.feasible[0]
    assert res.value[0] == pytest.approx(np.sum(offsets**2), rel=1e-9)  # 0.01 + 0.04 + 0.005
    # free timing: targets on the path's vertices are at distance 0 from it
    opts_free = fourbar_options(targets=p_ref.tolist(), start=0, stop=90, points=7)
    free = make("path_error", options=opts_free)
    assert free.evaluate(p).value[0] == pytest.approx(0.0, abs=1e-16)


def test_function_error_and_transmission_by_hand():
    angles = np.array([0.0, 90.0, 180.0])
    b, _ = closed_form_fourbar(CRANK_ROCKER, angles, 1.0)
    t0 = math.radians(CRANK_ROCKER["theta0"])
    o2 = np.array([CRANK_ROCKER["x0"], CRANK_ROCKER["y0"]])
    o4 = o2 + CRANK_ROCKER["r1"] * np.array([math.cos(t0), math.sin(t0)])
    psi = np.degrees(np.arctan2(b[:, 1] - o4[1], b[:, 0] - o4[0]))
    want = psi + np.array([1.0, -2.0, 0.5])
    opts = fourbar_options(start=0, stop=180, points=13, output=["O4", "B"],
                           targets=[[a, w] for a, w in zip(angles, want)])
    mech = make("function_error", options=opts)
    p = design(mech, **CRANK_ROCKER)
    assert mech.evaluate(p).value[0] == pytest.approx(1 + 4 + 0.25, rel=1e-7)
    # transmission: μ at B from the law of cosines with the diagonal A–O4
    trans = make("transmission", start=0, stop=180, points=13)
    th = np.radians(trans.u[:, 0]) + t0
    a = o2 + CRANK_ROCKER["r2"] * np.stack([np.cos(th), np.sin(th)], axis=1)
    diag2 = np.sum((a - o4) ** 2, axis=1)
    r3, r4 = CRANK_ROCKER["r3"], CRANK_ROCKER["r4"]
    mu = np.degrees(np.arccos((r3**2 + r4**2 - diag2) / (2 * r3 * r4)))
    assert trans.evaluate(p).value[0] == pytest.approx(np.max(np.abs(90 - mu)), rel=1e-9)


def test_design_constraints_and_transmission_floor():
    mech = make("transmission", grashof=["O2", "A", "B", "O4"], max_length_ratio=5.0, min_transmission_deg=30.0)
    p = design(mech, **CRANK_ROCKER)
    ok = mech.evaluate(p)
    assert ok.feasible[0], ok.reason[0]
    # not Grashof: s + l > p + q (1 + 4.6 > 3.5 + 2)
    bad = mech.evaluate(design(mech, **dict(CRANK_ROCKER, r1=4.6, r4=2.0)))
    assert bad.reason[0] == "design_constraint@grashof"
    # Grashof but the coupler shortest: a double rocker, the crank cannot turn fully
    assert mech.evaluate(design(mech, **dict(CRANK_ROCKER, r2=2.0, r3=1.2, r4=3.5)))\
        .reason[0] == "design_constraint@crank_shortest"
    assert mech.evaluate(design(mech, **dict(CRANK_ROCKER, r2=0.6)))\
        .reason[0] == "design_constraint@length_ratio"  # links and cranks: 3.5 / 0.6 > 5
    tight = make("transmission", min_transmission_deg=60.0)
    res = tight.evaluate(design(tight, **CRANK_ROCKER))
    assert res.reason[0].startswith("transmission_below_min@theta=")


def test_a_crank_that_cannot_turn_is_infeasible_at_the_angle_where_the_loop_opens():
    mech = make()
    res = mech.evaluate(design(mech, **dict(CRANK_ROCKER, r2=3.2)))  # not Grashof (3 + 4 > 3.2 + 3.5): the loop opens
    assert not res.feasible[0]
    code, _, where = res.reason[0].partition("@")
    assert code in ("nr_not_converged", "det_jv_below_eps") and where.startswith("theta=")


# -- the extension: parameters named by the options --------------------------------------------
def test_parameters_come_from_the_description_and_shipped_mechanisms_keep_theirs():
    assert make().parameter_names == ["x0", "y0", "r1", "theta0", "r2", "rcx", "rcy", "r3", "r4"]
    assert make().units["theta0"] == "deg" and make().units["r1"] == "-"
    assert check_mechanism(PlanarLinkage) == []
    ejector = MECHANISMS["ejector"]
    assert [p.name for p in ejector.parameters_for(ejector.validate_options({}))] == ["x", "z", "l"]


# -- refusals ------------------------------------------------------------------------------
def _edit(path, *keys, value=None, delete=False):
    def run(data):
        node = data
        for k in keys[:-1]:
            node = node[k]
        if delete:
            del node[keys[-1]]
        else:
            node[keys[-1]] = value
        return data
    return run


L = ("mechanism", "options", "linkage")
BAD = [
    ("unknown-joint-in-link", _edit(None, *L, "links", "rocker", value=["O5", "B", "r4"]),
     ["mechanism.options.linkage.links.rocker", "no joint named 'O5'"]),
    ("under-constrained", _edit(None, *L, "links", "rocker", delete=True),
     ["mechanism.options.linkage.joints.B", "under-constrained"]),
    ("over-constrained", _edit(None, *L, "links", "frame", value=["O2", "O4", "r1"]),
     ["mechanism.options.linkage.links.frame", "over-constrained"]),
    ("unknown-parameter", _edit(None, *L, "links", "rocker", value=["O4", "B", "r5"]),
     ["parameters.r4", "unknown parameter 'r4'", "planar has:", "r5"]),
    ("length-and-angle", _edit(None, *L, "joints", "O4", value={"ground": {"from": "O2", "length": "r1", "angle_deg": "r1"}}),
     ["mechanism.options.linkage.joints.O4.ground.angle_deg", "both as a length and as an angle"]),
    ("not-linear", _edit(None, *L, "links", "rocker", value=["O4", "B", "r4 * r4"]),
     ["mechanism.options.linkage.links.rocker", "linear expression"]),
    ("driver-not-a-crank", _edit(None, *L, "driver", "joint", value="B"),
     ["mechanism.options.linkage.driver.joint", "is a revolute"]),
    ("two-kinds", _edit(None, *L, "joints", "A", value={"ground": [0, 0], "crank": {"pivot": "O2", "length": "r2"}}),
     ["mechanism.options.linkage.joints.A", "ground and crank"]),
    ("unknown-key", _edit(None, *L, "joints", "B", value={"sid": "left"}),
     ["mechanism.options.linkage.joints.B.sid", "unknown option"]),
    ("side-of-wrong-joints", _edit(None, *L, "joints", "B", value={"side": "left", "of": ["A", "O2"]}),
     ["mechanism.options.linkage.joints.B.of", "name those two"]),
    ("follow-unknown", _edit(None, "mechanism", "options", "follow", value="Q"),
     ["mechanism.options.follow", "no joint named 'Q'"]),
    ("targets-missing-file", _edit(None, "mechanism", "options", "targets", value="targets/nothing.csv"),
     ["mechanism.options.targets", "file not found"]),
    ("targets-bad-columns", _edit(None, "mechanism", "options", "targets", value="bad.csv"),
     ["mechanism.options.targets", "columns must be x, y"]),
    ("timed-needs-input", _edit(None, "mechanism", "objective", value="path_error_timed"),
     ["mechanism.options.targets", "needs columns input, x, y"]),
]


@pytest.mark.parametrize("name,edit,fragments", BAD, ids=[b[0] for b in BAD])
def test_bad_descriptions_are_refused_with_one_line_and_exit_2(tmp_path, name, edit, fragments):
    data = yaml.safe_load((CONFIGS / "fourbar-path.yaml").read_text())
    (tmp_path / "targets").mkdir()
    (tmp_path / "targets" / "curve18.csv").write_text((CONFIGS / "targets" / "curve18.csv").read_text())
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump(edit(data), sort_keys=False))
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["run", str(study), "--out", str(out), "-q"])
    assert result.exit_code == 2, (result.output, result.exception)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"penalopt: error: {study}: "), lines
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    assert not out.exists()


# -- the shipped studies ---------------------------------------------------------------------
@pytest.mark.parametrize("config", ["fourbar-path.yaml", "fourbar-pyslvs.yaml", "fourbar-timed.yaml", "jansen.yaml",
                                    "strider.yaml"])
def test_shipped_linkage_studies_validate_and_g_assembles(config):
    study = build_study(load_study(CONFIGS / config), file=str(CONFIGS / config))
    assert math.isfinite(study.objective.reference_value())


def test_targets_are_read_relative_to_the_study_file_and_stored_inline(tmp_path):
    spec = load_study(CONFIGS / "fourbar-path.yaml", ["mechanism.options.targets=targets/line6.csv"])
    study = build_study(spec, file=str(CONFIGS / "fourbar-path.yaml"))
    assert study.mechanism.resolved_options()["targets"] == [[x, 20.0] for x in (0.0, 5.0, 10.0, 15.0, 20.0, 25.0)]


def test_the_shipped_four_bar_study_runs_and_its_best_design_reproduces():
    """A short run (600 evaluations) must improve on G and its reported design evaluate to the same value."""
    study = build_study(load_study(CONFIGS / "fourbar-path.yaml", ["optimizer.max_evaluations=600"]),
                        file=str(CONFIGS / "fourbar-path.yaml"))
    result = run_study(study, write=False)
    f_g = study.objective.reference_value()
    assert result.best_feasible and result.best_value < f_g
    again = evaluate_design(study, result.best_design)
    assert again["feasible"] and again["value"] == pytest.approx(result.best_value, rel=1e-12)


def test_config_error_for_an_unreadable_description_names_the_option():
    data = yaml.safe_load((CONFIGS / "fourbar-path.yaml").read_text())
    data["mechanism"]["options"]["linkage"]["links"]["rocker"] = ["O4", "B"]
    with pytest.raises(ConfigError) as exc:
        validate_study(data, file=str(CONFIGS / "fourbar-path.yaml"))
    assert exc.value.field.startswith("mechanism.options.linkage.links.rocker")


def test_the_benchmark_simulates_the_same_path_in_pylinkage():
    """benchmarks/linkage.py compares like with like: pylinkage's simulation of the study's four-bar
    gives the path error penalopt computes (both branches agree at G's side)."""
    pytest.importorskip("pylinkage", reason="pylinkage (extra 'benchmark') is not installed: comparison not checked")
    from penalopt.mechanisms.planar_pylinkage import pylinkage_path_error

    cfg = CONFIGS / "fourbar-path.yaml"
    study = build_study(load_study(cfg, ["mechanism.options.targets=targets/line6.csv"]), file=str(cfg))
    targets = np.array([r[-2:] for r in study.mechanism.resolved_options()["targets"]])
    rng = np.random.default_rng(0)
    g = study.objective.reference
    x = np.clip(g * (1 + 0.1 * rng.standard_normal((6, g.size))), study.lower, study.upper)
    res = study.mechanism.evaluate(x)
    assert res.feasible.all()
    for row, ours in zip(x, res.raw_value):
        assert pylinkage_path_error(row, targets) == pytest.approx(ours, rel=1e-9)  # two simulations, 1e-10 closure


def test_plot_draws_the_linkage_and_writes_its_motion_as_a_gif(tmp_path):
    """`penalopt plot --kind all` on a four-bar run: the design figure and a GIF with one frame
    per driver value where the best design assembles (all of them for a feasible design)."""
    pytest.importorskip("matplotlib")
    from PIL import Image
    from typer.testing import CliRunner

    from penalopt_cli.app import app

    run = tmp_path / "run"
    study = build_study(load_study(CONFIGS / "fourbar-path.yaml", ["optimizer.max_evaluations=200"]),
                        file=str(CONFIGS / "fourbar-path.yaml"))
    result = run_study(study, run)
    res = CliRunner().invoke(app, ["plot", str(run), "--kind", "all", "--out", str(tmp_path / "fig")])
    assert res.exit_code == 0, res.output
    gif = tmp_path / "fig" / "motion-run.gif"
    assert (tmp_path / "fig" / "design-run.png").is_file() and gif.is_file()
    with Image.open(gif) as im:
        assert im.n_frames == len(study.mechanism.labels)  # the design is feasible: it closes at every driver value
        assert im.size[0] > 100 and im.size[1] > 100
    assert result.best_feasible
    assert not any(p.name.startswith(".") for p in (tmp_path / "fig").iterdir())  # no temporary file left


def test_animation_of_a_mechanism_without_motion_is_one_clear_error(tmp_path):
    pytest.importorskip("matplotlib")
    from typer.testing import CliRunner

    from penalopt_cli.app import app

    run = tmp_path / "ej"
    run_study(build_study(load_study(CONFIGS / "ejector-torque.yaml", ["optimizer.max_evaluations=30"]),
                          file=str(CONFIGS / "ejector-torque.yaml")), run)
    res = CliRunner().invoke(app, ["plot", str(run), "--kind", "animation", "--out", str(tmp_path / "fig")])
    assert res.exit_code == 2 and "has no animation" in res.output
    assert not (tmp_path / "fig").exists() or not any((tmp_path / "fig").iterdir())
