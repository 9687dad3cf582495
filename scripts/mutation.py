"""A small mutation run over the core modules: plant one bug at a time, run the fast tests that guard it.

    python scripts/mutation.py                  # 8 mutants per module, writes docs/mutation-report.md
    python scripts/mutation.py --only journal.py --limit 20 --report quick.md
    python scripts/mutation.py --list           # print the mutants without running anything

Each mutant is one hand-picked operator applied at one place of the source (see find_mutants):
comparisons flipped or loosened, arithmetic signs swapped, unary minus dropped, integer
constants moved by one, `and`/`or` and True/False swapped, `not` dropped, the two branches
of `np.where` swapped, the first two arguments of a call swapped. The repository is copied
to a scratch folder and mutated there, never in place; each mutant runs the module's test
selection (TESTS) with `pytest -x -m "not slow"` under a time limit, and a mutant is *killed*
when the tests fail or time out. Mutants known to be equivalent (no test can tell them from the
original) are listed with the reason in EQUIVALENT and left out of the score.

The run is deterministic: the same source gives the same mutants in the same order.
"""

from __future__ import annotations

import argparse
import ast
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

MODULES = [
    "penalopt/penalty.py",
    "penalopt/assembly.py",
    "penalopt/journal.py",
    "penalopt/schema.py",
    "penalopt/optimizers/base.py",
    "penalopt/optimizers/polish.py",
    "penalopt/optimizers/simplex.py",
    "penalopt/optimizers/genetic.py",
    "penalopt/optimizers/evolution.py",
]

# the parts of a module that are mutated (top-level function and class names; None: all of it).
# journal.py and schema.py: the journal and its CSV reading and writing, not the folder and file plumbing
SCOPE = {
    "penalopt/journal.py": {"Journal", "FileSink", "MemorySink", "_rewrite"},
    "penalopt/schema.py": {"complete_lines", "batches_from_rows", "_batch_from_rows", "fmt_cell", "_parse_float",
                           "evaluation_columns", "batch_rows"},
    "penalopt/penalty.py": {"PenalisedObjective", "reason_code", "describe_reason"},
}

# the fast tests that guard each module (pytest arguments, run with -x -m "not slow")
TESTS = {
    "penalopt/penalty.py": ["tests/test_penalty.py", "tests/test_option_wiring.py", "tests/test_border_search.py",
                            "tests/test_reliability.py", "-k", "penalty or assembly or border or margin or returns_nan"],
    "penalopt/assembly.py": ["tests/test_assembly.py", "tests/test_option_wiring.py", "-k", "assembly"],
    "penalopt/journal.py": ["tests/test_journal.py", "tests/test_kill_resume.py", "tests/test_reliability.py",
                            "-k", "journal or resume or disk or sink"],
    "penalopt/schema.py": ["tests/test_journal.py", "tests/test_kill_resume.py", "-k", "journal or resume or sink"],
    "penalopt/optimizers/base.py": ["tests/test_termination.py", "tests/test_option_wiring.py"],
    "penalopt/optimizers/polish.py": ["tests/test_option_wiring.py", "-k", "polish"],
    "penalopt/optimizers/simplex.py": ["tests/test_termination.py", "tests/test_option_wiring.py"],
    "penalopt/optimizers/genetic.py": ["tests/test_genetic.py", "tests/test_option_wiring.py",
                                       "tests/test_termination.py"],
    "penalopt/optimizers/evolution.py": ["tests/test_evolution.py", "tests/test_option_wiring.py",
                                         "tests/test_termination.py"],
}

# (module, line, original snippet, mutated snippet) → why no test can tell the mutant apart
EQUIVALENT: dict[tuple[str, int, str, str], str] = {
    ("penalopt/penalty.py", 86, ">", ">="):
        "metric(): where big == 0 every component of delta is 0, so delta / 1.0 is the 0.0 of the other branch",
    ("penalopt/assembly.py", 24, "True", "False"):
        "NewtonResult(frozen=True → False): nothing assigns to a NewtonResult, so freezing it changes no value",
    ("penalopt/optimizers/polish.py", 26, "or", "and"):
        "polish_best() is called only after a stop other than max_evaluations, so budget > n_evaluations and "
        "best_x is set: the early return is never taken with either operator",
    ("penalopt/optimizers/polish.py", 27, "or", "and"):
        "the same unreachable early return (see line 26)",
    ("penalopt/optimizers/simplex.py", 37, "False", "True"):
        "population_at_once is read nowhere in the package (a descriptive class attribute)",
}

COMPARE_SWAP = {ast.Lt: "<=", ast.LtE: "<", ast.Gt: ">=", ast.GtE: ">", ast.Eq: "!=", ast.NotEq: "=="}
COMPARE_TEXT = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}
BINOP_SWAP = {ast.Add: ("+", "-"), ast.Sub: ("-", "+"), ast.Mult: ("*", "/"), ast.Div: ("/", "*"),
              ast.FloorDiv: ("//", "*")}


@dataclass
class Mutant:
    module: str
    line: int
    kind: str
    start: int  # character offsets into the source
    end: int
    original: str
    replacement: str

    def key(self) -> tuple[str, int, str, str]:
        return (self.module, self.line, self.original, self.replacement)

    def apply(self, source: str) -> str:
        return source[: self.start] + self.replacement + source[self.end:]


def _offsets(source: str) -> list[int]:
    starts = [0]
    for line in source.splitlines(keepends=True):
        starts.append(starts[-1] + len(line))
    return starts


def _docstring_nodes(tree: ast.AST) -> set[int]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
                out.add(id(first.value))
    return out


def _skip(node: ast.AST, parents: dict[int, ast.AST]) -> bool:
    """Type annotations, Field(...) declarations of options, and error-message text are not mutated."""
    p = parents.get(id(node))
    while p is not None:
        if isinstance(p, (ast.AnnAssign,)) and node is not p.value and _inside(node, p.annotation):
            return True
        if isinstance(p, ast.arg) or isinstance(p, ast.JoinedStr):
            return True
        if isinstance(p, ast.Call) and isinstance(p.func, ast.Name) and p.func.id == "Field":
            return True  # option bounds: checked by pydantic, tested in test_*_options
        if isinstance(p, ast.Raise):
            return True
        if isinstance(p, ast.BinOp) and isinstance(p.op, ast.Pow):
            return True  # 10**9 as "no limit": a neighbour is no limit either
        p = parents.get(id(p))
    return False


def _inside(node, container) -> bool:
    return container is not None and any(n is node for n in ast.walk(container))


def find_mutants(module: str) -> list[Mutant]:
    source = (ROOT / module).read_text(encoding="utf-8")
    tree = ast.parse(source)
    starts = _offsets(source)
    parents: dict[int, ast.AST] = {}
    for node in ast.walk(tree):
        for child in ast.iter_child_nodes(node):
            parents[id(child)] = node
    docs = _docstring_nodes(tree)
    scope = SCOPE.get(module)
    if scope is not None:
        top = [n for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef)) and n.name in scope]
        allowed = {id(n) for t in top for n in ast.walk(t)}
    else:
        allowed = None

    def pos(lineno, col):
        return starts[lineno - 1] + col

    def seg(node):
        return pos(node.lineno, node.col_offset), pos(node.end_lineno, node.end_col_offset)

    out: list[Mutant] = []

    def add(node, kind, start, end, replacement):
        original = source[start:end]
        if original != replacement:
            out.append(Mutant(module, node.lineno, kind, start, end, original, replacement))

    for node in ast.walk(tree):
        if (allowed is not None and id(node) not in allowed) or _skip(node, parents):
            continue
        if isinstance(node, ast.Compare):
            left = node.left
            for op, right in zip(node.ops, node.comparators):
                a, b = seg(left)[1], seg(right)[0]
                between = source[a:b]
                sym = COMPARE_TEXT.get(type(op))
                if sym is not None:
                    i = between.find(sym if sym not in ("<", ">") else sym)
                    # the operator text of this comparison, located between its operands
                    for cand in (sym,):
                        j = _find_op(between, cand)
                        if j >= 0:
                            add(node, "compare", a + j, a + j + len(cand), COMPARE_SWAP[type(op)])
                            if type(op) in (ast.Lt, ast.Gt, ast.LtE, ast.GtE):
                                flipped = {ast.Lt: ">", ast.Gt: "<", ast.LtE: ">=", ast.GtE: "<="}[type(op)]
                                add(node, "compare-flip", a + j, a + j + len(cand), flipped)
                    del i
                left = right
        elif isinstance(node, ast.BinOp) and type(node.op) in BINOP_SWAP:
            sym, new = BINOP_SWAP[type(node.op)]
            a, b = seg(node.left)[1], seg(node.right)[0]
            j = _find_op(source[a:b], sym)
            if j >= 0:
                add(node, "arith", a + j, a + j + len(sym), new)
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            s, e = seg(node)
            inner = seg(node.operand)
            add(node, "sign", s, e, source[inner[0]:inner[1]])
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
            s, e = seg(node)
            inner = seg(node.operand)
            add(node, "not", s, e, source[inner[0]:inner[1]])
        elif isinstance(node, ast.BoolOp):
            sym, new = ("and", "or") if isinstance(node.op, ast.And) else ("or", "and")
            a, b = seg(node.values[0])[1], seg(node.values[1])[0]
            j = source[a:b].find(f" {sym} ")
            if j >= 0:
                add(node, "bool", a + j + 1, a + j + 1 + len(sym), new)
        elif isinstance(node, ast.Constant) and id(node) not in docs:
            s, e = seg(node)
            v = node.value
            if isinstance(v, bool):
                add(node, "bool-const", s, e, str(not v))
            elif isinstance(v, int) and abs(v) < 1000:
                add(node, "off-by-one", s, e, str(v + 1))
                if v >= 2:
                    add(node, "off-by-one", s, e, str(v - 1))
            elif isinstance(v, float) and v in (0.0, 0.5, 1.0, 2.0):
                add(node, "const", s, e, {0.0: "1.0", 0.5: "0.25", 1.0: "0.0", 2.0: "1.0"}[v])
        elif isinstance(node, ast.Call):
            name = ast.unparse(node.func)
            args = node.args
            if name == "np.where" and len(args) == 3:
                s1, e1 = seg(args[1])
                s2, e2 = seg(args[2])
                a1, a2 = source[s1:e1], source[s2:e2]
                add(node, "swap-where", s1, e2, a2 + source[e1:s2] + a1)
            elif len(args) >= 2 and name not in ("np.minimum", "np.maximum", "max", "min", "isinstance", "getattr",
                                                  "setattr", "dict", "zip", "np.array_equal", "np.allclose"):
                if all(isinstance(x, (ast.Name, ast.Attribute, ast.Subscript)) for x in args[:2]):
                    s1, e1 = seg(args[0])
                    s2, e2 = seg(args[1])
                    a1, a2 = source[s1:e1], source[s2:e2]
                    if a1 != a2:
                        add(node, "swap-args", s1, e2, a2 + source[e1:s2] + a1)
    unique = {(m.start, m.end, m.replacement): m for m in out}  # one mutant per edit
    return sorted(unique.values(), key=lambda m: (m.start, m.kind, m.replacement))


def _find_op(text: str, sym: str) -> int:
    """Index of the operator ``sym`` in the text between two operands (skipping brackets and comments)."""
    depth = 0
    i = 0
    while i < len(text):
        c = text[i]
        if c == "#":
            nl = text.find("\n", i)
            i = len(text) if nl < 0 else nl
            continue
        if c in "([{":
            depth += 1
        elif c in ")]}":
            depth -= 1
        elif depth <= 0 and text.startswith(sym, i):
            nxt = text[i + len(sym): i + len(sym) + 1]
            prev = text[i - 1: i] if i else ""
            if sym in ("<", ">") and nxt == "=":
                i += 1
                continue
            if sym in ("*", "/") and (nxt == sym or prev == sym):
                i += 1
                continue
            if sym in ("+", "-") and nxt == "=":
                i += 1
                continue
            return i
        i += 1
    return -1


def run_tests(repo: Path, tests: list[str], timeout: float) -> tuple[str, float]:
    env = {**os.environ, "PYTHONPATH": str(repo), "PYTHONDONTWRITEBYTECODE": "1"}
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-m", "not slow", "-p", "no:cacheprovider",
           "--no-header", "-o", "addopts=", *tests]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=repo, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - t0
    dt = time.perf_counter() - t0
    if proc.returncode == 0:
        return "survived", dt
    if proc.returncode == 1:
        # name the first failing test: it is the one that caught the mutant
        for line in proc.stdout.splitlines():
            if line.startswith("FAILED "):
                return "killed:" + line[len("FAILED "):].split(" - ")[0].strip(), dt
        return "killed", dt
    return f"error (exit {proc.returncode})", dt


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", help="comma-separated module file names (e.g. journal.py,simplex.py)")
    ap.add_argument("--limit", type=int, default=8, help="at most this many mutants per module, evenly spread "
                    "over the source (0: all)")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--pick", help="only the mutants at these places, e.g. penalty.py:145,journal.py:177")
    ap.add_argument("--no-baseline", action="store_true",
                    help="skip the unmutated run of each test selection (then every mutant gets --timeout)")
    ap.add_argument("--rescore", metavar="LOG[,LOG]", help="rewrite the report from the printed logs of runs (a later "
                    "log's outcome for a mutant replaces an earlier one), with the current EQUIVALENT list; runs no tests")
    ap.add_argument("--jobs", type=int, default=1, help="mutants run side by side, each in its own copy")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per mutant with --no-baseline")
    ap.add_argument("--report", default=str(ROOT / "docs" / "mutation-report.md"), help="markdown report to write")
    args = ap.parse_args(argv)
    modules = MODULES
    if args.only:
        wanted = {w.strip() for w in args.only.split(",")}
        modules = [m for m in MODULES if Path(m).name in wanted]
    plan: list[Mutant] = []
    for module in modules:
        found = find_mutants(module)
        if args.limit and len(found) > args.limit:
            step = len(found) / args.limit
            found = [found[int(i * step)] for i in range(args.limit)]
        plan += found
    if args.pick:
        places = {tuple(x.strip().split(":")) for x in args.pick.split(",")}
        plan = [m for m in plan if (Path(m.module).name, str(m.line)) in places]
    if args.rescore:
        results, replaced = read_log([Path(x) for x in args.rescore.split(",")], plan)
        shown = [a if a != args.rescore else ",".join(Path(x).name for x in args.rescore.split(","))
                 for a in (argv or sys.argv[1:])]
        write_report(Path(args.report), results, " ".join(["python", "scripts/mutation.py", *shown]), replaced)
        return 0
    if args.list:
        for m in plan:
            print(f"{m.module}:{m.line}: [{m.kind}] {m.original!r} → {m.replacement!r}")
        print(f"{len(plan)} mutants")
        return 0

    import queue
    from concurrent.futures import ThreadPoolExecutor

    scratch = Path(tempfile.mkdtemp(prefix="penalopt-mutation-"))
    repos: queue.Queue[Path] = queue.Queue()
    for k in range(max(1, args.jobs)):  # one scratch copy per job: a mutant is alone in its copy
        repo = scratch / f"repo{k}"
        shutil.copytree(ROOT, repo, ignore=shutil.ignore_patterns(".venv", ".git", "results", ".pytest_cache",
                                                                  ".hypothesis", "*.egg-info"))
        repos.put(repo)
    results = []
    try:
        baseline = {}
        for module in modules:
            key = tuple(TESTS[module])
            if args.no_baseline:
                baseline[key] = (args.timeout - 20) / 3
            elif key not in baseline:
                outcome, dt = run_tests(scratch / "repo0", TESTS[module], timeout=900)
                if outcome != "survived":
                    raise SystemExit(f"the unmutated tests fail for {module}: {outcome}")
                baseline[key] = dt
                print(f"baseline {module}: {dt:.1f} s", flush=True)

        def one(m: Mutant):
            repo = repos.get()
            path = repo / m.module
            original = path.read_text(encoding="utf-8")
            try:
                mutated = m.apply(original)
                try:
                    ast.parse(mutated)
                except SyntaxError:
                    return None
                path.write_text(mutated, encoding="utf-8")
                limit = 3 * baseline[tuple(TESTS[m.module])] + 20
                outcome, dt = run_tests(repo, TESTS[m.module], timeout=limit)
            finally:
                path.write_text(original, encoding="utf-8")
                repos.put(repo)
            equivalent = EQUIVALENT.get(m.key())
            print(f"{m.module}:{m.line} [{m.kind}] {m.original!r} → {m.replacement!r}: "
                  f"{outcome} ({dt:.1f} s){' — equivalent' if equivalent else ''}", flush=True)
            return (m, outcome, dt, equivalent)

        with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            results = [r for r in pool.map(one, plan) if r is not None]  # in plan order
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    write_report(Path(args.report), results, " ".join(["python", "scripts/mutation.py", *(argv or sys.argv[1:])]))
    return 0


LOG_LINE = re.compile(r"^(?P<module>\S+):(?P<line>\d+) \[(?P<kind>[\w-]+)\] (?P<orig>'.*'|\".*\") → "
                      r"(?P<repl>'.*'|\".*\"): (?P<outcome>.+) \((?P<dt>[\d.]+) s\)")


def read_log(logs: list[Path], plan: list[Mutant]) -> tuple[list, list]:
    """The results printed by runs, matched to the planned mutants; a later log's result for a mutant
    replaces an earlier one (a rerun with --pick after tests were added). Returns (results, replaced)."""
    by_key = {m.key(): m for m in plan}
    found: dict = {}
    replaced = []
    for log in logs:
        for line in log.read_text(encoding="utf-8").splitlines():
            hit = LOG_LINE.match(line)
            if not hit:
                continue
            outcome = hit["outcome"].split(" — ")[0]
            key = (hit["module"], int(hit["line"]), ast.literal_eval(hit["orig"]), ast.literal_eval(hit["repl"]))
            m = by_key.get(key)
            if m is None:
                raise SystemExit(f"{log}: {line!r} is not a mutant of the current source")
            if key in found and found[key][1] == "survived":
                replaced.append((m, found[key][1], outcome))
            found[key] = (m, outcome, float(hit["dt"]), EQUIVALENT.get(key))
    order = {m.key(): i for i, m in enumerate(plan)}
    return sorted(found.values(), key=lambda r: order[r[0].key()]), replaced


def write_report(path: Path, results, command: str, replaced=()) -> None:
    lines = ["# Mutation run", "", f"Command: `{command}` (written by it; do not edit by hand).", "",
             "| module | mutants | killed | survived | equivalent | score (killed / non-equivalent) |",
             "|---|---|---|---|---|---|"]
    total = {"n": 0, "k": 0, "s": 0, "e": 0}
    for module in MODULES:
        rows = [r for r in results if r[0].module == module]
        if not rows:
            continue
        e = sum(1 for r in rows if r[3])
        k = sum(1 for r in rows if not r[3] and r[1] != "survived")
        s = sum(1 for r in rows if not r[3] and r[1] == "survived")
        total["n"] += len(rows)
        total["k"] += k
        total["s"] += s
        total["e"] += e
        lines.append(f"| {module} | {len(rows)} | {k} | {s} | {e} | {100 * k / max(1, k + s):.1f} % |")
    k, s = total["k"], total["s"]
    lines.append(f"| **all** | {total['n']} | {k} | {s} | {total['e']} | **{100 * k / max(1, k + s):.1f} %** |")
    if replaced:
        first = k - len(replaced)
        lines += ["", f"First pass, before the survivors got their tests: {first} of {k + s} non-equivalent mutants "
                      f"killed ({100 * first / max(1, k + s):.1f} %). The score above counts the rerun of the survivors."]
    lines += ["", "## Survivors", ""]
    for m, outcome, _dt, eq in results:
        if outcome == "survived" and not eq:
            lines.append(f"- `{m.module}:{m.line}` [{m.kind}] `{m.original}` → `{m.replacement}`")
    if replaced:
        lines += ["", "## Rerun after tests were added (first outcome → last)", ""]
        for m, first, last in replaced:
            lines.append(f"- `{m.module}:{m.line}` [{m.kind}] `{m.original}` → `{m.replacement}`: {first} → {last}")
    lines += ["", "## Equivalent mutants (not scored)", ""]
    for m, outcome, _dt, eq in results:
        if eq:
            lines.append(f"- `{m.module}:{m.line}` [{m.kind}] `{m.original}` → `{m.replacement}` ({outcome}): {eq}")
    lines += ["", "## Which test killed each mutant", "", "| mutant | outcome |", "|---|---|"]
    for m, outcome, dt, eq in results:
        if outcome != "survived":
            lines.append(f"| `{m.module}:{m.line}` `{m.original}` → `{m.replacement}` | {outcome} ({dt:.0f} s) |")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {path}")


if __name__ == "__main__":
    raise SystemExit(main())
