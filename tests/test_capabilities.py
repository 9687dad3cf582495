"""Mechanism capabilities (penalopt.mechanisms.base.Capabilities): declared once on the class,
checked against its methods when it is loaded, read (never looked for) by the penalty, listed
by ``penalopt mechanisms``."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest
from typer.testing import CliRunner

from penalopt.mechanisms import MECHANISMS, check_mechanism, describe
from penalopt.mechanisms.base import (AssemblySettings, Capabilities, Mechanism, MechanismContractError, MechanismResult,
                                      Objective, Parameter, capability_problems)
from penalopt.registry import PluginError
from penalopt_cli.app import app


class Line(Mechanism):
    """Feasible where x ≤ 1; its margin is 1 − x (one configuration)."""

    name = "line"
    parameters = (Parameter("x", "m"),)
    objectives = {"x": Objective("x", "min", "m")}

    def evaluate(self, designs, need_value=True):
        x = np.atleast_2d(designs)[:, 0]
        out = MechanismResult.empty(len(x))
        out.feasible = x <= 1.0
        out.value = out.raw_value = np.where(out.feasible, x, np.nan)
        out.reason = np.where(out.feasible, "", "invalid_design@x")
        out.margin = 1.0 - x
        return out


class WithMargin(Line):
    capabilities = Capabilities(margin=True)

    def margin(self, designs):
        m = 1.0 - np.atleast_2d(designs)[:, 0]
        return m, np.zeros(len(m), dtype=np.int64)


class WithEverything(WithMargin):
    capabilities = Capabilities(probe=True, margin=True, margin_at=True, drawing=True)

    def evaluate(self, designs, need_value=True, probe=None):
        return super().evaluate(designs, need_value)

    def margin(self, designs, at=None):
        return super().margin(designs)

    def draw(self, fig, designs, titles, **_):
        fig.add_subplot(1, 1, 1)


def test_consistent_declarations_pass():
    for cls in (Line, WithMargin, WithEverything):
        assert capability_problems(cls) == [] and check_mechanism(cls) == []


def test_the_shipped_mechanisms_declare_what_they_offer():
    caps = {name: describe(MECHANISMS[name])["capabilities"] for name in ("ejector", "hunt", "planar")}
    assert caps == {"ejector": ["drawing", "compiled"], "hunt": ["probe", "margin", "margin_at", "drawing", "compiled"],
                    "planar": ["drawing", "compiled"]}


@pytest.mark.parametrize("body, expected", [
    # declared, method missing
    ("capabilities = Capabilities(margin=True)", "capabilities.margin is declared but it has no margin(designs)"),
    ("capabilities = Capabilities(drawing=True)", "capabilities.drawing is declared but it has no draw("),
    ("capabilities = Capabilities(probe=True)", "capabilities.probe is declared but it has no evaluate("),
    # method, not declared
    ("def margin(self, designs):\n    return None", "defines margin(designs) but does not declare it"),
    ("def draw(self, fig, designs, titles):\n    pass", "defines draw(fig, designs, titles) but does not declare it"),
    ("def evaluate(self, designs, need_value=True, probe=None):\n    pass",
     "defines evaluate(designs, need_value, probe=…) but does not declare it"),
    # a margin that takes at= without margin_at, and margin_at on a margin that does not
    ("capabilities = Capabilities(margin=True)\ndef margin(self, designs, at=None):\n    pass",
     "defines margin(designs, at=…) but does not declare it (capabilities = Capabilities(margin_at=True"),
    ("capabilities = Capabilities(margin=True, margin_at=True)\ndef margin(self, designs):\n    pass",
     "capabilities.margin_at is declared but it has no margin(designs, at=…)"),
    ("capabilities = Capabilities(margin_at=True)\ndef margin(self, designs, at=None):\n    pass",
     "capabilities.margin_at needs capabilities.margin"),
    ("accepts_probe = True", "accepts_probe is replaced by capabilities"),
    ("capabilities = {'margin': True}", "capabilities must be a penalopt.mechanisms.Capabilities, not dict"),
])
def test_a_declaration_that_disagrees_with_the_methods_is_named(body, expected):
    namespace = {"Capabilities": Capabilities}
    exec(f"class Odd(Line):\n{textwrap.indent(body, '    ')}", {**globals(), **namespace}, namespace)
    odd = namespace["Odd"]
    problems = capability_problems(odd)
    assert problems and expected in problems[-1], problems
    assert check_mechanism(odd) == problems  # the registry's check says the same (nothing else is amiss)
    with pytest.raises(MechanismContractError, match="Odd: "):  # constructed directly: refused at once
        odd("x", AssemblySettings())


def test_a_keyword_catch_all_is_taken_at_its_word():
    # evaluate(**kw) may take probe: neither a declared probe nor an undeclared one is refused
    class Open(Line):
        def evaluate(self, designs, need_value=True, **kw):
            return super().evaluate(designs, need_value)

    class OpenProbe(Open):
        capabilities = Capabilities(probe=True)

    assert capability_problems(Open) == [] and capability_problems(OpenProbe) == []


def test_a_plug_in_file_with_an_undeclared_margin_is_refused_at_load(tmp_path):
    (tmp_path / "odd.py").write_text(textwrap.dedent("""
        import numpy as np
        from penalopt.mechanisms import Mechanism, Objective, Parameter

        class Odd(Mechanism):
            name = "odd"
            parameters = (Parameter("x", "m"),)
            objectives = {"x": Objective("x", "min", "m")}

            def evaluate(self, designs, need_value=True):
                raise NotImplementedError

            def margin(self, designs):
                return np.zeros(len(designs)), np.zeros(len(designs), dtype=np.int64)
    """))
    with pytest.raises(PluginError, match=r"is not a usable mechanism: it defines margin\(designs\) but does not "
                                          r"declare it \(capabilities = Capabilities\(margin=True"):
        MECHANISMS.resolve("Odd", file="odd.py", base_dir=tmp_path)


def test_the_penalty_reads_the_declaration_not_the_methods():
    # the same model, its margin declared or switched off on the instance: only the declared one is asked
    from penalopt.penalty import PenalisedObjective, PenaltySettings

    asked = []

    def objective(declared: bool):
        mech = WithMargin("x", AssemblySettings())
        inner = mech.margin
        mech.margin = lambda designs: asked.append(len(designs)) or inner(designs)
        if not declared:
            mech.capabilities = Capabilities()
        return PenalisedObjective(mech, np.array([-4.0]), np.array([4.0]), PenaltySettings(reference=np.zeros(1)))

    off = objective(False)(np.array([[3.0]]))
    assert asked == []
    on = objective(True)(np.array([[3.0]]))
    assert asked  # the cheap margin was asked
    # both find the border x = 1 (t = 1/3 on [0, 3]) to the tolerance (scaled by the range 8)
    assert abs(off.border[0, 0] - 1.0) <= 8e-6 and abs(on.border[0, 0] - 1.0) <= 8e-6
    assert on.model_calls[0] < off.model_calls[0]  # 1 + the two verifying calls, against a model search


def test_penalopt_mechanisms_lists_the_capabilities():
    out = CliRunner().invoke(app, ["mechanisms", "hunt"])
    assert out.exit_code == 0, out.output
    line = next(l for l in out.output.splitlines() if l.strip().startswith("capabilities:"))
    for text in ("probe", "margin (a cheap margin", "margin per configuration", "drawing", "compiled"):
        assert text in line
    out = CliRunner().invoke(app, ["mechanisms", "test_capabilities:Line"])
    assert "capabilities: none" in out.output, out.output
