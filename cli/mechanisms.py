"""``penalopt mechanisms``: what every available mechanism offers a study."""

from __future__ import annotations

import json
from enum import Enum
from typing import Annotated, Callable, Optional

import typer


class ListFormat(str, Enum):
    text = "text"
    json = "json"


def register(app: typer.Typer, fail: Callable[[str], None]) -> None:
    @app.command()
    def mechanisms(
        name: Annotated[Optional[str], typer.Argument(help="one mechanism (a name, module:Class)")] = None,
        fmt: Annotated[ListFormat, typer.Option("--format", help="text for people, json for scripts")] = ListFormat.text,
    ) -> None:
        """List the mechanisms (built-in and installed plug-ins): parameters, units, objectives, thresholds, options."""
        from penalopt.errors import PenaloptError
        from penalopt.mechanisms import MECHANISMS, catalogue, describe

        try:
            entries = catalogue() if name is None else [{**describe(MECHANISMS.resolve(name)), "origin": name}]
        except PenaloptError as exc:
            fail(f"mechanism {name!r}: {exc}")
        if fmt == ListFormat.json:
            typer.echo(json.dumps(entries, indent=2, ensure_ascii=False, default=str))
            return
        for e in entries:
            typer.echo(_text(e))


_CAPABILITY_TEXT = {"probe": "probe (evaluate tests a named configuration first)",
                    "margin": "margin (a cheap margin for the border search)",
                    "margin_at": "margin per configuration (margin(designs, at=…))",
                    "drawing": "drawing", "compiled": "compiled"}


def _text(e: dict) -> str:
    if "error" in e:
        return f"{e['name']}  ({e['origin']})\n  cannot be loaded: {e['error']}\n"
    lines = [f"{e['name']}  ({e['origin']}): {e['description']}"]
    lines.append("  parameters: " + (", ".join(f"{p['name']} [{p['unit']}]" for p in e["parameters"])
                                     or ("named by the study's mechanism.options" if e.get("parameters_from_options") else "")))
    lines.append("  objectives: " + ", ".join(f"{o['name']} ({o['sense']}, {o['unit']})" for o in e["objectives"]))
    lines.append("  thresholds (penalty.eps): " + ", ".join(f"{t['name']} = {t['default']:g} [{t['unit']}]"
                                                         for t in e["thresholds"]))
    lines.append("  conditioning: " + " | ".join(e["conditionings"]))
    if e["options"]:
        lines.append("  options (mechanism.options):")
        for o in e["options"]:
            desc = f"  {o['description']}" if o["description"] else ""
            lines.append(f"    {o['name']}: {o['type']} = {o['default']!r}{desc}")
    lines.append(f"  runs: {e['runs']}")
    lines.append("  capabilities: " + (", ".join(_CAPABILITY_TEXT.get(c, c) for c in e["capabilities"]) or "none"))
    lines.append(f"  design drawing: {'yes' if e['draws'] else 'no'}")
    return "\n".join(lines) + "\n"
