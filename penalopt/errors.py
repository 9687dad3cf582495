"""Errors a user can cause. The CLI turns each into one line and exit code 2."""

from __future__ import annotations


class PenaloptError(Exception):
    """Base class of the errors a user can cause (bad input, unusable output)."""


class ConfigError(PenaloptError):
    """A study file (or an override) is wrong: names the file, the field and what is allowed."""

    def __init__(self, message: str, *, file: str | None = None, field: str | None = None):
        self.file = file
        self.field = field
        self.detail = message
        where = ": ".join(part for part in (file, field) if part)
        super().__init__(f"{where}: {message}" if where else message)


class OutputError(PenaloptError):
    """The output folder cannot be created or written."""


class AssemblyError(PenaloptError):
    """A design that must assemble (the reference point G) does not."""
