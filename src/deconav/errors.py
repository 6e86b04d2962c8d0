"""The one exception type users see: a message that names the file and the field at fault."""

from __future__ import annotations

from pathlib import Path


class DecoNavError(Exception):
    """Bad input: a malformed file, an unknown name, a missing or corrupt resource.

    The command-line tool prints the message on one line and exits with status 2.
    """


class ConfigError(DecoNavError, ValueError):
    """A configuration or scenario value is missing, of the wrong type or out of range."""

    def __init__(self, source: str | Path | None, field: str | None, problem: str):
        self.source = str(source) if source is not None else None
        self.field = field
        self.problem = problem
        where = self.source or "<config>"
        if field:
            where += f": {field}"
        super().__init__(f"{where}: {problem}")
