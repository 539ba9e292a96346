"""Provides the error types that carry a user mistake to one clear line.

Everything a user can get wrong (an experiment file, a flag, a received message) raises one of
these; the command-line wrapper turns them into a single stderr line and an exit status, never a
traceback.
"""

from __future__ import annotations

from typing import Any


class EvofarmError(Exception):
    """Base of every error evofarm reports to a user as one line."""


class ConfigError(EvofarmError):
    """An experiment file or option is wrong.

    Args:
        field: dotted name of the offending field, e.g. ``evolution.rows``.
        value: the value that was given.
        allowed: what would have been accepted, in words.
        source: the file (or preset) the value came from, if any.
    """

    def __init__(self, field: str, value: Any, allowed: str, source: str | None = None):
        self.field = field
        self.value = value
        self.allowed = allowed
        self.source = source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{field} = {value!r}: {allowed}")


class ValidationError(EvofarmError):
    """Received data (a genome, a message) does not have the shape it must have."""
