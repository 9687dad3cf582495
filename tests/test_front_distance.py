"""IGD and IGD+ (pareto.py), the reference front and its normalisation (front_compare.py), and
``penalopt compare`` of multi-objective runs by hypervolume and by distance to a reference front.

The run folders here are written by hand (summary.json and front.csv, the files compare reads),
so every expected number is computed from fronts whose values the test chose.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from penalopt.compare import compare, render
from penalopt.front_compare import ReferenceFront, reference_front
from penalopt.pareto import igd, igd_plus
from penalopt.runfolder import read_runs
from penalopt_cli.app import app

SQRT_HALF = math.sqrt(0.5)


# -- the indicators, by hand ------------------------------------------------------------------
def test_igd_and_igd_plus_of_hand_computed_fronts():
    r = np.array([[0.0, 1.0], [1.0, 0.0]])
    # one point in the middle: Euclidean √0.5 to each reference point; IGD+ counts only where it is
    # worse than the reference point: (0.5, 0.5) − (0, 1) = (0.5, −0.5) → 0.5
    assert igd([[0.5, 0.5]], r) == pytest.approx(SQRT_HALF, rel=1e-15)  # one sqrt: exact to rounding
    assert igd_plus([[0.5, 0.5]], r) == pytest.approx(0.5, rel=1e-15)
    # the two ends pushed out by 1 along one objective each: 1 from each reference point either way
    a = np.array([[0.0, 2.0], [2.0, 0.0]])
    assert igd(a, r) == pytest.approx(1.0, rel=1e-15)
    assert igd_plus(a, r) == pytest.approx(1.0, rel=1e-15)
    # a point better than the whole reference front: IGD+ 0 (never rewarded, never punished); IGD √5
    assert igd_plus([[-1.0, -1.0]], r) == 0.0
    assert igd([[-1.0, -1.0]], r) == pytest.approx(math.sqrt(5.0), rel=1e-15)
    # the reference front itself is at distance 0; an empty front infinitely far
    assert igd(r, r) == 0.0 and igd_plus(r, r) == 0.0
    assert igd(np.zeros((0, 2)), r) == math.inf


def test_igd_is_the_mean_over_the_reference_points_not_over_the_front():
    r = np.array([[0.0, 0.0], [4.0, 0.0], [8.0, 0.0]])
    a = np.array([[0.0, 0.0]])  # 0, 4 and 8 from the three reference points
    assert igd(a, r) == pytest.approx(4.0, rel=1e-15)
    assert igd(r, a) == 0.0  # the other way round: a's one reference point is a point of r


@pytest.mark.parametrize("seed", range(6))
def test_igd_and_igd_plus_agree_with_pymoo_on_random_fronts(seed):
    pytest.importorskip("pymoo")
    from pymoo.indicators.igd import IGD
    from pymoo.indicators.igd_plus import IGDPlus

    rng = np.random.default_rng(seed)
    m = 2 + seed % 3  # two to four objectives
    pf = rng.random((int(rng.integers(5, 40)), m)) * rng.uniform(0.5, 50.0, m) + rng.normal(0.0, 10.0, m)
    f = pf[rng.integers(0, len(pf), int(rng.integers(1, 30)))] + rng.normal(0.0, 2.0, (1, m))
    f = np.vstack([f, rng.random((5, m)) * 60.0 - 10.0])
    # pymoo (moocore underneath) after its own zero_to_one normalisation by the ideal and nadir of pf;
    # the same arithmetic in another order: equal to a few ulps of values of order 1
    ref = ReferenceFront(["a", "b", "c", "d"][:m], np.ones(m), pf, "test")
    d, d_plus = ref.distances(f)
    assert d == pytest.approx(IGD(pf, zero_to_one=True)(f), rel=1e-12)
    assert d_plus == pytest.approx(IGDPlus(pf, zero_to_one=True)(f), rel=1e-12)
    # and without normalisation, the bare functions
    assert igd(f, pf) == pytest.approx(IGD(pf)(f), rel=1e-12)
    assert igd_plus(f, pf) == pytest.approx(IGDPlus(pf)(f), rel=1e-12)


def test_the_reference_front_spans_zero_to_one_and_a_maximised_objective_is_negated():
    # torque minimised in [0.17, 0.25], velocity maximised in [4, 5]: both span [0, 1] once normalised
    values = np.array([[0.17, 4.0], [0.21, 4.6], [0.25, 5.0]])
    ref = ReferenceFront(["torque", "velocity"], np.array([1.0, -1.0]), values * [1.0, -1.0], "test")
    z = ref.normalise(ref.costs)
    np.testing.assert_allclose(z.min(axis=0), [0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(z.max(axis=0), [1.0, 1.0], rtol=1e-15)
    # a design 0.04 N·m worse in torque than the best end (half the torque range) at that end's velocity:
    # 0.5 from the first reference point in normalised space, and IGD+ counts it (it is worse)
    d, d_plus = ref.distances(np.array([[0.21, 4.0]]))
    z_point = (np.array([0.21, -4.0]) - ref.ideal) / ref.span
    expected = np.mean([np.linalg.norm(z_point - zr) for zr in z])
    assert d == pytest.approx(expected, rel=1e-14)
    assert d_plus == pytest.approx(np.mean([np.linalg.norm(np.maximum(z_point - zr, 0)) for zr in z]), rel=1e-14)
    # a reference front of one point: each objective only shifted (no range to divide by)
    one = ReferenceFront(["torque", "velocity"], np.array([1.0, -1.0]), np.array([[0.2, -4.5]]), "test")
    assert one.distances(np.array([[0.5, 4.5]])) == pytest.approx((0.3, 0.3), rel=1e-12)


# -- compare of multi-objective runs --------------------------------------------------------------
OBJECTIVES = [{"name": "torque", "sense": "min", "unit": "N·m"}, {"name": "velocity", "sense": "max", "unit": "m/s"}]


def _run_folder(folder: Path, front: list[tuple[float, float]], seed: int, hypervolume: float,
                reference_point=(0.3, 3.0)) -> Path:
    """A multi-objective run folder as compare reads it: summary.json and front.csv."""
    folder.mkdir(parents=True)
    summary = {
        "format": "penalopt.summary/1", "study": "ejector-front", "mechanism": "ejector", "status": "completed",
        "objective": {"name": "hypervolume", "sense": "max", "unit": ""}, "optimizer": "nsga2", "seed": seed,
        "best": {"design": {}, "value": hypervolume, "feasible": True, "evaluation": 9, "iteration": 2},
        "n_evaluations": 40, "evaluations_to_best": 10, "objectives": OBJECTIVES,
        "front": {"size": len(front), "hypervolume": hypervolume,
                  "reference_point": {"torque": reference_point[0], "velocity": reference_point[1]}, "extremes": {}},
        "reference": {"design": {"x": 0.0}, "value": 0.0}, "settings": {"seed": seed},
    }
    (folder / "summary.json").write_text(json.dumps(summary))
    lines = ["evaluation,x,torque,velocity"] + [f"{k},0.0,{t!r},{v!r}" for k, (t, v) in enumerate(front)]
    (folder / "front.csv").write_text("\n".join(lines) + "\n")
    return folder


FRONT_A = [(0.17, 4.0), (0.25, 5.0)]  # the two ends
FRONT_B = [(0.21, 4.6)]  # a middle point the two ends do not dominate


def test_compare_measures_each_front_to_the_union_of_the_runs_fronts(tmp_path):
    a = _run_folder(tmp_path / "runs" / "a", FRONT_A, 1, 0.05)
    b = _run_folder(tmp_path / "runs" / "b", FRONT_B, 2, 0.03)
    cmp = compare([a, b])
    assert cmp.reference_front.source.startswith("the non-dominated union")
    assert len(cmp.reference_front.costs) == 3  # no point of either front dominates another
    rows = {r["run"]: r for r in cmp.runs.to_dict("records")}
    # normalised by the union's ranges (torque 0.08 N·m, velocity 1 m/s): the union's points are
    # z1 = (0, 1), z2 = (0.5, 0.4), z3 = (1, 0) (velocity negated, less its best −5)
    z = np.array([[0.0, 1.0], [0.5, 0.4], [1.0, 0.0]])
    # run a holds z1 and z3: its distance is z2's to the nearer end, averaged over three points
    da = min(np.linalg.norm(z[1] - z[0]), np.linalg.norm(z[1] - z[2])) / 3
    assert rows["a"]["igd"] == pytest.approx(da, rel=1e-12)  # a few roundings of values of order 1
    # run b holds z2 alone: z2 − z1 = (0.5, −0.6) and z2 − z3 = (−0.5, 0.4); d+ keeps only the positive
    # parts (where b is worse), 0.5 and 0.4, and z2 itself is at 0: (0.5 + 0.4) / 3
    dpb = (np.linalg.norm(np.maximum(z[1] - z[0], 0)) + np.linalg.norm(np.maximum(z[1] - z[2], 0))) / 3
    assert rows["b"]["igd_plus"] == pytest.approx(dpb, rel=1e-12)
    assert (rows["a"]["front_size"], rows["b"]["front_size"]) == (2, 1)
    assert (rows["a"]["hypervolume"], rows["b"]["hypervolume"]) == (0.05, 0.03)


def test_compare_with_a_reference_front_file_and_in_every_format(tmp_path):
    a = _run_folder(tmp_path / "a", FRONT_A, 1, 0.05)
    b = _run_folder(tmp_path / "b", FRONT_B, 2, 0.03)
    ref = _run_folder(tmp_path / "ref", FRONT_A + FRONT_B, 0, 0.06)
    cmp = compare([a, b], reference_front=ref / "front.csv")
    rows = {r["run"]: r for r in cmp.runs.to_dict("records")}
    union = compare([a, b])
    for run in ("a", "b"):  # the file holds the union: the same numbers as the default
        assert rows[run]["igd"] == pytest.approx({r["run"]: r for r in union.runs.to_dict("records")}[run]["igd"],
                                                  rel=1e-15)
    # a reference front equal to a's front: a at distance 0
    own = compare([a, b], reference_front=a)  # a run folder stands for its front.csv
    assert {r["run"]: r["igd"] for r in own.runs.to_dict("records")}["a"] == 0.0
    text = render(cmp, "markdown")
    assert "## Fronts: hypervolume and distance to the reference front" in text
    assert "normalised objective space" in text and str(ref / "front.csv") in text
    data = json.loads(render(cmp, "json"))
    assert {r["run"]: r["igd"] for r in data["runs"]}["b"] == pytest.approx(rows["b"]["igd"], rel=1e-15)
    assert "igd_plus" in render(cmp, "csv").splitlines()[0].split(",")


def test_the_spread_over_seeds_of_igd_and_a_reference_point_that_differs(tmp_path):
    runs = [_run_folder(tmp_path / f"s{s}", front, s, hv) for s, front, hv in
            ((1, FRONT_A, 0.05), (2, FRONT_B, 0.03), (3, FRONT_A + FRONT_B, 0.06))]
    cmp = compare(runs)
    g = cmp.groups.iloc[0]
    igds = sorted(r["igd"] for r in cmp.runs.to_dict("records"))
    assert g["runs"] == 3 and g["igd_median"] == igds[1] and g["igd_min"] == 0.0  # run 3 is the union
    assert "IGD: median" in render(cmp, "markdown")
    other = _run_folder(tmp_path / "other", FRONT_A, 4, 0.05, reference_point=(0.4, 2.0))
    assert "different reference points" in render(compare(runs + [other]), "markdown")


def test_the_cli_takes_a_reference_front_and_refuses_a_bad_one(tmp_path):
    a = _run_folder(tmp_path / "a", FRONT_A, 1, 0.05)
    b = _run_folder(tmp_path / "b", FRONT_B, 2, 0.03)
    res = CliRunner().invoke(app, ["compare", str(a), str(b), "--format", "json", "--reference-front", str(b)])
    assert res.exit_code == 0, res.output
    assert {r["run"]: r["igd"] for r in json.loads(res.output)["runs"]}["b"] == 0.0
    bad = tmp_path / "bad.csv"
    bad.write_text("evaluation,torque,speed\n0,0.2,4.5\n")
    res = CliRunner().invoke(app, ["compare", str(a), "--reference-front", str(bad)])
    assert res.exit_code == 2
    assert "bad.csv" in res.output and "no column velocity" in res.output


def test_runs_of_other_objectives_are_compared_without_a_reference_front(tmp_path):
    a = _run_folder(tmp_path / "a", FRONT_A, 1, 0.05)
    c = _run_folder(tmp_path / "c", FRONT_A, 2, 0.05)
    summary = json.loads((c / "summary.json").read_text())
    summary["objectives"][1]["sense"] = "min"  # the same names, another sense: another problem
    (c / "summary.json").write_text(json.dumps(summary))
    cmp = compare([a, c])
    assert cmp.reference_front is None and "igd" not in cmp.runs
    assert any("other objectives" in n for n in cmp.notes)
    with pytest.raises(Exception, match="other objectives"):
        reference_front(read_runs([a, c]), a / "front.csv")
