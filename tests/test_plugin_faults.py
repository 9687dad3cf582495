"""A plug-in whose methods fail for some designs: those designs are infeasible, the run goes on.

The faults are contained where penalopt calls the plug-in's methods (a wrong shape, a
non-numeric result, an exception raised inside the method): the batch is evaluated again
design by design, and the designs that cause the fault get ``model_error@method:fault``.
A fault at every design, G included, is the user's to fix: one line, exit code 2.
A ``module:Class`` plug-in is imported by spawned workers from the folder it came from.
"""

from __future__ import annotations

import json
import shutil
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from penalopt.config import load_study
from penalopt.study import build_study, resume_study, run_study
from test_config_cli import assert_one_error, invoke, write
from test_kill_resume import _tear
from test_plugins import PLUGIN_SOURCE, tiny_study

LONG = 55.0  # mm: the faults below hit cranks longer than this (G's is 40 mm, the bounds 10–80 mm)

FAULTY = PLUGIN_SOURCE + textwrap.dedent(f'''

    LONG = {LONG}


    def _long(p):
        return bool((p[:, 0] > LONG).any())


    class ExtraColumn(SliderCrank):
        def residual(self, p, u, v):  # (n, m + 1) for long cranks
            h = super().residual(p, u, v)
            return np.hstack([h, h[:, :1]]) if _long(p) else h


    class ScalarResidual(SliderCrank):
        def residual(self, p, u, v):  # one number for the whole batch
            h = super().residual(p, u, v)
            return float(np.abs(h).max()) if _long(p) else h


    class NoneResidual(SliderCrank):
        def residual(self, p, u, v):
            return None if _long(p) else super().residual(p, u, v)


    class ObjectResidual(SliderCrank):
        def residual(self, p, u, v):  # the right shape, but Python objects
            h = super().residual(p, u, v)
            return h.astype(object) if _long(p) else h


    class TextResidual(SliderCrank):
        def residual(self, p, u, v):
            h = super().residual(p, u, v)
            return np.full(h.shape, "diverged") if _long(p) else h


    class IndexingResidual(SliderCrank):
        def residual(self, p, u, v):
            return super().residual(p[:, [0, 1, 2]] if _long(p) else p, u, v)  # IndexError


    class RaisingJacobian(SliderCrank):
        def jacobian_v(self, p, u, v):
            if _long(p):
                raise TypeError("unsupported operand type(s) for *: 'float' and 'NoneType'")
            return super().jacobian_v(p, u, v)


    class WideJacobian(SliderCrank):
        def jacobian_v(self, p, u, v):  # (n, m, m + 1) for long cranks
            j = super().jacobian_v(p, u, v)
            return np.concatenate([j, j[..., :1]], axis=-1) if _long(p) else j


    class AlwaysKeyError(SliderCrank):
        def jacobian_v(self, p, u, v):
            return {{}}["jv"]


    class AlwaysShort(SliderCrank):
        def residual(self, p, u, v):
            return super().residual(p, u, v)[:, :1]
''')

CONTAINED = {
    "ExtraColumn": "model_error@residual:shape",
    "ScalarResidual": "model_error@residual:shape",
    "NoneResidual": "model_error@residual:dtype",
    "ObjectResidual": "model_error@residual:dtype",
    "TextResidual": "model_error@residual:dtype",
    "IndexingResidual": "model_error@residual:IndexError",
    "RaisingJacobian": "model_error@jacobian_v:TypeError",
    "WideJacobian": "model_error@jacobian_v:shape",
}


def faulty_study(tmp_path: Path, cls: str, generations: int = 2) -> Path:
    (tmp_path / "faulty.py").write_text(FAULTY, encoding="utf-8")
    data = tiny_study(tmp_path, {"file": "faulty.py", "name": cls})
    # wide enough a search that a good share of the designs has a crank above LONG; a coarse border
    # search (1e-3 of the bound ranges), as each batch holding a faulty design is evaluated again
    # design by design at every step
    data["optimizer"] = {"name": "es", "parents": 3, "offspring": 12, "max_generations": generations, "sigma0": 0.3,
                         "stall_generations": None}
    data["penalty"]["bisection_tol"] = 1e-3
    return write(tmp_path, data, f"{cls}.yaml")


def load(study: Path):
    return build_study(load_study(study), file=str(study))


def journal(folder: Path) -> pd.DataFrame:
    return pd.read_csv(folder / "evaluations.csv", keep_default_na=False, na_values=[""])


@pytest.mark.parametrize("cls", list(CONTAINED))
def test_a_fault_for_some_designs_marks_those_designs_only(tmp_path, cls):
    study = faulty_study(tmp_path, cls)
    out = tmp_path / "run"
    result = invoke("run", study, "--out", out, "--quiet")
    assert result.exit_code == 0, (result.output, result.exception)
    ev = journal(out)
    inside = (ev.r >= 10) & (ev.r <= 80) & (ev.l >= 50) & (ev.l <= 200)
    hit = inside & (ev.r > LONG)
    assert hit.sum() >= 3 and (~hit).sum() >= 3, "the run did not try designs on both sides of the fault"
    assert (ev.reason[hit] == CONTAINED[cls]).all(), ev.reason[hit].unique()
    assert not ev.feasible[hit].any() and np.isfinite(ev.value[hit]).all()
    # the border point of a faulty design is one the plug-in evaluated without the fault
    assert (ev.border_r[hit].dropna() <= LONG).all()
    # the segment [G, X] of a design with r ≤ LONG never meets the fault (G's crank is shorter):
    # its record is the one the plug-in without faults gives, evaluated here on its own
    plain = load(faulty_study(tmp_path, "SliderCrank")).objective
    rest = ev[ev.r <= LONG]
    ref = plain(rest[["r", "l"]].to_numpy())
    np.testing.assert_array_equal(rest.feasible.to_numpy(), ref.feasible)
    np.testing.assert_array_equal(rest.reason.fillna("").to_numpy(), ref.reason)
    # the same arithmetic on the same machine: only the batches differ (SIMD remainder loops)
    np.testing.assert_allclose(rest.value.to_numpy(), ref.value, rtol=1e-12)
    np.testing.assert_allclose(rest[["border_r", "border_l"]].to_numpy(), ref.border, rtol=1e-12)


def test_a_run_with_faulty_rows_resumes_byte_for_byte(tmp_path):
    """The rows of a plug-in's faults are replayed like any infeasible row."""
    ref = tmp_path / "ref"
    summary = run_study(load(faulty_study(tmp_path, "RaisingJacobian", generations=3)), ref).summary
    assert summary["outcomes"].get("model_error", 0) > 0
    torn = tmp_path / "torn"
    shutil.copytree(ref, torn)
    _tear(torn, 1, "half an iteration, last row cut")
    kept = journal(torn)
    assert (kept.reason == CONTAINED["RaisingJacobian"]).any()  # a faulty row is among those replayed
    resumed = resume_study(torn).summary
    assert resumed["status"] == "completed" and resumed["replayed_evaluations"] > 0
    assert (torn / "evaluations.csv").read_bytes() == (ref / "evaluations.csv").read_bytes()
    assert resumed["outcomes"] == summary["outcomes"]
    assert json.dumps(resumed["best"], sort_keys=True) == json.dumps(summary["best"], sort_keys=True)  # NaN ≠ NaN


@pytest.mark.parametrize("cls, fragment", [
    ("AlwaysKeyError", "AlwaysKeyError.jacobian_v raised KeyError: 'jv' at the reference point G "
                       "(model_error@jacobian_v:KeyError)"),
    ("AlwaysShort", "AlwaysShort.residual returned shape (1, 1) for 1 design(s); expected (1, 2) "
                    "at the reference point G (model_error@residual:shape)"),
])
def test_a_fault_at_every_design_is_one_line_and_writes_nothing(tmp_path, monkeypatch, cls, fragment):
    monkeypatch.chdir(tmp_path)
    study = faulty_study(tmp_path, cls)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if "__pycache__" not in p.parts)
    result = invoke("run", study)
    assert_one_error(result, f"{study}: mechanism.name: ", fragment)
    after = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if "__pycache__" not in p.parts)
    assert after == before
    assert not (tmp_path / "results").exists()


def test_a_fault_in_penalopt_itself_is_not_contained(tmp_path, monkeypatch):
    """Only what the plug-in's own methods raise is a design's fault; penalopt's bugs surface."""
    from penalopt.mechanisms import loop

    objective = load(faulty_study(tmp_path, "SliderCrank")).objective

    def broken(jv, ju):  # a bug in penalopt's predictor (eq. 8), reached by every design
        raise TypeError("a bug in penalopt")

    monkeypatch.setattr(loop, "coupling", broken)
    with pytest.raises(TypeError, match="a bug in penalopt"):
        objective(np.array([[40.0, 120.0], [60.0, 150.0]]))


def test_a_module_plugin_from_a_folder_on_sys_path_for_a_while_reaches_the_workers(tmp_path):
    """The folder was on sys.path when the study was built, and is gone when the pool spawns:
    the workers import the module from the folder the objective factory recorded."""
    folder = tmp_path / "plugins"
    folder.mkdir()
    (folder / "spawned_press.py").write_text(PLUGIN_SOURCE, encoding="utf-8")
    studies = {}
    sys.path.insert(0, str(folder))
    try:
        for workers in (1, 2):
            data = tiny_study(tmp_path, {"name": "spawned_press:SliderCrank"})
            data["workers"] = workers
            studies[workers] = load(write(tmp_path, data, f"w{workers}.yaml"))
    finally:
        sys.path.remove(str(folder))
    try:
        assert studies[2].objective_factory().sys_path == (str(folder),)
        for workers, study in studies.items():
            summary = run_study(study, tmp_path / f"w{workers}").summary
            assert summary["status"] == "completed" and summary["n_evaluations"] == 12
    finally:
        sys.modules.pop("spawned_press", None)
    assert (tmp_path / "w2" / "evaluations.csv").read_bytes() == (tmp_path / "w1" / "evaluations.csv").read_bytes()
