"""The cost model's per-pose stage times of several git revisions, side by side in one run.

    python benchmarks/compare_revisions.py b2d5a45 HEAD             # two commits
    python benchmarks/compare_revisions.py main WORKTREE --rounds 5  # WORKTREE: uncommitted files

Each revision is exported (``git archive``) into a temporary folder, given this checkout's
benchmarks/cost_model.py (the same measurement for all), and timed by its ``stage_times`` in
a fresh interpreter with one numba thread (CPU time per pose and thread); the revisions take
turns, round after round, so that all see the same load, and the medians over rounds are
printed. The first round of each revision compiles its kernels (numba's cache starts empty).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
STAGES = ("closed_form", "newton", "value", "eig")
CHILD = ("import json, sys; sys.path.insert(0, sys.argv[1]); "
         "from benchmarks.cost_model import stage_times; print(json.dumps(stage_times(5)))")


def export(rev: str, folder: Path) -> None:
    if rev == "WORKTREE":
        shutil.copytree(REPO, folder, ignore=shutil.ignore_patterns(".git", ".venv", "__pycache__", "results"))
        return
    archive = subprocess.run(["git", "-C", str(REPO), "archive", rev], check=True, capture_output=True).stdout
    folder.mkdir()
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    shutil.copy(REPO / "benchmarks" / "cost_model.py", folder / "benchmarks" / "cost_model.py")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("revisions", nargs="+", help="git revisions, or WORKTREE for this checkout's files")
    parser.add_argument("--rounds", type=int, default=3, help="rounds of all revisions (default 3)")
    args = parser.parse_args(argv)
    results: dict[str, list[dict]] = {rev: [] for rev in args.revisions}
    with tempfile.TemporaryDirectory(prefix="penalopt-revs-") as tmp:
        trees = {}
        for k, rev in enumerate(args.revisions):
            trees[rev] = Path(tmp) / f"rev{k}"
            export(rev, trees[rev])
        for _ in range(args.rounds):
            for rev, tree in trees.items():
                env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_NUM_THREADS="1")
                out = subprocess.run([sys.executable, "-c", CHILD, str(tree)], env=env, cwd=tree,
                                     capture_output=True, text=True)
                if out.returncode:
                    print(f"{rev}: failed\n{out.stderr[-2000:]}", file=sys.stderr)
                    return 1
                results[rev].append(json.loads(out.stdout.strip().splitlines()[-1]))
    with open("/proc/loadavg", encoding="utf-8") as fh:
        load = " / ".join(fh.read().split()[:3])
    print(f"µs per pose and thread, medians of {args.rounds} rounds (load at end {load}):")
    print(f"{'revision':>12} " + " ".join(f"{s:>12}" for s in STAGES) + "  updates/pose")
    for rev, rounds in results.items():
        med = [statistics.median(r[s] for r in rounds) * 1e6 for s in STAGES]
        print(f"{rev:>12} " + " ".join(f"{m:12.3f}" for m in med) + f"  {rounds[0]['updates_per_pose']:12.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
