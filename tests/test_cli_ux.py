"""The command line a person uses: live progress, plain progress, --json, init, show, report, completion."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from browser import HEADLESS, SKIP_REASON, chromium, data_uri_widths, rendered
from conftest import CONFIGS, REPO
from penalopt.config import FILL
from penalopt.mechanisms import MECHANISMS
from penalopt.optimizers import OPTIMIZERS, Termination
from penalopt.runfolder import read_last_iteration, read_summary
from penalopt_cli.app import app
from penalopt_cli.progress import Budget, RunMeter, plain_line
from penalopt.run import RunProgress

runner = CliRunner()
PENALOPT = [sys.executable, "-m", "penalopt_cli.app"]
ARTIFACTS = Path(os.environ.get("PENALOPT_TEST_ARTIFACTS", REPO / "test-artifacts"))
# a GA run of about two seconds with a known evaluation budget: 40 generations of 200
GA_STUDY = str(CONFIGS / "ejector-torque-ga.yaml")
GA_SET = ["--set", "optimizer.max_generations=null", "--set", "optimizer.stall_generations=null",
          "--set", "optimizer.max_evaluations=8000"]
PLAIN_LINE = re.compile(r"^  \[\s*(\d+)%\] evals (\d+)/4000  iter (\d+)  best ([-0-9.e]+) N·m \((feasible|INFEASIBLE)\)"
                        r"  (\d+|\?)/s  elapsed [0-9.:]+( s)?(  left [^ ].*|  done)?$")


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PENALOPT_PROGRESS_EVERY", None)
    env.update(COLUMNS="160", TERM="xterm-256color")
    return env


# -- the numbers of a progress line ------------------------------------------------------------
class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _record(it, evals, wall, replayed=False, best=1.0, feasible=True) -> RunProgress:
    return RunProgress(it, evals, best, feasible, wall, replayed)


def test_rate_and_time_left_from_fresh_work_only():
    clock = FakeClock()
    meter = RunMeter(Budget(max_evaluations=2000, may_stop_early=False), clock=clock)
    # a resumed run: 500 evaluations answered from the journal at once, then 100 evaluations/s of fresh work
    for k in range(5):
        meter.update(_record(k + 1, 100 * (k + 1), 0.0, replayed=True))
    for k in range(11):
        clock.t = float(k)
        meter.update(_record(6 + k, 500 + 100 * k, 10.0 + k))
    assert meter.evaluations_per_s() == pytest.approx(100.0)  # exact arithmetic: 1000 evaluations in 10 s
    assert meter.seconds_left() == pytest.approx((2000 - 1500) / 100.0)
    assert meter.fraction() == pytest.approx(1500 / 2000)
    f = meter.fields("N·m")
    assert f["evaluations"] == "1500/2000" and f["percent"] == " 75%" and f["left"] == "5.0 s" and f["rate"] == "100/s"


def test_time_left_is_the_nearest_budget_and_marked_as_a_bound():
    clock = FakeClock()
    # 10 generations/s and 50 evaluations/s; the wall budget (30 s) runs out before the others
    meter = RunMeter(Budget(max_evaluations=100_000, max_generations=1000, max_wall_seconds=30.0, may_stop_early=True),
                     clock=clock)
    for k in range(6):
        clock.t = float(k)
        meter.update(_record(10 * k, 50 * k, 20.0 + k))
    assert meter.seconds_left() == pytest.approx(30.0 - 25.0)  # min(≈1998 s, 95 s, 5 s)
    assert meter.fraction() == pytest.approx(25.0 / 30.0)
    assert meter.fields("%")["left"].startswith("≤ ")  # a stall or convergence test may end the run sooner
    no_budget = RunMeter(Budget(), clock=clock)
    no_budget.update(_record(1, 10, 1.0))
    assert no_budget.fraction() is None and no_budget.seconds_left() is None
    # the plain line of a run without a budget has neither percentage nor time left
    assert "left" not in plain_line(no_budget.fields("%")) and "[" not in plain_line(no_budget.fields("%"))


def test_progress_records_say_whether_the_best_so_far_is_feasible(tmp_path):
    """From an infeasible start the best is infeasible at first; each record agrees with the journal."""
    import pandas as pd

    from penalopt.config import load_study
    from penalopt.study import build_study, run_study

    seen: list[RunProgress] = []
    spec = load_study(CONFIGS / "ejector-torque.yaml", ["start={x: 8.0, z: 1.0, l: 3.0}", "optimizer.max_evaluations=150"])
    run_study(build_study(spec, file="ejector-torque.yaml"), tmp_path / "run", progress=seen.append)
    ev = pd.read_csv(tmp_path / "run" / "evaluations.csv", keep_default_na=False, na_values=[""])
    flags = []
    for rec in seen:
        upto = ev[ev["iteration"] <= rec.iteration]
        best = upto.loc[upto["cost"].idxmin()]  # the journal's own account of the best so far
        assert rec.evaluations == len(upto) and rec.best_value == pytest.approx(best["value"], rel=0, abs=0)
        assert rec.best_feasible == (str(best["feasible"]).lower() == "true") and not rec.replayed
        flags.append(rec.best_feasible)
    assert flags[0] is False and flags[-1] is True  # the test sees both states


# -- a terminal, a pipe, scripts --------------------------------------------------------------------
def test_live_progress_on_a_pseudo_terminal_updates_in_place_and_ends_with_the_summary(tmp_path):
    pexpect = pytest.importorskip("pexpect")
    out = tmp_path / "run"
    child = pexpect.spawn(PENALOPT[0], PENALOPT[1:] + ["run", GA_STUDY, "--out", str(out), *GA_SET], cwd=str(tmp_path),
                          env=_env(), dimensions=(40, 160), encoding="utf-8", timeout=120)
    text = child.read()
    child.close()
    assert child.exitstatus == 0, text
    summary = read_summary(out)
    head, sep, tail = text.partition("ejector-torque-ga: max_torque = ")
    assert sep, text
    # the live part: frames separated by carriage return + erase line, never by a newline
    frames = [f for f in re.split(r"\r\x1b\[2K", head) if "evals" in f]
    assert len(frames) >= 3, frames
    assert "\n" not in head.rstrip("\r\n").replace("\r\n\x1b[?25h", ""), repr(head)
    counts = [int(re.search(r"evals (\d+)/8000", re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", f)).group(1)) for f in frames]
    assert counts == sorted(counts) and len(set(counts)) >= 2, counts  # the line changed while the run went on
    assert counts[-1] == summary["n_evaluations"] == 8000
    last = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", frames[-1])
    assert "100%" in last and "done" in last and "feasible" in last
    # and then the summary, with the value summary.json holds
    assert tail.startswith(f"{summary['best']['value']:.6g} N·m (feasible)")
    assert f"results: {out}" in tail


def _plain_run(tmp_path: Path, name: str, every: str, *extra: str) -> tuple[subprocess.CompletedProcess, Path]:
    out = tmp_path / name
    env = _env()
    env["PENALOPT_PROGRESS_EVERY"] = every
    done = subprocess.run(PENALOPT + ["run", GA_STUDY, "--out", str(out), *GA_SET, *extra], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return done, out


def test_piped_progress_is_plain_lines_at_the_rate_asked(tmp_path):
    done, out = _plain_run(tmp_path, "often", "0.05", "--set", "optimizer.max_evaluations=4000")
    summary = read_summary(out)
    assert "\r" not in done.stderr and "\x1b" not in done.stderr
    lines = done.stderr.splitlines()
    matches = [PLAIN_LINE.match(line) for line in lines]
    assert all(matches), [line for line, m in zip(lines, matches) if not m]
    evals = [int(m.group(2)) for m in matches]
    assert len(lines) >= 4 and evals == sorted(evals)
    assert lines[-1].endswith("done") and evals[-1] == summary["n_evaluations"]
    assert done.stdout.startswith("ejector-torque-ga: max_torque = ")
    # a rate longer than the run: the first line and the last one, nothing between
    rare, _ = _plain_run(tmp_path, "rare", "1000", "--set", "optimizer.max_evaluations=2000")
    rare_lines = rare.stderr.splitlines()
    assert len(rare_lines) == 2 and rare_lines[-1].endswith("done"), rare_lines


def test_json_is_one_object_equal_to_summary_json_and_quiet_prints_no_progress(tmp_path):
    out = tmp_path / "run"
    res = runner.invoke(app, ["run", str(CONFIGS / "ejector-torque.yaml"), "--out", str(out), "--json",
                              "--set", "optimizer.max_evaluations=60"])
    assert res.exit_code == 0, res.output
    assert len(res.stdout.strip().splitlines()) == 1
    assert json.loads(res.stdout) == json.loads((out / "summary.json").read_text(encoding="utf-8"))
    quiet = runner.invoke(app, ["run", str(CONFIGS / "ejector-torque.yaml"), "--out", str(tmp_path / "q"), "-q",
                                "--set", "optimizer.max_evaluations=60"])
    assert quiet.exit_code == 0 and quiet.stderr == ""
    assert quiet.stdout.splitlines()[-1] == f"results: {tmp_path / 'q'}"


# -- sweeps ----------------------------------------------------------------------------------------
def test_point_states_read_from_the_run_folders(tmp_path):
    from penalopt.sweep import load_sweep, point_states

    sweep_file = tmp_path / "sw.yaml"
    sweep_file.write_text(yaml.safe_dump({"name": "sw", "base": str(CONFIGS / "ejector-torque.yaml"),
                                          "output": str(tmp_path / "out"), "axes": {"seed": [1, 2, 3]}}))
    sw = load_sweep(sweep_file)
    assert [s.state for s in point_states(sw, since=0.0)] == ["waiting"] * 3
    # point 2 is under way: its journal holds two iterations (the second line cut short) and no summary
    sw.points[1].folder.mkdir(parents=True)
    (sw.points[1].folder / "history.csv").write_text("iteration,evaluations,best_value,wall_s\n1,4,0.3,0.01\n2,7,0.25,0.02\n3,9")
    states = point_states(sw, since=0.0)
    assert [s.state for s in states] == ["waiting", "running", "waiting"]
    assert (states[1].iteration, states[1].evaluations, states[1].best_value, states[1].max_evaluations) == (2, 7, 0.25, 4000)
    assert read_last_iteration(sw.points[1].folder) == {"iteration": 2.0, "evaluations": 7.0, "best_value": 0.25, "wall_s": 0.02}
    # a journal older than the sweep is a point waiting to resume, not one running
    assert point_states(sw, since=(sw.points[1].folder / "history.csv").stat().st_mtime + 1)[1].state == "waiting"


@pytest.mark.slow
def test_sweep_prints_a_line_per_running_point_and_the_count_done(tmp_path):
    """About 4 s (two processes start, then two GA points of 25 generations side by side)."""
    sweep_file = tmp_path / "sw.yaml"
    sweep_file.write_text(yaml.safe_dump({"name": "sw", "base": GA_STUDY, "output": str(tmp_path / "out"), "workers": 2,
                                          "set": {"optimizer.max_generations": 25}, "axes": {"seed": [1, 2]}}))
    env = _env()
    env["PENALOPT_PROGRESS_EVERY"] = "0.1"
    done = subprocess.run(PENALOPT + ["sweep", str(sweep_file)], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    lines = done.stderr.splitlines()
    counts = [tuple(map(int, m.groups())) for m in (re.match(r"^points (\d+)/2 done, (\d+) running, (\d+) waiting$", ln)
                                                    for ln in lines) if m]
    assert counts[-1] == (2, 0, 0) and [c[0] for c in counts] == sorted(c[0] for c in counts)
    point_lines = [ln for ln in lines if re.match(r"^  seed-[12]: \[\s*\d+%\] evals \d+  iter \d+/25  best [-0-9.e]+  ", ln)]
    assert point_lines, lines  # each running point had its own line
    # every tick lists exactly the points it counts as running
    for i, ln in enumerate(lines):
        m = re.match(r"^points \d+/2 done, (\d+) running", ln)
        if m:
            j = i
            while j > 0 and lines[j - 1].startswith("  seed-") and not lines[j - 1].startswith("  done"):
                j -= 1
            assert i - j == int(m.group(1)), lines[j:i + 1]
    assert "sw: 2 points (2 run, 0 skipped)" in done.stdout


# -- init ----------------------------------------------------------------------------------------
SHIPPED_FILLED = {"ejector": CONFIGS / "ejector-torque.yaml", "hunt": CONFIGS / "hunt.yaml", "rpr3": CONFIGS / "rpr3.yaml"}


@pytest.mark.parametrize("optimizer", sorted(OPTIMIZERS))
@pytest.mark.parametrize("mechanism", sorted(SHIPPED_FILLED))
def test_init_for_each_shipped_mechanism_validates_as_written_and_is_complete(tmp_path, mechanism, optimizer):
    cls = MECHANISMS[mechanism]
    path = tmp_path / "study.yaml"
    res = runner.invoke(app, ["init", mechanism, "--optimizer", optimizer, "--out", str(path)])
    if getattr(OPTIMIZERS[optimizer], "multi_objective", False) and len(cls.objectives) < 2:
        # a multi-objective optimiser needs two objectives: one line naming the option, nothing written
        assert res.exit_code == 2 and "--optimizer" in res.output and not path.exists(), res.output
        return
    assert res.exit_code == 0, res.output
    names = [p.name for p in cls.parameters]
    # the shipped mechanisms declare default bounds and G: the file validates as written
    val = runner.invoke(app, ["validate", str(path)])
    assert val.exit_code == 0 and ": ok (" in val.stdout, val.output
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    # … and they are those of the shipped study (Table II for the Hunt platform)
    ref = yaml.safe_load(SHIPPED_FILLED[mechanism].read_text(encoding="utf-8"))
    assert {n: (b["lower"], b["upper"]) for n, b in data["parameters"].items()} == \
        {n: (b["lower"], b["upper"]) for n, b in ref["parameters"].items()}
    assert data["penalty"]["G"] == ref["penalty"]["G"]
    # every option is written with its default: the mechanism's, the penalty's ε, the optimiser's, the stopping tests
    assert data["mechanism"]["options"] == cls.default_options
    assert data["penalty"]["eps"] == {t.name: t.default for t in cls.thresholds}
    opt_cls = OPTIMIZERS[optimizer]
    assert set(data["optimizer"]) == {"name"} | set(opt_cls.Options.model_fields) | set(Termination.model_fields)
    assert {k: data["optimizer"][k] for k in opt_cls.Options.model_fields} == opt_cls.Options().model_dump()
    assert all(data["parameters"][n]["unit"] == p.unit for n, p in zip(names, cls.parameters))


def test_init_without_default_bounds_lists_exactly_the_fields_to_fill(tmp_path):
    """A mechanism that declares no default bounds or G: validate names every placeholder and nothing else."""
    plugin = tmp_path / "bare.py"
    plugin.write_text(
        "import numpy as np\nfrom penalopt.mechanisms import LoopMechanism, Objective, Parameter\n"
        "class Bare(LoopMechanism):\n    name = 'bare'\n    parameters = (Parameter('a', 'm'), Parameter('b', 'm'))\n"
        "    objectives = {'s': Objective('s', 'min', 'm')}\n    n_dependent = 1\n"
        "    def inputs(self): return np.zeros(1)\n    def initial_guess(self, p): return np.ones((len(p), 1))\n"
        "    def residual(self, p, u, v): return v - p[:, :1]\n"
        "    def objective_value(self, name, p, c): return p.sum(axis=1)\n")
    path = tmp_path / "study.yaml"
    res = runner.invoke(app, ["init", "Bare", "--file", str(plugin), "--out", str(path)])
    assert res.exit_code == 0, res.output
    val = runner.invoke(app, ["validate", str(path)])
    assert val.exit_code == 2 and val.stdout == ""
    line = val.stderr.strip()
    assert "\n" not in line and line.startswith(f"penalopt: error: {path}: ")
    listed = set(line.split(": ")[-1].split(", "))
    assert listed == {f"parameters.{n}.{k}" for n in "ab" for k in ("lower", "upper")} | {f"penalty.G.{n}" for n in "ab"}


DISK_PLUGIN = """
import numpy as np
from pydantic import Field

from penalopt.mechanisms import Mechanism, MechanismOptions, MechanismResult, Objective, Parameter, Threshold


class DiskOptions(MechanismOptions):
    scale: float = Field(2.0, gt=0, description="multiplies the area")


class Disk(Mechanism):
    name = "disk"
    description = "a disk whose area is maximised under a radius cap"
    parameters = (Parameter("r", "m", "radius"),)
    objectives = {"area": Objective("area", "max", "m²", "scale · π r²")}
    thresholds = (Threshold("r_max", "m", 1.0, "largest radius that assembles"),)
    reasons = {"radius_above_cap": "the radius is above r_max ({where})"}
    Options = DiskOptions
    default_bounds = {"r": (0.1, 2.0)}
    default_reference = {"r": 0.5}

    def evaluate(self, designs, need_value=True):
        r = np.asarray(designs, float)[:, 0]
        res = MechanismResult.empty(r.size)
        res.feasible = r <= self.eps["r_max"]
        area = float(self.options["scale"]) * np.pi * r**2
        res.raw_value = area
        res.value = np.where(res.feasible, area, np.nan)
        res.reason = np.where(res.feasible, "", "radius_above_cap@r").astype(object)
        res.conditioning = self.eps["r_max"] - r
        return res
"""


def test_init_for_a_plugin_file_with_defaults_validates_and_runs_as_written(tmp_path, monkeypatch):
    """A plug-in mechanism (a file beside the study) offering default bounds and G: nothing to fill."""
    (tmp_path / "mech").mkdir()
    (tmp_path / "mech" / "disk.py").write_text(DISK_PLUGIN, encoding="utf-8")
    (tmp_path / "studies").mkdir()
    monkeypatch.chdir(tmp_path)
    path = Path("studies") / "disk.yaml"
    res = runner.invoke(app, ["init", "Disk", "--file", "mech/disk.py", "--out", str(path)])
    assert res.exit_code == 0, res.output
    text = path.read_text(encoding="utf-8")
    assert FILL not in text and "multiplies the area; > 0" in text  # options come from the Options model
    assert yaml.safe_load(text)["mechanism"]["file"] == "../mech/disk.py"  # relative to the study file
    ok = runner.invoke(app, ["validate", str(path)])
    assert ok.exit_code == 0, ok.output
    assert "f(G) = 1.5708 m²" in ok.stdout  # 2 π 0.5²
    run = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "run"), "-q",
                              "--set", "optimizer.max_evaluations=200"])
    assert run.exit_code == 0, run.output
    best = read_summary(tmp_path / "run")["best"]
    assert best["design"]["r"] == pytest.approx(1.0, abs=1e-3)  # the cap: area grows with r up to r_max = 1
    assert best["value"] == pytest.approx(2 * np.pi, rel=2e-3)


def test_init_refuses_unknown_names_and_existing_files(tmp_path):
    res = runner.invoke(app, ["init", "hnut", "--out", str(tmp_path / "a.yaml")])
    assert res.exit_code == 2 and "MECHANISM: unknown mechanism 'hnut' (did you mean 'hunt'?)" in res.stderr
    res = runner.invoke(app, ["init", "hunt", "--optimizer", "gaa", "--out", str(tmp_path / "a.yaml")])
    assert res.exit_code == 2 and "--optimizer: unknown optimizer 'gaa'" in res.stderr
    assert not (tmp_path / "a.yaml").exists()
    (tmp_path / "b.yaml").write_text("mine")
    res = runner.invoke(app, ["init", "ejector", "--out", str(tmp_path / "b.yaml")])
    assert res.exit_code == 2 and "--force" in res.stderr and (tmp_path / "b.yaml").read_text() == "mine"
    res = runner.invoke(app, ["init", "ejector", "--out", "-"])
    assert res.exit_code == 0 and yaml.safe_load(res.stdout)["mechanism"]["name"] == "ejector"


# -- show and report ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def two_runs(tmp_path_factory) -> list[Path]:
    root = tmp_path_factory.mktemp("runs")
    out = []
    for config, extra in (("ejector-torque.yaml", ["optimizer.max_evaluations=80"]),
                          ("hunt.yaml", ["optimizer.max_evaluations=40", "mechanism.options.grid=2",
                                         "mechanism.options.orientations_deg=[0.0]"])):
        folder = root / config.removesuffix(".yaml")
        args = ["run", str(CONFIGS / config), "--out", str(folder), "-q"]
        for e in extra:
            args += ["--set", e]
        assert runner.invoke(app, args).exit_code == 0
        out.append(folder)
    return out


def test_show_prints_what_the_summary_holds(two_runs):
    res = runner.invoke(app, ["show", *map(str, two_runs)])
    assert res.exit_code == 0, res.output
    text = res.stdout
    for folder in two_runs:
        s = read_summary(folder)
        unit = s["objective"]["unit"]
        assert f"{s['best']['value']:.6g} {unit} (feasible)" in text
        assert f"{s['reference']['value']:.6g} {unit}" in text
        assert f"{s['evaluations_to_best']} of {s['n_evaluations']}" in text
        assert s["status"] in text and s["stop_reason"] in text
        for name, value in s["best"]["design"].items():
            assert re.search(rf"\b{re.escape(name)}\s+{re.escape(s['units'][name])}\s+{re.escape(f'{value:.6g}')}\s", text), name
        for code, count in s["outcomes"].items():
            assert re.search(rf"{code}\s+{count}\s", text), code
    as_json = runner.invoke(app, ["show", "--json", *map(str, two_runs)])
    assert json.loads(as_json.stdout) == [read_summary(f) for f in two_runs]
    bad = runner.invoke(app, ["show", str(two_runs[0] / "nothing")])
    assert bad.exit_code == 2 and "no such folder" in bad.stderr


@pytest.mark.slow
def test_report_is_one_page_whose_figures_load_in_a_headless_browser(two_runs, tmp_path):
    """About 10 s: the report's figures (a slice evaluates 121 designs per run) and two Chromium starts."""
    page = tmp_path / "report.html"
    res = runner.invoke(app, ["report", *map(str, two_runs), "--out", str(page)])
    assert res.exit_code == 0, res.output
    text = page.read_text(encoding="utf-8")
    # self-contained: every image is a data URI, nothing is fetched
    srcs = re.findall(r'<img src="([^"]+)"', text)
    assert len(srcs) == 1 + 2 * len(two_runs)  # convergence, then design and slice per run
    assert all(s.startswith("data:image/png;base64,") for s in srcs)
    assert not re.search(r'(src|href)="(?!data:)', text)
    widths = data_uri_widths(text)
    for folder in two_runs:  # the same tables as `show`
        s = read_summary(folder)
        assert f"{s['best']['value']:.6g} {s['objective']['unit']} (feasible)" in text
    browser = chromium()
    if browser is None:
        pytest.skip(SKIP_REASON)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    shot = ARTIFACTS / "report.png"
    shot.unlink(missing_ok=True)
    base = [browser, *HEADLESS, f"--user-data-dir={tmp_path / 'profile'}"]
    done = subprocess.run(base + ["--window-size=1280,4000", f"--screenshot={shot}", page.as_uri()],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and shot.is_file(), done.stderr[-2000:]
    shutil.copy(page, ARTIFACTS / "report.html")
    # the page again, with a probe that lists each image's decoded size once the page has loaded
    images, _ = rendered(browser, text, tmp_path)
    assert [i["width"] for i in images] == widths  # each image decoded, at the size its PNG header states
    assert all(i["complete"] and i["height"] > 100 for i in images)


# -- shell completion -----------------------------------------------------------------------------
def _complete(words: str, cword: int) -> set[str]:
    env = {"_PENALOPT_COMPLETE": "complete_bash", "COMP_WORDS": words, "COMP_CWORD": str(cword)}
    res = runner.invoke(app, [], prog_name="penalopt", env=env)
    assert res.exit_code == 0, res.output
    return set(res.stdout.split())


def test_shell_completion_completes_commands_mechanisms_and_optimizers():
    # the installed script answers the shell's completion protocol ...
    env = _env()
    env.update(_PENALOPT_COMPLETE="complete_bash", COMP_WORDS="penalopt in", COMP_CWORD="1")
    done = subprocess.run([str(Path(sys.executable).parent / "penalopt")], env=env, capture_output=True, text=True,
                          timeout=60)
    assert set(done.stdout.split()) == {"init"}, (done.stdout, done.stderr)
    # ... and completes names from the registries
    assert _complete("penalopt init h", 2) == {"hunt", "hunt-workspace"}
    assert _complete("penalopt init hunt --optimizer ", 4) == set(OPTIMIZERS.available())
    assert {"run", "show", "report", "sweep", "init"} <= _complete("penalopt ", 1)
