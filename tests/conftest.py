"""Shared pieces of the test suite: the markers, the CPU guard's check, paths, and the designs the paper names."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
CONFIGS = REPO / "configs"

# Ejector, Table I (cm).
EJECTOR_G = np.array([-2.0, 12.0, 12.0])  # the paper's start point, used as G in the shipped configs
EJECTOR_TORQUE_OPT = np.array([-1.46, 7.04, 9.57])
EJECTOR_VELOCITY_OPT = np.array([-3.08, 6.58, 8.21])
# the bounds of configs/ejector-*.yaml (the paper gives none)
EJECTOR_LOWER = np.array([-10.0, 0.0, 2.0])
EJECTOR_UPPER = np.array([10.0, 20.0, 20.0])

# Hunt platform, Table II: (zc, LI, LS, RB, RP, H, alpha, beta, psi, LC).
HUNT_G = np.array([300.0, 200.0, 200.0, 100.0, 100.0, 50.0, 10.0, 10.0, 10.0, 1e-2])
HUNT_OPT = np.array([263.6, 220.4, 300.0, 50.0, 163.5, 10.0, 0.0, 8.0, 5.0, 6.1e-3])
HUNT_LOWER = np.array([100.0, 50.0, 50.0, 50.0, 50.0, 10.0, 0.0, 0.0, 5.0, 1e-10])
HUNT_UPPER = np.array([500.0, 300.0, 300.0, 200.0, 200.0, 100.0, 20.0, 50.0, 50.0, 1.0])


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        "slow: takes more than ~20 s; still runs by default (deselect with -m 'not slow')",
    )
    config.addinivalue_line(
        "markers",
        "digests: bit-for-bit journal digests, valid on the machine they were pinned on; not run by default "
        "(pytest -m digests)",
    )
    config.addinivalue_line("markers", "e2e: runs a study, the command line or a child process (set by conftest)")
    config.addinivalue_line("markers", "unit: calls functions and classes in-process, no study run (set by conftest)")
    from machine import check_guard

    problem = check_guard()
    if problem is not None:  # a guard run that does not restrict the CPU would pass for the wrong reason
        raise pytest.UsageError(f"CPU guard requested (PENALOPT_CPU_GUARD=1) but not in force: {problem}")


# what makes a test end-to-end: it runs a study, the command line or another process
_E2E_CALLS = ("run_study(", "runner.invoke(", "subprocess.", "_run_main(", "short_run(", "Popen(", "run_cli(")


def _runs_something(src: str, helpers: set[str]) -> bool:
    return any(c in src for c in _E2E_CALLS) or any(f"{h}(" in src for h in helpers)


def _e2e_helpers(module) -> set[str]:
    """The module's own functions and fixtures that run a study, the CLI or a process (to a depth of three calls)."""
    import inspect

    sources = {}
    for name, obj in vars(module).items():
        fn = getattr(obj, "__wrapped__", obj)
        if inspect.isfunction(fn) and fn.__module__ == module.__name__ and not name.startswith("test_"):
            try:
                sources[name] = inspect.getsource(fn)
            except (OSError, TypeError):
                pass
    helpers: set[str] = set()
    for _ in range(3):
        helpers |= {n for n, src in sources.items() if _runs_something(src, helpers)}
    return helpers


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark every test ``e2e`` or ``unit`` from its source, its fixtures and the helpers of its module
    it calls, so that ``pytest -m unit`` runs the in-process tests alone (docs/testing.md)."""
    import inspect

    helpers: dict[str, set[str]] = {}
    for item in items:
        fn, module = getattr(item, "function", None), getattr(item, "module", None)
        if fn is None or module is None:
            item.add_marker("unit")
            continue
        if module.__name__ not in helpers:
            helpers[module.__name__] = _e2e_helpers(module)
        try:
            src = inspect.getsource(fn)
        except (OSError, TypeError):
            src = ""
        fixtures = set(getattr(item, "fixturenames", ())) & helpers[module.__name__]
        item.add_marker("e2e" if fixtures or _runs_something(src, helpers[module.__name__]) else "unit")


def pytest_report_header(config: pytest.Config) -> str:
    from machine import profile

    p = profile()
    return (f"penalopt machine profile: numpy {p['numpy']} dispatching {p['numpy_dispatch'] or 'baseline only'}, "
            f"numba {p['numba']} compiling for {p['numba_cpu']}")


@pytest.fixture(scope="session")
def configs_dir() -> Path:
    return CONFIGS


def study_with(tmp_path: Path, changes: dict, base: str = "ejector-torque.yaml", name: str = "s.yaml") -> Path:
    """A study file in ``tmp_path``: configs/``base`` with ``changes`` ({"penalty.slope": 50, …}) applied."""
    import yaml

    data = yaml.safe_load((CONFIGS / base).read_text(encoding="utf-8"))
    for key, value in changes.items():
        node = data
        *head, last = key.split(".")
        for part in head:
            node = node[part]
        node[last] = value
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, allow_unicode=True), encoding="utf-8")
    return path


def md_tables(text: str) -> list[list[list[str]]]:
    """The markdown tables of ``text`` as lists of rows of cells (separator rows dropped)."""
    tables, current = [], []
    for line in text.splitlines():
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if not all(set(c) <= set(":-") for c in cells):
                current.append(cells)
        elif current:
            tables.append(current)
            current = []
    if current:
        tables.append(current)
    return tables
