"""The banded static penalty (strategies.Banded): the band from the reason, the place in it from the violation."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from penalopt.config import load_study
from penalopt.mechanisms.base import MechanismResult
from penalopt.strategies import STRATEGY_NAMES, Banded, make_strategy
from penalopt.study import build_study, run_study

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "rpr3.yaml"
LOWER, UPPER = np.array([0.0, 0.0]), np.array([10.0, 10.0])


def _band(floor: float, v: float) -> float:
    """floor·(1 + 9·(2/π)·atan v), written out by hand."""
    return floor * (1.0 + 9.0 * (2.0 / math.pi) * math.atan(v))


def _penalise(strategy, designs, reasons, margins):
    n = len(reasons)
    res = MechanismResult(feasible=np.array([r == "" for r in reasons]), value=np.full(n, np.nan),
                          raw_value=np.full(n, 50.0), reason=np.array(reasons, dtype=object),
                          nr_iterations=np.zeros(n, dtype=np.int64), conditioning=np.ones(n),
                          margin=np.array(margins, dtype=float))
    batch = SimpleNamespace(value=np.array([7.0] * n), distance=np.zeros(n))
    bad = np.flatnonzero(~res.feasible)
    strategy.penalise(SimpleNamespace(lower=LOWER, upper=UPPER), np.asarray(designs, float), res, bad, batch)
    return batch.value, batch.distance


def test_bands_and_grades_by_hand():
    """Each reason in its decade, placed by −margin (1 where there is none), the box by its excess."""
    designs = [[5, 5], [5, 5], [5, 5], [5, 5], [15, 5], [5, 5], [5, 5]]
    reasons = ["", "nr_not_converged@pose=1", "inverse_condition_below_eps@x=0,y=0,phi=0",
               "leg_too_long@x=20,y=0,phi=0", "above_upper@a", "model_error@evaluate:shape",
               "det_jv_below_eps@pose=3"]
    margins = [0.5, np.nan, -1.0, -3.0, 0.2, np.nan, -0.25]
    value, distance = _penalise(Banded(slope=100.0, bound=None, sense=-1.0), designs, reasons, margins)
    # 0.5 range outside the box; the feasible row keeps its value
    want = [7.0, -_band(1e8, 1.0), -_band(1e7, 1.0), -_band(1e6, 3.0), -_band(1e9, 0.5), -_band(1e8, 1.0),
            -_band(1e7, 0.25)]
    np.testing.assert_allclose(value, want, rtol=1e-12)  # the same arithmetic, to rounding
    np.testing.assert_allclose(distance, [0.0, 1.0, 1.0, 3.0, 0.5, 1.0, 0.25], rtol=1e-12)


def test_bound_and_sense_shift_the_bands():
    """A minimised objective's bands lie above ``bound``; each band stays inside its decade."""
    value, _ = _penalise(Banded(slope=1.0, bound=10.0, sense=1.0), [[1, 1]] * 3,
                         ["inverse_condition_below_eps@p", "inverse_condition_below_eps@p", "leg_too_short@p"],
                         [-1e-9, -1e9, -2.0])
    assert value[0] == pytest.approx(10.0 + 1e7, rel=1e-6)  # a hair into the band: its floor
    assert 10.0 + 1e7 < value[1] < 10.0 + 1e8  # far into it: below the next decade still
    assert value[2] == pytest.approx(10.0 + _band(1e6, 2.0), rel=1e-12)


def test_named_and_built():
    assert "banded" in STRATEGY_NAMES
    settings = SimpleNamespace(strategy="banded", slope=1.0, bound=None)
    assert isinstance(make_strategy(settings, 1.0), Banded)


def _rpr3(overrides):
    return build_study(load_study(CONFIG, overrides), file=str(CONFIG))


def _inverse_condition(design, pose, length):
    """1/κ₂ of the 3-RPR's J at a pose, from the textbook rows [e_kᵀ, (R p_k × e_k)_z / L] (numpy SVD)."""
    rb, rp, beta = design
    a = np.deg2rad(90.0 + 120.0 * np.arange(3))
    b = rb * np.stack([np.cos(a), np.sin(a)], 1)
    q = rp * np.stack([np.cos(a + np.deg2rad(beta + pose[2])), np.sin(a + np.deg2rad(beta + pose[2]))], 1)
    d = np.asarray(pose[:2]) + q - b
    e = d / np.linalg.norm(d, axis=1)[:, None]
    jac = np.column_stack([e, (q[:, 0] * e[:, 1] - q[:, 1] * e[:, 0]) / length])
    s = np.linalg.svd(jac, compute_uv=False)
    return s[-1] / s[0]


def test_rpr3_singular_design_graded_by_its_dexterity():
    """On the 3-RPR, a near-radial design (β small: a parallel singularity) fails the dexterity test
    while J_v's conditioning passes; the banded value is placed by (ε − 1/κ₂)/ε, 1/κ₂ from an SVD."""
    study = _rpr3(["mechanism.options.workspace=[0.0, 0.0, 0.0]", "penalty.strategy=banded"])
    design = np.array([200.0, 60.0, 0.02])  # legs 140 mm: inside the stroke [60, 260]
    batch = study.objective(design[None])
    assert batch.reason[0].startswith("inverse_condition_below_eps")
    eps = study.mechanism.eps["inverse_condition"]
    ik = _inverse_condition(design, (0.0, 0.0, 0.0), 100.0)
    assert 0 < ik < eps
    # the kernel's SVD and numpy's agree to ~1e-12 of σ_max; 1e-6 leaves room for that near σ_min ≈ 0
    assert batch.value[0] == pytest.approx(-_band(1e7, (eps - ik) / eps), rel=1e-6)
    assert batch.model_calls[0] == 1  # no border search


def test_rpr3_study_runs_banded(tmp_path):
    """`penalty.strategy: banded` from the study file: every infeasible design journalled in the decade of
    its reason, every feasible one at its GDI (0–100 %)."""
    study = _rpr3(["penalty.strategy=banded", "optimizer.max_evaluations=64", "optimizer.sigma0=0.5",
                   "mechanism.options.workspace={grid: {x: [-40, 40, 40], y: [-40, 40, 40], phi: [-20, 20, 20]}}"])
    ev = run_study(study, write=False).evaluations
    feasible = ev["feasible"].to_numpy(bool)
    value = ev["value"].to_numpy(float)
    assert feasible.any() and (~feasible).any()
    assert np.all((value[feasible] >= 0) & (value[feasible] <= 100))
    floors = {"inverse_condition_below_eps": 1e7, "leg_too_short": 1e6, "leg_too_long": 1e6}
    for reason, v in zip(ev["reason"][~feasible], value[~feasible]):
        floor = floors[str(reason).split("@")[0]]
        assert -10 * floor < v <= -floor, reason
