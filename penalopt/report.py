"""What a finished run says, as tables (``penalopt show``) and as one HTML page (``penalopt report``).

Both read only the run folders (through runfolder.read_runs, and for the figures
history.csv and study.yaml through plots). The tables are plain
data (``Table``): the terminal and the HTML page render the same ones.
"""

from __future__ import annotations

import base64
import html
import math
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

from .errors import ConfigError, OutputError
from .formatting import fmt_number, fmt_seconds
from .mechanisms import MECHANISMS, describe_reason
from .runfolder import Run, as_number, parameter_names, read_runs


@dataclass
class Table:
    title: str
    columns: list[str]
    rows: list[list[str]]
    numeric: list[bool] = field(default_factory=list)  # right-aligned columns

    def __post_init__(self):
        if not self.numeric:
            self.numeric = [False] * len(self.columns)


def _num(x: Any, digits: int = 6) -> str:
    value = as_number(x)
    return fmt_number(value, digits) if math.isfinite(value) else "—"


def _int(x: Any) -> str:
    value = as_number(x)
    return f"{int(value):,}".replace(",", " ") if math.isfinite(value) else "—"


def reason_meaning(code: str, mechanism: str = "") -> str:
    """What an outcome code means, without the place it happened (the mechanism's own texts where it is registered)."""
    if code == "feasible":
        return "the loops close and every test holds"
    own = getattr(MECHANISMS.get(mechanism), "reasons", None) or {}
    text = describe_reason(f"{code}@{{where}}", own)
    text = re.sub(r"\s*\(\{where\}\)|\s*at \{where\}|\s*\{where\}", "", text)
    return "" if text == f"{code}@{{where}}" else text


def run_tables(summary: dict[str, Any], label: str = "") -> list[Table]:
    """The run, its best design (and its best feasible one) beside G, and its outcomes by reason."""
    obj = summary["objective"]
    unit = obj.get("unit", "")
    best = summary.get("best") or {}
    # summaries written before best_feasible was recorded lack the key: no row, no column
    has_feasible = "best_feasible" in summary
    feasible = summary.get("best_feasible") or {}
    ref = summary.get("reference") or {}
    units = summary.get("units") or {}
    sense = "maximised" if obj.get("sense") == "max" else "minimised"
    status = str(summary.get("status"))
    if summary.get("error"):
        status += f" ({summary['error']})"
    n = as_number(summary.get("n_evaluations"))
    to_best = as_number(summary.get("evaluations_to_best"))
    run_rows = [
        ["study", str(summary.get("study"))],
        ["mechanism", f"{summary.get('mechanism')}, {obj.get('name')} ({sense}, {unit})"],
        ["optimizer", f"{summary.get('optimizer')}, seed {summary.get('seed')}"],
        ["status", status],
        ["stop reason", str(summary.get("stop_reason"))],
        ["best value", f"{_num(best.get('value'))} {unit} ({'feasible' if best.get('feasible') else 'INFEASIBLE'})"],
        *([["best feasible", _best_feasible_text(summary.get("best_feasible"), unit)]] if has_feasible else []),
        ["f(G)", f"{_num(ref.get('value'))} {unit}"],
        ["evaluations to best", f"{_int(to_best)} of {_int(n)}" + (f" ({100 * to_best / n:.0f} %)" if n > 0 and math.isfinite(to_best) else "")],
        ["iterations", _int(summary.get("n_iterations")) + (f", best at {best.get('iteration')}" if best.get("iteration") else "")],
        ["model calls", _int(summary.get("model_calls"))],
        ["wall time", fmt_seconds(summary.get("wall_time_s")) + (" (resumed)" if summary.get("resumed") else "")],
    ]
    if label:
        run_rows.insert(0, ["run", label])
    names = parameter_names(summary)
    bounds = (summary.get("settings") or {}).get("parameters") or {}
    design_rows = []
    for name in names:
        b = bounds.get(name) or {}
        design_rows.append([name, units.get(name, ""), _num((best.get("design") or {}).get(name)),
                            *([_num((feasible.get("design") or {}).get(name))] if has_feasible else []),
                            _num((ref.get("design") or {}).get(name)), _num(b.get("lower")), _num(b.get("upper"))])
    design_rows.append([obj.get("name", ""), unit, _num(best.get("value")),
                        *([_num(feasible.get("value"))] if has_feasible else []), _num(ref.get("value")), "", ""])
    design_columns = ["parameter", "unit", "best", *(["best feasible"] if has_feasible else []), "G", "lower", "upper"]
    design_table = Table("best design", design_columns, design_rows,
                         [False, False] + [True] * (len(design_columns) - 2))
    if "front" in summary:  # several objectives: the front's ends beside G, f(G) per objective
        design_table = _ends_table(summary, names, bounds)
        values = summary.get("reference_values") or {}
        ounits = {o["name"]: o.get("unit", "") for o in summary.get("objectives") or []}
        run_rows[[r[0] for r in run_rows].index("f(G)")][1] = ", ".join(f"{_num(v)} {ounits.get(k, '')}"
                                                                        for k, v in values.items())
    outcomes = summary.get("outcomes") or {}
    total = sum(int(v) for v in outcomes.values()) or 1
    outcome_rows = [[code, _int(count), f"{100 * int(count) / total:.1f} %", reason_meaning(code, str(summary.get("mechanism")))]
                    for code, count in sorted(outcomes.items(), key=lambda kv: (kv[0] != "feasible", -int(kv[1])))]
    return [
        Table("run", ["", ""], run_rows),
        design_table,
        Table("outcomes", ["outcome", "evaluations", "share", "meaning"], outcome_rows, [False, True, True, False]),
    ]


def _best_feasible_text(record: dict[str, Any] | None, unit: str) -> str:
    """The best feasible design's value and its evaluation (the ``evaluation`` of evaluations.csv), or that there is none."""
    if not record:
        return "none: no feasible design was evaluated"
    return f"{_num(record.get('value'))} {unit} (evaluation {_int(record.get('evaluation'))})"


def _ends_table(summary: dict[str, Any], names: list[str], bounds: dict[str, Any]) -> Table:
    """A multi-objective run's front: its best design in each objective beside G."""
    front = summary["front"]
    units = summary.get("units") or {}
    objectives = summary.get("objectives") or []
    ends = front.get("extremes") or {}
    g = (summary.get("reference") or {}).get("design") or {}
    g_values = summary.get("reference_values") or {}
    rows = [[n, units.get(n, "")] + [_num((ends.get(o["name"]) or {}).get("design", {}).get(n)) for o in objectives]
            + [_num(g.get(n)), _num((bounds.get(n) or {}).get("lower")), _num((bounds.get(n) or {}).get("upper"))]
            for n in names]
    rows += [[o["name"], o.get("unit", "")] + [_num((ends.get(e["name"]) or {}).get("values", {}).get(o["name"]))
                                              for e in objectives] + [_num(g_values.get(o["name"])), "", ""]
             for o in objectives]
    rows.append(["front", "", f"{_int(front.get('size'))} designs, hypervolume {_num(front.get('hypervolume'))}"]
                + [""] * (len(objectives) + 2))
    columns = ["parameter", "unit"] + [f"best {o['name']}" for o in objectives] + ["G", "lower", "upper"]
    return Table("ends of the front", columns, rows, [False, False] + [True] * (len(objectives) + 3))


def runs_table(summaries: Sequence[dict[str, Any]], labels: Sequence[str]) -> Table:
    """One row per run: the overview of several runs."""
    rows = []
    for s, label in zip(summaries, labels):
        best = s.get("best") or {}
        unit = s["objective"].get("unit", "")
        rows.append([label, str(s.get("optimizer")), str(s.get("seed")), str(s.get("status")),
                     f"{_num(best.get('value'))} {unit}", "yes" if best.get("feasible") else "NO",
                     _int(s.get("evaluations_to_best")), _int(s.get("n_evaluations")), fmt_seconds(s.get("wall_time_s"))])
    return Table("runs", ["run", "optimizer", "seed", "status", "best", "feasible", "evals to best", "evaluations",
                          "wall time"], rows, [False, False, True, False, True, False, True, True, True])


@dataclass
class RunReport:
    """A run with the tables that tell it (``penalopt show``, one section of the page)."""

    run: Run
    tables: list[Table]

    @property
    def folder(self) -> Path:
        return self.run.folder

    @property
    def label(self) -> str:
        return self.run.label

    @property
    def summary(self) -> dict[str, Any]:
        return self.run.summary


def run_reports(paths: Iterable[str | Path]) -> list[RunReport]:
    """The runs named by ``paths`` (runfolder.read_runs), each with its tables."""
    return [RunReport(run, run_tables(run.summary, run.label)) for run in read_runs(paths)]


# -- the HTML page ------------------------------------------------------------------------
CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2rem auto; max-width: 1200px;
       padding: 0 1rem; color: #1d2433; }
h1 { font-size: 1.6rem; } h2 { font-size: 1.3rem; margin-top: 2.5rem; border-bottom: 1px solid #ccd; }
h3 { font-size: 1.05rem; margin: 1.2rem 0 .4rem; }
table { border-collapse: collapse; margin: .3rem 0 1rem; font-size: .92rem; }
th, td { border: 1px solid #d5d9e2; padding: .25rem .6rem; text-align: left; vertical-align: top; }
th { background: #eef1f6; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
.tables { display: flex; flex-wrap: wrap; gap: 0 2rem; align-items: flex-start; }
figure { margin: 1rem 0; } figure img { max-width: 100%; height: auto; border: 1px solid #e3e6ee; }
figcaption { font-size: .85rem; color: #5a6275; } .note { color: #8a5a00; font-size: .9rem; }
"""


def table_html(t: Table) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in t.columns) if any(t.columns) else ""
    body = "".join(
        "<tr>" + "".join(f"<td class=\"num\">{html.escape(v)}</td>" if num else f"<td>{html.escape(v)}</td>"
                         for v, num in zip(row, t.numeric)) + "</tr>"
        for row in t.rows)
    return (f"<div><h3>{html.escape(t.title)}</h3><table>" + (f"<thead><tr>{head}</tr></thead>" if head else "")
            + f"<tbody>{body}</tbody></table></div>")


def _png_data_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


def _figure_html(path: Path, alt: str, caption: str) -> str:
    return (f"<figure><img src=\"{_png_data_uri(path)}\" alt=\"{html.escape(alt)}\">"
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def _front_html(run, png: Path) -> list[str]:
    """The front figure of a multi-objective run with its points numbered, and the table the numbers name."""
    from .front_plot import front_data, plot_front

    data = front_data(run.folder)
    plot_front(run.folder, png, label=run.label, numbered=True)
    units = {o["name"]: o["unit"] for o in data["objectives"]}
    params = list(data["designs"][0]) if data["designs"] else []
    table = Table(f"the front: {len(data['rows'])} designs (the numbers of the figure)",
                  ["#", "evaluation"] + params + [f"{n} [{units[n]}]" for n in data["names"]],
                  [[str(i), r["evaluation"]] + [_num(float(r[c])) for c in params + data["names"]]
                   for i, r in enumerate(data["rows"], start=1)],
                  [True] * (2 + len(params) + len(data["names"])))
    return [_figure_html(png, f"front of {run.label}", "the feasible non-dominated designs among every design "
                         "evaluated; the numbers name the rows of the table below"), table_html(table)]


def html_report(paths: Iterable[str | Path], *, title: str | None = None, notes: list[str] | None = None) -> str:
    """One self-contained HTML page for the runs: tables, convergence, design and slice figures.

    Figures are drawn by penalopt.plots into a temporary folder and embedded as PNG
    data URIs, so the page needs no other file. A figure that cannot be drawn for a
    run (no drawing for its mechanism, best design equal to G) is replaced by a note
    on the page and appended to ``notes``.
    """
    from . import plots

    runs = run_reports(paths)
    notes = notes if notes is not None else []
    title = title or ("penalopt report: " + ", ".join(r.label for r in runs))
    parts = [f"<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title>",
             f"<style>{CSS}</style></head><body><h1>{html.escape(title)}</h1>"]
    with tempfile.TemporaryDirectory(prefix="penalopt-report-") as tmp:
        tmp_dir = Path(tmp)
        if len(runs) > 1:
            parts.append(table_html(runs_table([r.summary for r in runs], [r.label for r in runs])))
        conv = plots.plot_convergence([r.folder for r in runs], tmp_dir / "convergence.png", labels=[r.label for r in runs])
        parts.append(_figure_html(conv, "convergence", "best value so far against evaluations, every run"))
        for k, r in enumerate(runs):
            parts.append(f"<h2>{html.escape(r.label)}</h2><div class=\"tables\">")
            parts.extend(table_html(t) for t in r.tables)
            parts.append("</div>")
            if r.run.multi:  # several objectives: the front, each point named in a table
                parts.extend(_front_html(r, tmp_dir / f"front-{k}.png"))
                continue
            for kind, draw, caption in (
                    ("design", plots.plot_design, "G (reference) and the best design"),
                    ("slice", plots.plot_slice, "the penalised objective along the line from G through the best design")):
                try:
                    png = draw(r.folder, tmp_dir / f"{kind}-{k}.png", label=r.label)
                except (OutputError, ConfigError) as exc:
                    note = f"{r.label}: no {kind} figure: {getattr(exc, 'detail', exc)}"
                    notes.append(note)
                    parts.append(f"<p class=\"note\">{html.escape(note)}</p>")
                    continue
                parts.append(_figure_html(png, f"{kind} of {r.label}", caption))
    parts.append("</body></html>\n")
    return "".join(parts)
