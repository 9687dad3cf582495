"""Mechanism registry: a YAML ``mechanism: {name: …}`` resolves here."""

from __future__ import annotations

from .base import AssemblySettings, Mechanism, MechanismResult, Objective, Parameter, Threshold
from .ejector import PlanarEjector
from .hunt import HuntPlatform

MECHANISMS: dict[str, type[Mechanism]] = {}


def register(cls: type[Mechanism]) -> type[Mechanism]:
    if cls.name in MECHANISMS:
        raise ValueError(f"mechanism {cls.name!r} is registered twice")
    MECHANISMS[cls.name] = cls
    return cls


register(PlanarEjector)
register(HuntPlatform)

__all__ = [
    "MECHANISMS",
    "AssemblySettings",
    "Mechanism",
    "MechanismResult",
    "Objective",
    "Parameter",
    "Threshold",
    "register",
]
