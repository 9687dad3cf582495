"""A short run of a shipped study, and the digest of its journal (wall times left out)."""

from __future__ import annotations

import hashlib
from pathlib import Path

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
SHIPPED = sorted(p.name for p in CONFIGS.glob("*.yaml"))
BUDGET = {"ejector": 200, "hunt": 40, "fourbar": 200, "jansen": 100, "strider": 100, "gough": 40, "rpr3": 100, "delta": 60}  # evaluations per short run


def journal_digest(folder: Path) -> str:
    """SHA-256 of evaluations.csv whole and of history.csv without its wall-time column."""
    h = hashlib.sha256()
    h.update((folder / "evaluations.csv").read_bytes())
    for line in (folder / "history.csv").read_text().splitlines():
        h.update((",".join(line.split(",")[:3]) + "\n").encode())
    return h.hexdigest()


def short_run(config: str, folder: Path, overrides: tuple[str, ...] = ()) -> str:
    from penalopt.config import load_study
    from penalopt.study import build_study, run_study

    budget = BUDGET[config.split("-")[0].removesuffix(".yaml")]
    spec = load_study(CONFIGS / config, [f"optimizer.max_evaluations={budget}", *overrides])
    run_study(build_study(spec, file=config), folder)
    return journal_digest(folder)
