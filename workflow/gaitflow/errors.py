"""Errors raised by gaitflow.

Every error names what went wrong in terms a user can act on: the file, the line and
column (1-based) or the config key, and what was expected there.
"""

from __future__ import annotations

from pathlib import Path


class GaitflowError(Exception):
    """Base class of all gaitflow errors."""


class DataError(GaitflowError, ValueError):
    """Bad input data: a file, a table cell or a config value is not what was expected.

    The message always starts with the location, ``<file>:<line>:<column>: <what>``
    (line/column omitted where they do not apply), so editors and CI logs can jump to it.
    """

    def __init__(
        self,
        message: str,
        *,
        path: str | Path | None = None,
        line: int | None = None,
        column: int | str | None = None,
        key: str | None = None,
    ) -> None:
        self.path = None if path is None else Path(path)
        self.line = line
        self.column = column
        self.key = key
        self.reason = message
        where = []
        if path is not None:
            loc = str(path)
            if line is not None:
                loc += f":{line}"
                if column is not None:
                    loc += f":{column}"
            elif column is not None:
                loc += f": column {column!r}"
            where.append(loc)
        if key is not None:
            where.append(f"key {key!r}")
        prefix = ", ".join(where)
        super().__init__(f"{prefix}: {message}" if prefix else message)


class ModelError(GaitflowError, ValueError):
    """A musculoskeletal model element that gaitflow cannot represent exactly."""


class SolverError(GaitflowError, RuntimeError):
    """A solver failed where a result would otherwise be silently wrong."""
