"""The command line starts without the heavy libraries; the registries name what they load later.

`penalopt --help`, shell completion and a study file's schema check must not wait for scipy,
numba, pandas, cma or matplotlib (seconds of imports): those are imported where a command
builds a mechanism or runs an optimiser. Each check runs in a fresh interpreter, since this
test process has imported everything already. No timings here (benchmarks/run.py --only startup).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from conftest import REPO, study_with
from penalopt.registry import BUILT_IN

HEAVY = ("scipy", "pandas", "numba", "cma", "matplotlib", "dask")
SCRIPT = Path(sys.executable).parent / "penalopt"


def _env(**extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PENALOPT_PROGRESS_EVERY", None)
    env.update(COLUMNS="160", **extra)
    return env


def _fresh(code: str, **env: str) -> dict:
    """Run ``code`` in a new interpreter; it leaves a dict in ``out``, printed as the last line of JSON
    together with the heavy libraries it found in sys.modules."""
    prologue = "import json, sys\nout = {}\n"
    epilogue = (f"\nout['heavy'] = sorted(m for m in {HEAVY!r} if m in sys.modules)\n"
                "sys.__stdout__.write('\\n' + json.dumps(out) + '\\n')\n")
    done = subprocess.run([sys.executable, "-c", prologue + textwrap.dedent(code) + epilogue], cwd=REPO,
                          env=_env(**env), capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def _run_main(argv: list[str]) -> str:
    """Code that runs the CLI's main() in-process with ``argv``, keeping its exit code and stderr."""
    return textwrap.dedent(f"""
    import contextlib, io
    from penalopt_cli.app import main
    sys.argv = {["penalopt", *argv]!r}
    err, std = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
        try:
            main()
            out['code'] = 0
        except SystemExit as exc:
            out['code'] = exc.code
    out['stderr'], out['stdout'] = err.getvalue(), std.getvalue()
    """)


def test_importing_the_cli_and_the_config_loads_no_heavy_library():
    out = _fresh("""
    import penalopt_cli.app
    out['app'] = sorted(m for m in sys.modules if m.split('.')[0] in ('scipy', 'pandas', 'numba', 'cma'))
    import penalopt.config  # what `penalopt validate` imports first: the schema, without numpy
    out['numpy'] = 'numpy' in sys.modules
    import penalopt.mechanisms, penalopt.optimizers
    """)
    assert out["app"] == [] and not out["numpy"] and out["heavy"] == []


def test_installed_script_help_imports_no_heavy_library():
    # PYTHONPROFILEIMPORTTIME: the interpreter lists every module it imports on stderr,
    # which is how the installed script's imports are seen from outside
    done = subprocess.run([str(SCRIPT), "--help"], env=_env(PYTHONPROFILEIMPORTTIME="1"), capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0 and "validate" in done.stdout, done.stderr[-2000:]
    imported = {line.rsplit("|", 1)[-1].strip() for line in done.stderr.splitlines() if line.startswith("import time:")}
    assert "penalopt_cli.app" in imported  # the listing is there at all
    assert sorted(m for m in imported if m.split(".")[0] in HEAVY) == []


def test_help_and_shell_completion_load_no_heavy_library():
    # not even numpy: these answer every Tab of the shell
    lean = "out['numpy'] = 'numpy' in sys.modules\n"
    out = _fresh(_run_main(["--help"]) + lean)
    assert out["code"] == 0 and "sweep" in out["stdout"] and out["heavy"] == [] and not out["numpy"]
    # bash completion of a mechanism name and of optimiser names: answered from the registries' names
    out = _fresh(_run_main([]) + lean, _PENALOPT_COMPLETE="complete_bash", COMP_WORDS="penalopt init h",
                 COMP_CWORD="2")
    assert out["stdout"].split() == ["hunt", "hunt-workspace"] and out["heavy"] == [] and not out["numpy"]
    out = _fresh(_run_main([]) + lean, _PENALOPT_COMPLETE="complete_bash",
                 COMP_WORDS="penalopt init hunt --optimizer ", COMP_CWORD="4")
    assert set(out["stdout"].split()) == {"simplex", "ga", "es", "cma", "de", "lbfgsb", "bfgs", "nsga2", "smsemoa"}
    assert out["heavy"] == [] and not out["numpy"]


def test_validate_reports_schema_errors_before_loading_a_mechanism(tmp_path):
    # a schema error: the field and its allowed values, exit 2, nothing heavy imported
    path = study_with(tmp_path, {"penalty.extension": "linaer"})
    out = _fresh(_run_main(["validate", str(path)]) + "out['numpy'] = 'numpy' in sys.modules\n")
    assert out["code"] == 2
    assert f"{path}: penalty.extension:" in out["stderr"]
    assert "'linear' or 'discontinuous'" in out["stderr"] and "(got 'linaer')" in out["stderr"]
    assert out["heavy"] == [] and not out["numpy"]
    # an unknown mechanism: the registry lists its names without importing the mechanisms
    path = study_with(tmp_path, {"mechanism.name": "hnut"})
    out = _fresh(_run_main(["validate", str(path)]))
    assert out["code"] == 2 and out["heavy"] == []
    assert f"{path}: mechanism.name: unknown mechanism 'hnut' (did you mean 'hunt'?)" in out["stderr"]
    listed = out["stderr"].split("available: ")[1].split(" (or ")[0].split(", ")
    assert listed == sorted(BUILT_IN["penalopt.mechanisms"])  # every built-in name, in order


def test_validate_still_names_an_unknown_optimizer_and_builds_a_good_study(tmp_path):
    path = study_with(tmp_path, {"optimizer.name": "cmaa"})
    out = _fresh(_run_main(["validate", str(path)]))
    assert out["code"] == 2
    assert f"{path}: optimizer.name: unknown optimizer 'cmaa' (did you mean 'cma'?)" in out["stderr"]
    assert "available: bfgs, cma, de, es, ga, lbfgsb, nsga2, simplex, smsemoa" in out["stderr"]
    # a good study: the mechanism and the optimiser named are loaded when the study is built
    out = _fresh(_run_main(["validate", str(study_with(tmp_path, {}))]))
    assert out["code"] == 0 and ": ok (ejector/max_torque" in out["stdout"], out["stderr"]
    assert "numba" in out["heavy"] and "scipy" in out["heavy"]


@pytest.mark.parametrize("package, registry", [("penalopt.mechanisms", "MECHANISMS"), ("penalopt.optimizers", "OPTIMIZERS")])
def test_every_built_in_class_is_declared_under_its_own_name(package, registry):
    """A module that defines a mechanism or optimiser but is missing from its registry's
    declarations would never be found by name: list the names first (in a fresh interpreter,
    before any such module is imported), then import every module and compare."""
    out = _fresh(f"""
    import importlib, pkgutil
    pkg = importlib.import_module({package!r})
    registry = pkg.{registry}
    out['names'] = sorted(registry)
    defined = {{}}
    for info in pkgutil.iter_modules(pkg.__path__):
        module = importlib.import_module(pkg.__name__ + '.' + info.name)
        for obj in vars(module).values():
            if isinstance(obj, type) and obj.__module__ == module.__name__ and obj.__dict__.get('name'):
                defined[obj.name] = obj
    out['defined'] = sorted(defined)
    out['resolved'] = sorted(n for n, cls in defined.items()
                             if registry[n] is cls and registry.resolve(n) is cls and registry.reference(cls) == n)
    """)
    assert out["defined"] and out["names"] == out["defined"] == out["resolved"]


def test_a_plug_in_cannot_take_a_declared_name():
    from penalopt.optimizers import OPTIMIZERS

    class Impostor:
        name = "cma"

    with pytest.raises(ValueError, match="registered twice"):
        OPTIMIZERS.register(Impostor)
