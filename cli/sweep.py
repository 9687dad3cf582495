"""`penalopt sweep`: many studies from one base, on local processes or a Dask cluster."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from penalopt.errors import PenaloptError


def register(app: typer.Typer, fail) -> None:
    @app.command()
    def sweep(
        sweep_file: Annotated[Path, typer.Argument(help="sweep file (YAML)", show_default=False)],
        quiet: Annotated[bool, typer.Option("--quiet", "-q", help="no progress lines")] = False,
    ) -> None:
        """Run every point of a sweep (skipping completed ones) and write index.csv."""
        from penalopt.sweep import load_sweep, run_sweep

        try:
            sw = load_sweep(sweep_file)
            say = None if quiet else (lambda msg: typer.echo(f"  {msg}", err=True))
            index, ran, skipped = run_sweep(sw, progress=say)
        except PenaloptError as exc:
            fail(str(exc))
        typer.echo(f"{sw.spec.name}: {len(sw.points)} points ({ran} run, {skipped} skipped); index: {index}")
