"""Text files: reading an input (YAML, JSON) as UTF-8 with one clear error for any other encoding; writing UTF-8.

Every YAML and JSON reader of the toolkit (parameter files, experiment
files, simulator configs) goes through :func:`read_utf8`: UTF-8 with or
without a byte-order mark is read; a UTF-16 or UTF-32 file, or bytes that
are not UTF-8 (a latin-1 or cp1252 file, a damaged one), is an error that
says where the first bad byte is (line and column) and what to do.
:func:`read_json` is :func:`read_utf8` parsed as JSON.

:func:`write_utf8` writes a text file's UTF-8 bytes as they are (no newline
translation, so the bytes are the same on every platform), for files inside
a staging folder that is swapped in whole
(:func:`trackcal.io.atomic.atomic_output_dir`); a file on its own is written
with :func:`trackcal.io.atomic.atomic_write_text`.
"""

from __future__ import annotations

import codecs
import json
import os
from pathlib import Path
from typing import Any, Callable

from trackcal.errors import InputError, TrackcalError

__all__ = ["read_utf8", "read_json", "write_utf8"]

_WIDE_BOMS = (
    (codecs.BOM_UTF32_LE, "UTF-32"),
    (codecs.BOM_UTF32_BE, "UTF-32"),
    (codecs.BOM_UTF16_LE, "UTF-16"),
    (codecs.BOM_UTF16_BE, "UTF-16"),
)


def read_utf8(path: str | Path, *, error: Callable[[str, int | None], TrackcalError] | None = None) -> str:
    """The text of ``path``, decoded as UTF-8 (a leading byte-order mark dropped).

    Parameters
    ----------
    path
        The file.
    error
        ``error(message, line)`` makes the exception to raise (default: an
        :class:`InputError` naming the file and the 1-based line as its row).

    Raises
    ------
    TrackcalError
        The file is UTF-16/32, or holds bytes that are not UTF-8.
    OSError
        The file cannot be read (the callers turn this into their own error).
    """
    path = Path(path)
    make = error or (lambda message, line: InputError(path, message, row=line))
    data = path.read_bytes()
    for bom, name in _WIDE_BOMS:
        if data.startswith(bom):
            return _raise(make(f"the file is {name} text; save it as UTF-8", None))
    if b"\x00" in data[:4096] and data.count(b"\x00") > len(data) // 4:
        return _raise(
            make("the file holds NUL bytes (UTF-16 or UTF-32 text without a byte-order mark?); save it as UTF-8", None)
        )
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as problem:
        start = problem.start + (3 if data.startswith(codecs.BOM_UTF8) else 0)
        line = data.count(b"\n", 0, start) + 1
        column = start - (data.rfind(b"\n", 0, start) + 1) + 1
        return _raise(
            make(
                f"not UTF-8 text: byte 0x{data[start]:02x} at line {line}, column {column} ({problem.reason}); "
                "save the file as UTF-8 (a latin-1 or cp1252 file has to be converted)",
                line,
            )
        )


def _raise(exception: TrackcalError) -> str:
    raise exception


def read_json(path: str | Path) -> Any:
    """The JSON document of ``path`` (UTF-8, see :func:`read_utf8`).

    Raises
    ------
    OSError
        The file cannot be read.
    ValueError
        Not JSON (:class:`json.JSONDecodeError`).
    TrackcalError
        Not UTF-8 text.
    """
    return json.loads(read_utf8(path))


def write_utf8(path: str | Path, text: str, *, sync: bool = False) -> Path:
    """Write ``text`` to ``path`` as UTF-8 bytes, replacing the file (not atomic: see the module docstring).

    Parameters
    ----------
    path
        The file; its folder must exist.
    text
        The content; ``\\n`` stays ``\\n``.
    sync
        Flush the file to disk before returning
        (a staging folder renamed into place after a crash must hold whole files).

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    with open(path, "wb") as stream:
        stream.write(text.encode("utf-8"))
        if sync:
            stream.flush()
            os.fsync(stream.fileno())
    return path
