"""penalopt's command line: parses, calls the library, prints. Nothing else lives here.

The library (and numpy, scipy, numba, pandas behind it) is imported inside the commands,
so that ``--help`` and shell completion answer without loading it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from penalopt.errors import ConfigError, PenaloptError

from .progress import EveryOpt, JsonOpt, ProgressMode, ProgressOpt, QuietOpt

EXIT_USAGE = 2  # bad input: config, overrides, output folder
EXIT_INTERRUPTED = 130  # Ctrl-C: the summary of the best design so far is written

app = typer.Typer(add_completion=True, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Robust design optimisation of closed-loop mechanisms with a penalised objective.")

StudyArg = Annotated[Path, typer.Argument(help="study file (YAML)", show_default=False)]
SetOpt = Annotated[Optional[list[str]], typer.Option("--set", help="override a field: key.path=value (repeatable)")]


def fail(message: str) -> None:
    typer.echo(f"penalopt: error: {message}", err=True)
    raise typer.Exit(EXIT_USAGE)


def _load(study: Path, overrides: list[str] | None, seed: int | None = None):
    from penalopt.config import load_study

    extra = list(overrides or [])
    if seed is not None:
        extra.append(f"seed={seed}")
    spec = load_study(study, extra)
    from penalopt.study import build_study  # pandas and the rest: only once the file has passed its checks

    return build_study(spec, file=str(study))


@app.command()
def run(
    study: Annotated[Optional[Path], typer.Argument(help="study file (YAML)", show_default=False)] = None,
    resume: Annotated[Optional[Path], typer.Option("--resume", help="continue the interrupted run in this folder")] = None,
    out: Annotated[Optional[Path], typer.Option("--out", help="run folder (default: OUTPUT/NAME/OPTIMIZER-seedN)")] = None,
    seed: Annotated[Optional[int], typer.Option("--seed", help="random seed (overrides the study's)")] = None,
    set_: SetOpt = None,
    force: Annotated[bool, typer.Option("--force", help="replace the results in an existing --out folder")] = False,
    quiet: QuietOpt = False,
    json_: JsonOpt = False,
    progress: ProgressOpt = ProgressMode.auto,
    progress_every: EveryOpt = 1.0,
) -> None:
    """Run a study: optimise the penalised objective and write the results folder."""
    from penalopt.atomic import check_writable
    from penalopt.study import check_reference, load_run, resume_study, run_study

    result = None
    try:
        if resume is not None:
            if study is not None or out is not None or set_ or seed is not None:
                raise ConfigError("--resume takes the run folder alone (its study.yaml holds the settings)",
                                  field="--resume")
            s = load_run(resume)
            with _run_display(s, quiet, progress, progress_every) as display:
                result = resume_study(resume, progress=display)
        else:
            if study is None:
                raise ConfigError("give a study file, or --resume RUN_FOLDER", field="STUDY")
            s = _load(study, set_, seed)
            check_reference(s)
            check_writable(out if out is not None else s.default_run_folder())
            with _run_display(s, quiet, progress, progress_every) as display:
                result = run_study(s, out, force=force, progress=display)
    except PenaloptError as exc:
        fail(str(exc))
    except KeyboardInterrupt as exc:
        res = exc.args[0] if exc.args else None
        folder = getattr(res, "folder", None)
        where = f"; best so far written to {folder}" if folder is not None else ""
        typer.echo(f"penalopt: interrupted{where}", err=True)
        if json_ and folder is not None:
            _print_json(folder)
        raise typer.Exit(EXIT_INTERRUPTED)
    if json_:
        _print_json(result.folder)
    else:
        _print_result(s, result)


def _run_display(study, quiet: bool, progress: "ProgressMode", every_s: float):
    from .progress import Budget, RunDisplay, choose_mode

    budget = Budget.of(study.termination, getattr(study.optimizer_class, "self_terminating", False))
    return RunDisplay(budget, study.mechanism.objective.unit, mode=choose_mode(quiet, progress.value), every_s=every_s,
                      label=study.spec.name)


def _print_json(folder: Path) -> None:
    """summary.json as written, on one line: what scripts read."""
    from penalopt.runfolder import read_summary

    typer.echo(json.dumps(read_summary(folder), ensure_ascii=False))


def _print_result(study, result) -> None:
    obj = study.mechanism.objective
    units = study.mechanism.units
    summary = result.summary
    typer.echo(f"{study.spec.name}: {obj.name} = {result.best_value:.6g} {obj.unit} "
               f"({'feasible' if result.best_feasible else 'INFEASIBLE'}), {result.n_evaluations} evaluations "
               f"(best at {summary.get('evaluations_to_best')}), {result.wall_time_s:.1f} s, stop: {result.stop_reason}")
    for name, value in result.best_design.items():
        typer.echo(f"  {name:>8} = {value:.6g} {units[name]}")
    if not result.best_feasible:  # the best lies past the border: name the best design that is built
        if result.best_feasible_evaluation is None:
            typer.echo("best feasible: none (no feasible design was evaluated)")
        else:
            typer.echo(f"best feasible: {obj.name} = {result.best_feasible_value:.6g} {obj.unit} "
                       f"(evaluation {result.best_feasible_evaluation})")
            for name, value in result.best_feasible_design.items():
                typer.echo(f"  {name:>8} = {value:.6g} {units[name]}")
    front = summary.get("front")
    if front:  # several objectives: the front's size and its ends
        typer.echo(f"  front of {front['size']} designs; hypervolume from "
                   + ", ".join(f"{k} = {v:.6g}" for k, v in front["reference_point"].items()))
        for name, end in front["extremes"].items():
            typer.echo(f"  best {name}: " + ", ".join(f"{k} = {v:.6g}" for k, v in end["values"].items()))
    typer.echo(f"results: {result.folder}")


@app.command()
def validate(study: StudyArg, set_: SetOpt = None) -> None:
    """Check a study file without running it (schema, bounds, and that G assembles)."""
    try:
        s = _load(study, set_)
        from penalopt.atomic import check_writable
        from penalopt.study import check_reference

        f_g = check_reference(s)
        check_writable(s.default_run_folder())
    except PenaloptError as exc:
        fail(str(exc))
    obj = s.mechanism.objective
    what, value = f"{obj.name}", f"{f_g:.6g} {obj.unit}"
    if s.multi is not None:  # several objectives: each with f(G)
        what = ", ".join(o.name for o in s.multi.objectives)
        value = ", ".join(f"{v:.6g} {o.unit}" for o, v in zip(s.multi.objectives, s.multi.objective.reference_values()))
    typer.echo(f"{study}: ok ({s.mechanism.name}/{what}, {len(s.names)} parameters, "
               f"optimizer {s.spec.optimizer['name']}, f(G) = {value})")


@app.command()
def evaluate(
    study: StudyArg,
    design: Annotated[Optional[list[str]], typer.Option("--design", help="name=value; unnamed parameters take G's value")] = None,
    set_: SetOpt = None,
) -> None:
    """Evaluate one design through the penalised objective; print a JSON record."""
    from penalopt.study import evaluate_design

    try:
        s = _load(study, set_)
        point = dict(zip(s.names, s.objective.reference.tolist()))
        for item in design or []:
            name, eq, raw = item.partition("=")
            if not eq or name not in point:
                raise ConfigError(f"{item!r}: expected name=value with name one of {', '.join(s.names)}", field="--design")
            try:
                point[name] = float(raw)
            except ValueError:
                raise ConfigError(f"{item!r}: {raw!r} is not a number", field="--design") from None
        record = evaluate_design(s, point)
    except PenaloptError as exc:
        fail(str(exc))
    typer.echo(json.dumps(record, indent=2, ensure_ascii=False))


def _completer(group: str):
    """Shell completion of a registry's names, from the names alone (no module behind them imported)."""

    def complete(incomplete: str) -> list[str]:
        from penalopt.registry import names

        return [n for n in sorted(names(group)) if n.startswith(incomplete)]

    return complete


_mechanism_names = _completer("penalopt.mechanisms")
_optimizer_names = _completer("penalopt.optimizers")


@app.command()
def init(
    mechanism: Annotated[str, typer.Argument(help="mechanism: a registered name, module:Class, or the class in --file",
                                             show_default=False, autocompletion=_mechanism_names)],
    objective: Annotated[Optional[str], typer.Option("--objective", help="objective (default: the mechanism's first)")] = None,
    optimizer: Annotated[str, typer.Option("--optimizer", help="optimiser whose options are written",
                                           autocompletion=_optimizer_names)] = "simplex",
    file: Annotated[Optional[Path], typer.Option("--file", help="a Python file defining the mechanism class (a plug-in)")] = None,
    out: Annotated[Optional[Path], typer.Option("--out", "-o", help="file to write (default: MECHANISM-OBJECTIVE.yaml); - for stdout")] = None,
    force: Annotated[bool, typer.Option("--force", help="replace an existing file")] = False,
) -> None:
    """Write a complete, commented study file for a mechanism: every field with its default and meaning."""
    from penalopt.config import FILL
    from penalopt.errors import OutputError
    from penalopt.atomic import check_writable, write_output_file
    from penalopt.scaffold import default_objective, resolve_mechanism_class, study_name, study_template

    to_stdout = out is not None and str(out) == "-"
    try:
        cls = resolve_mechanism_class(mechanism, file)
        path = Path("-") if to_stdout else (out or Path(f"{study_name(cls, objective or default_objective(cls))}.yaml"))
        text = study_template(mechanism, objective, optimizer, file=file, study_dir=None if to_stdout else path.parent)
        if to_stdout:
            typer.echo(text, nl=False)
            return
        if path.exists() and path.is_dir():
            raise OutputError(f"{path}: is a folder; --out names the file to write")
        if path.exists() and not force:
            raise OutputError(f"{path}: exists; pick another --out, or pass --force to replace it")
        if not path.parent.is_dir():
            raise OutputError(f"{path}: the folder {path.parent} does not exist")
        check_writable(path.parent)
        write_output_file(path, text)
    except PenaloptError as exc:
        fail(str(exc))
    todo = text.count(f": {FILL}")
    then = f"fill the {todo} values marked {FILL}, then " if todo else ""
    typer.echo(f"written: {path}; {then}check it with: penalopt validate {path}", err=True)


def _register_extra_commands() -> None:
    """Commands kept in their own modules (reporting, sweeps) join the same app."""
    import importlib

    for module in ("penalopt_cli.report", "penalopt_cli.sweep", "penalopt_cli.mechanisms"):
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name != module:
                raise
            continue
        mod.register(app, fail)


_register_extra_commands()


def main() -> None:
    try:
        app()
    except BrokenPipeError:  # e.g. piping into head
        sys.exit(0)
    except KeyboardInterrupt:  # Ctrl-C before a run started: nothing was written
        typer.echo("penalopt: interrupted", err=True)
        sys.exit(EXIT_INTERRUPTED)


if __name__ == "__main__":
    main()
