"""The paper's published figures, for tables and plots to set beside the runs.

Values are in penalopt's units (those the mechanisms declare). One conversion:
the paper lists LC in µm (Table III) or mm (Table II) while our LC is an inverse
length in 1/mm (docs/hunt.md); the paper's "6.1" corresponds to 6.1e-3 1/mm.
The ejector's Table I gives one evaluation count per objective (1108 and 390
evaluations, section 4): it is recorded as the total count, n_evaluations.
"""

from __future__ import annotations

from typing import Any

from .errors import ConfigError

PAPER: dict[str, dict[str, Any]] = {
    # Table I. "optimization results of the planar ejector" (Nelder–Mead simplex from
    # x = −2, z = 12, l = 12 cm), section 4.
    "table1": {
        "title": "Table I, optimization results of the planar ejector",
        "mechanism": "ejector",
        "columns": [
            {"label": "paper: min. max. torque", "objective": "max_torque", "sense": "min",
             "optimizer": "simplex", "value": 0.168,
             "design": {"x": -1.46, "z": 7.04, "l": 9.57}, "n_evaluations": 1108},
            {"label": "paper: max. final velocity", "objective": "final_velocity", "sense": "max",
             "optimizer": "simplex", "value": 5.03,
             "design": {"x": -3.08, "z": 6.58, "l": 8.21}, "n_evaluations": 390},
        ],
    },
    # Table III. "Comparison between optimization methods" (Hunt platform, average
    # isotropy = GDI, eq. 26), section 5.2. f(G) = 26.45 % is the "Initial (G)"
    # column of Table II; the generations of the best GA and ES individuals (407th
    # and 306th) are from the text of section 5.2.
    "table3": {
        "title": "Table III, comparison between optimization methods (Hunt platform)",
        "mechanism": "hunt",
        "reference_value": 26.45,
        "columns": [
            {"label": "paper: Simplex", "objective": "gdi", "sense": "max", "optimizer": "simplex", "value": 58.12,
             "design": {"zc": 263.6, "LI": 220.4, "LS": 300.0, "RB": 50.0, "RP": 163.5, "H": 10.0,
                        "alpha": 0.0, "beta": 8.0, "psi": 5.0, "LC": 6.1e-3}},
            {"label": "paper: Genetic", "objective": "gdi", "sense": "max", "optimizer": "genetic algorithm",
             "value": 58.07, "iteration_of_best": 407,
             "design": {"zc": 266.1, "LI": 220.2, "LS": 299.4, "RB": 52.1, "RP": 166.4, "H": 10.3,
                        "alpha": 0.1, "beta": 8.4, "psi": 5.1, "LC": 6.0e-3}},
            {"label": "paper: Evolutionary", "objective": "gdi", "sense": "max", "optimizer": "evolution strategy",
             "value": 58.12, "iteration_of_best": 306,
             "design": {"zc": 263.2, "LI": 219.4, "LS": 300.0, "RB": 50.4, "RP": 162.2, "H": 10.0,
                        "alpha": 0.0, "beta": 7.4, "psi": 5.0, "LC": 6.2e-3}},
        ],
    },
}


def paper_table(name: str, *, option: str = "--paper") -> dict[str, Any]:
    """One of the paper's tables by name (``table1``, ``table3``); ConfigError naming the option otherwise."""
    if name not in PAPER:
        raise ConfigError(f"unknown paper table {name!r}; allowed: {', '.join(PAPER)}", field=option)
    return PAPER[name]
