"""Numbers for people: one formatting rule for tables, captions and terminal output."""

from __future__ import annotations

import math
import sys
from typing import Any


def fmt_number(x: Any, digits: int = 4) -> str:
    """A number for a person: at most ``digits`` significant digits (no trailing zeros),
    integers as integers, '' for NaN/None."""
    if x is None:
        return ""
    # a numpy scalar means numpy is loaded: not importing it here keeps the command line's start light
    np = sys.modules.get("numpy")
    if isinstance(x, (bool, np.bool_) if np else bool):
        return "yes" if x else "no"
    if isinstance(x, str):
        return x
    if isinstance(x, (int, np.integer) if np else int):
        return str(int(x))
    try:
        f = float(x)
    except (TypeError, ValueError):
        return str(x)
    if math.isnan(f):
        return ""
    if math.isinf(f):
        return "inf" if f > 0 else "-inf"
    text = f"{f:.{digits}g}"
    return "0" if text == "-0" else text


def fmt_seconds(x: Any) -> str:
    """12.3 s below a minute, 1:05 (m:ss) below an hour, 1:02:03 above; — when unknown."""
    try:
        s = float(x) if x is not None else math.nan
    except (TypeError, ValueError):
        s = math.nan
    if not math.isfinite(s):
        return "—"
    if s < 59.95:
        return f"{max(s, 0.0):.1f} s"
    m, sec = divmod(int(round(s)), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"
