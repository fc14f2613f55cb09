"""Errors raised at the edges of the toolkit (readers, configs, CLI)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["TrackcalError", "InputError", "ConfigError", "OutputError"]


class TrackcalError(Exception):
    """Base class: the CLI prints these as one line and exits non-zero."""


class InputError(TrackcalError):
    """A defect of an input file, located by file, column and row.

    Parameters
    ----------
    path
        File (or folder) at fault.
    message
        What is wrong, in plain words.
    column
        Column (or YAML key path) at fault, if any.
    row
        1-based data row (the header is row 0), if any.
    """

    def __init__(self, path: str | Path, message: str, *, column: str | None = None, row: int | None = None):
        self.path = Path(path)
        self.column = column
        self.row = row
        self.message = message
        where = [str(self.path)]
        if column is not None:
            where.append(f"column {column!r}")
        if row is not None:
            where.append(f"row {row}")
        super().__init__(f"{', '.join(where)}: {message}")


class ConfigError(TrackcalError):
    """An invalid configuration (YAML experiment, simulator config, keyword)."""


class OutputError(TrackcalError):
    """An output that could not be written (full disk, read-only folder, no permission).

    Parameters
    ----------
    path
        The output file or folder.
    message
        What went wrong; the writers say that nothing was written.
    """

    def __init__(self, path: str | Path, message: str):
        self.path = Path(path)
        self.message = message
        super().__init__(f"{self.path}: {message}")
