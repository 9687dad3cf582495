"""Reporting commands: ``penalopt show`` and ``compare`` (tables), ``plot`` (figures), ``report`` (an HTML page).

Picked up by penalopt_cli.app._register_extra_commands(). Both commands only
read result folders (summary.json, history.csv, study.yaml); nothing is rerun.
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Annotated, Callable, Optional

import typer

from penalopt.errors import OutputError, PenaloptError

ResultDirs = Annotated[
    list[Path],
    typer.Argument(help="run folders (holding summary.json), or folders holding run folders", show_default=False),
]


class OutputFormat(str, Enum):
    markdown = "markdown"
    csv = "csv"
    json = "json"


class PaperTable(str, Enum):
    table1 = "table1"
    table3 = "table3"


class TableLayout(str, Enum):
    auto = "auto"
    columns = "runs-as-columns"
    rows = "runs-as-rows"


class PlotKind(str, Enum):
    convergence = "convergence"
    design = "design"
    slice = "slice"
    front = "front"
    animation = "animation"
    all = "all"


class XAxis(str, Enum):
    evaluations = "evaluations"
    iterations = "iterations"
    time = "time"


def register(app: typer.Typer, fail: Callable[[str], None]) -> None:
    """Add ``compare``, ``plot``, ``show`` and ``report`` to the penalopt app; user errors go through ``fail``."""
    for add in (_register_compare, _register_plot, _register_show, _register_report):
        add(app, fail)


def _register_compare(app: typer.Typer, fail: Callable[[str], None]) -> None:
    @app.command()
    def compare(
        result_dirs: ResultDirs,
        fmt: Annotated[OutputFormat, typer.Option("--format", help="markdown for people; csv and json: one record per run")] = OutputFormat.markdown,
        paper: Annotated[Optional[PaperTable], typer.Option("--paper", help="add the paper's columns: table1 (ejector) or table3 (Hunt)")] = None,
        layout: Annotated[TableLayout, typer.Option("--layout", help="markdown only: runs as columns (like Table III) or as rows; auto picks by count")] = TableLayout.auto,
        out: Annotated[Optional[Path], typer.Option("--out", help="write to this file (atomically) instead of stdout")] = None,
        target: Annotated[Optional[float], typer.Option("--target", help="an objective value: per run, whether a feasible design reached it and when; per group, the success rate")] = None,
        reference_front: Annotated[Optional[Path], typer.Option("--reference-front", help="multi-objective runs: the front.csv (or a run folder holding one) that IGD and IGD+ measure each run's front to; default: the non-dominated union of the compared runs' fronts")] = None,
    ) -> None:
        """Compare finished runs: best value, best design, evaluations, time (Table III-like); fronts by hypervolume, IGD and IGD+."""
        from penalopt import compare as cmp
        from penalopt.atomic import check_writable, write_output_file

        try:
            if out is not None:
                _check_out_file(out, check_writable)
            comparison = cmp.compare(result_dirs, paper=paper.value if paper else None, target=target,
                                     reference_front=reference_front)
            text = cmp.render(comparison, fmt.value, layout.value)
            if out is not None:
                write_output_file(out, text)
        except PenaloptError as exc:
            fail(str(exc))
            return
        if out is None:
            typer.echo(text, nl=False)
        else:
            typer.echo(f"written: {out}", err=True)


def _register_plot(app: typer.Typer, fail: Callable[[str], None]) -> None:
    @app.command()
    def plot(
        result_dirs: ResultDirs,
        out: Annotated[Path, typer.Option("--out", help="folder for the PNG files (created if needed)")] = Path("."),
        kind: Annotated[PlotKind, typer.Option("--kind", help="convergence (all runs on one figure), design, slice and animation (one per run; animation: a GIF, for mechanisms that move), front (multi-objective runs), or all")] = PlotKind.all,
        x: Annotated[XAxis, typer.Option("--x", help="convergence: x-axis")] = XAxis.evaluations,
        paper: Annotated[Optional[PaperTable], typer.Option("--paper", help="convergence: draw the paper's best values as reference lines")] = None,
        parameter: Annotated[Optional[str], typer.Option("--parameter", help="slice: vary this parameter alone about the best design, instead of the line G → best")] = None,
        t_max: Annotated[float, typer.Option("--t-max", help="slice: how far along G → best, in units of |best − G|")] = 2.0,
        points: Annotated[int, typer.Option("--points", help="slice: number of evaluated designs")] = 121,
    ) -> None:
        """Draw figures from finished runs: convergence (Figure 8), designs (Figure 7), objective slice (Figure 3)."""
        from penalopt import plots

        notes: list[str] = []
        try:
            paths = plots.plot_runs(result_dirs, out, kind=kind.value, x=x.value, paper=paper.value if paper else None,
                                    parameter=parameter, t_max=t_max, points=points, notes=notes)
        except PenaloptError as exc:
            fail(str(exc))
            return
        for note in notes:
            typer.echo(f"penalopt: note: {note}", err=True)
        for path in paths:
            typer.echo(str(path))


def _register_show(app: typer.Typer, fail: Callable[[str], None]) -> None:
    @app.command()
    def show(
        result_dirs: ResultDirs,
        json_: Annotated[bool, typer.Option("--json", help="print the runs' summaries as one JSON array instead")] = False,
    ) -> None:
        """Summarise finished runs on the terminal: status, best design with units, G and f(G), outcomes, times."""
        from rich.console import Console

        from penalopt.report import run_reports, runs_table

        try:
            runs = run_reports(result_dirs)
        except PenaloptError as exc:
            fail(str(exc))
            return
        if json_:
            import json

            typer.echo(json.dumps([r.summary for r in runs], ensure_ascii=False))
            return
        console = Console(highlight=False)
        if not console.is_terminal:  # a pipe or a file: wide enough that the tables keep one line per row
            console = Console(highlight=False, width=max(console.width, 120))
        if len(runs) > 1:
            console.print(_rich_table(runs_table([r.summary for r in runs], [r.label for r in runs])))
        for r in runs:
            where = f"  ({r.folder})" if str(r.folder) != r.label else ""
            console.rule(f"[bold]{r.label}[/]{where}", align="left")
            for table in r.tables:
                console.print(_rich_table(table))


def _register_report(app: typer.Typer, fail: Callable[[str], None]) -> None:
    @app.command()
    def report(
        result_dirs: ResultDirs,
        out: Annotated[Path, typer.Option("--out", help="the HTML file to write (one self-contained page)")] = Path("report.html"),
        title: Annotated[Optional[str], typer.Option("--title", help="page title (default: the runs' names)")] = None,
    ) -> None:
        """Write one self-contained HTML page of finished runs: tables, convergence, design and slice figures."""
        from penalopt.report import html_report
        from penalopt.atomic import check_writable, write_output_file

        notes: list[str] = []
        try:
            _check_out_file(out, check_writable)
            page = html_report(result_dirs, title=title, notes=notes)
            write_output_file(out, page)
        except PenaloptError as exc:
            fail(str(exc))
            return
        for note in notes:
            typer.echo(f"penalopt: note: {note}", err=True)
        typer.echo(str(out))


def _rich_table(t):
    from rich import box
    from rich.table import Table

    table = Table(title=t.title, title_justify="left", box=box.SIMPLE_HEAD, show_header=any(t.columns),
                  title_style="bold")
    for name, numeric in zip(t.columns, t.numeric):
        table.add_column(name, justify="right" if numeric else "left")
    for row in t.rows:
        table.add_row(*row)
    return table


def _check_out_file(out: Path, check_writable) -> None:
    """Fail before any work if --out cannot be written as a file."""
    if out.exists() and out.is_dir():
        raise OutputError(f"{out}: is a folder; --out names the file to write")
    if not out.parent.is_dir():
        raise OutputError(f"{out}: the folder {out.parent} does not exist")
    check_writable(out.parent)
