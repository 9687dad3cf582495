"""Errors a user can cause. The CLI turns each into one line and exit code 2."""

from __future__ import annotations


class PenaloptError(Exception):
    """Base class of the errors a user can cause (bad input, unusable output)."""


class ConfigError(PenaloptError):
    """A study file (or an override) is wrong: names the file, the field and what is allowed."""

    def __init__(self, message: str, *, file: str | None = None, field: str | None = None):
        self.file = file
        self.field = _one_line(field) if field is not None else None
        message = _one_line(message)
        self.detail = message
        where = ": ".join(part for part in (self.file, self.field) if part)
        super().__init__(f"{where}: {message}" if where else message)


def _one_line(text: str) -> str:
    """Control characters from user input (a key with a newline in it) escaped: one line stays one."""
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in str(text))


class OutputError(PenaloptError):
    """The output folder cannot be created or written."""


class AssemblyError(PenaloptError):
    """A design that must assemble (the reference point G) does not."""
