"""Errors that vids reports to its users.

A :class:`VidsError` is a *user* error: bad file, column, value or option.  The
CLI prints it as one line on stderr and exits with status 2.  Anything else that
escapes is a bug (exit 1).

Examples
--------
>>> str(InputError("value -3 is negative", file="drive.csv", column="speed", row=12))
"drive.csv: column 'speed', row 12: value -3 is negative"
>>> str(InputError("no such file", file="x.csv"))
'x.csv: no such file'
"""

from __future__ import annotations


class VidsError(Exception):
    """Base class of every error caused by the user's input or options."""


class InputError(VidsError):
    """Bad input data, located by file, column and row where they are known.

    Parameters
    ----------
    message : str
        What is wrong, in words.
    file : str, optional
        The file (or stream name) that holds the bad data.
    column : str, optional
        The column of the bad value.
    row : int, optional
        The 1-based data row (the first row after a CSV header is row 1).
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        column: str | None = None,
        row: int | None = None,
    ) -> None:
        self.message = message
        self.file = file
        self.column = column
        self.row = row
        super().__init__(str(self))

    def __str__(self) -> str:
        where = []
        if self.column is not None:
            where.append(f"column {self.column!r}")
        if self.row is not None:
            where.append(f"row {self.row}")
        prefix = f"{self.file}: " if self.file else ""
        loc = ", ".join(where)
        return f"{prefix}{loc + ': ' if loc else ''}{self.message}"


class SpecError(VidsError):
    """A malformed attack specification or configuration value."""


class ModelFileError(VidsError):
    """A model file that is missing, corrupt, truncated or incompatible."""
