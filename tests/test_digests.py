"""MACHINE-SPECIFIC REGRESSION MARKER (opt-in: `pytest -m digests`): a pinned digest of the journal of
a short run of every shipped study and seed.

These digests are not correctness checks: they say that the numbers have not moved *on the
machine they were pinned on*. Floats are written with repr, so the last bit of any value counts,
and that bit depends on the CPU (numpy's AVX-512 loops for sin/exp/log are not its AVX2 or
baseline ones; numba compiles for the host) and on the library builds: on another machine a GA
or CMA-ES trajectory drifts from the first differing bit while every value stays right. So the
pins record the machine profile (tests/machine.py) they were made on, and on any other profile
the tests skip and say so. What holds on every machine is in tests/test_cross_machine.py.

Use them as a before/after marker around a refactoring that must not move a number:

    python tests/test_digests.py --update      # pin on this machine (before)
    pytest -m digests                          # after: unchanged?

The digest covers evaluations.csv whole and history.csv without its wall-time column; the
budget is cut (max_evaluations below) so that all runs take seconds.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from machine import profile
from shortrun import SHIPPED, short_run

pytestmark = pytest.mark.digests

HERE = Path(__file__).resolve().parent
PINNED = HERE / "digests.json"


def pinned() -> dict:
    data = json.loads(PINNED.read_text())
    if data.get("machine") != profile():
        pytest.skip(f"digests pinned on {data.get('machine')}, this machine is {profile()}: "
                    "pin here first with `python tests/test_digests.py --update`")
    return data["digests"]


def test_every_shipped_config_is_pinned():
    assert sorted(pinned()) == SHIPPED


@pytest.mark.parametrize("config", SHIPPED)
def test_short_run_journal_digest_is_unchanged(tmp_path, config):
    assert short_run(config, tmp_path / "r") == pinned()[config], (
        f"the journal of a short {config} run changed on this machine; "
        "if that is meant, run `python tests/test_digests.py --update`")


if __name__ == "__main__":  # pragma: no cover - maintenance command
    import tempfile

    if sys.argv[1:] != ["--update"]:
        raise SystemExit("usage: python tests/test_digests.py --update")
    with tempfile.TemporaryDirectory() as tmp:
        digests = {c: short_run(c, Path(tmp) / c) for c in SHIPPED}
    PINNED.write_text(json.dumps({"machine": profile(), "digests": digests}, indent=2) + "\n")
    print(f"wrote {PINNED}")
