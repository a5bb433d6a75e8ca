"""Error types that the CLI turns into one-line messages and exit codes.

Contract: exit status 2 for usage/config errors, 1 for unusable data, never a
traceback (unless ``--debug``), and no output file created or replaced.
"""

from __future__ import annotations


class ValvectlError(Exception):
    """Base class: a user-facing error with a message and an exit code."""

    exit_code = 1

    def __init__(self, message: str, *, path: str | None = None, where: str | None = None):
        self.path = None if path is None else str(path)
        self.where = where
        super().__init__(message)

    def format(self) -> str:
        prefix = ""
        if self.path:
            prefix = f"{self.path}"
            if self.where:
                prefix += f":{self.where}"
            prefix += ": "
        return f"{prefix}{self}"


class ConfigError(ValvectlError):
    """Bad option, config file, key or unit (exit 2)."""

    exit_code = 2


class DataError(ValvectlError):
    """Input data that cannot be used (exit 1)."""

    exit_code = 1
