"""The fields of a YAML (or JSON) document, checked with one wording per fault: the checker every reader uses.

The readers of run.yaml (:mod:`trackcal.io.run_reader`), of parameter files
(:mod:`trackcal.io.paramfile`), of priors (:mod:`trackcal.io.priors`) and of
the shipped standards (:mod:`trackcal.io.standards`) check what they read
with these functions, so that one fault reads the same wherever it is met:

- not a mapping: ``'rails.left' must be a mapping of keys to values, got a list``;
- an unknown key:
  ``unknown key 'gain2' in rails.left.filter; did you mean 'gain_2'? (known keys in rails.left.filter: ...)``;
- a missing key: ``required key timing.delay_s is missing (required in timing: delay_s)``;
- not a number: ``timing.delay_s must be a number, got 'soon'`` (also: finite, > 0);
- not one of the choices: ``reference.travel must be 'increasing' or 'decreasing', got 'up'``;
- not a boolean: ``timing.separable must be true or false, got 'yes'``.

Each raises one :class:`trackcal.errors.InputError` naming the file and the
dotted key (as its ``column``). The schemas validated by pydantic (simulator
configs, experiment files) report through their own error lines instead
(:mod:`trackcal.simulate.config`, :mod:`trackcal.sweep.schema_errors`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from trackcal.errors import InputError
from trackcal.model.names import did_you_mean

__all__ = ["kind_of", "require_mapping", "check_keys", "number", "choice", "boolean"]


def kind_of(value: Any) -> str:
    """How a value is named in a message: ``a mapping``, ``a list``, or its repr."""
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    return repr(value)


def require_mapping(value: Any, path: Path, where: str) -> dict:
    """``value`` if it is a mapping, else an :class:`InputError`.

    Parameters
    ----------
    value
        What the document holds at ``where``.
    path
        The file (for the error).
    where
        Dotted key of ``value`` (``""``: the whole document).

    Returns
    -------
    dict
        ``value``.
    """
    if not isinstance(value, dict):
        what = f"{where!r}" if where else "the file"
        raise InputError(
            path, f"{what} must be a mapping of keys to values, got {kind_of(value)}", column=where or None
        )
    return value


def check_keys(
    mapping: dict, known: Sequence[str] | None, path: Path, where: str, *, required: Sequence[str] = ()
) -> None:
    """Refuse a key not in ``known`` (suggesting the nearest) and a ``required`` key that is absent.

    Parameters
    ----------
    mapping
        The mapping checked.
    known
        Every key allowed there (None: any key).
    path
        The file (for the error).
    where
        Dotted key of ``mapping`` (``""``: the top level).
    required
        Keys that must be present.
    """
    prefix = f"{where}." if where else ""
    place = f" in {where}" if where else ""
    for key in mapping if known is not None else ():
        if not isinstance(key, str) or key not in known:
            raise InputError(
                path,
                f"unknown key {key!r}{place}{did_you_mean(str(key), known)} (known keys{place}: {', '.join(known)})",
                column=f"{prefix}{key}",
            )
    for key in required:
        if key not in mapping:
            raise InputError(
                path,
                f"required key {prefix}{key} is missing (required{place}: {', '.join(required)})",
                column=f"{prefix}{key}",
            )


def number(value: Any, path: Path, key: str, *, positive: bool = False) -> float:
    """``value`` as a finite float (numeric text accepted:
    PyYAML reads ``1.55e7`` as text); else an :class:`InputError`.

    Parameters
    ----------
    value
        What the document holds at ``key``.
    path
        The file (for the error).
    key
        Dotted key of the value.
    positive
        Also refuse a value <= 0.

    Returns
    -------
    float
        The number.
    """
    parsed = None
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 2**1023:
        raise InputError(
            path, f"{key} must be a finite number, got an integer of {len(str(abs(value)))} digits", column=key
        )
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        parsed = float(value)
    elif isinstance(value, str):
        try:
            parsed = float(value.strip())
        except ValueError:
            parsed = None
    if parsed is None:
        raise InputError(path, f"{key} must be a number, got {kind_of(value)}", column=key)
    if not math.isfinite(parsed):
        raise InputError(path, f"{key} must be finite, got {value!r}", column=key)
    if positive and not parsed > 0:
        raise InputError(path, f"{key} must be > 0, got {value!r}", column=key)
    return parsed


def choice(value: Any, allowed: Sequence[str], path: Path, key: str, *, suggest: bool = True) -> str:
    """``value`` if it is one of ``allowed``, else an :class:`InputError` (suggesting the nearest when ``suggest``).

    Parameters
    ----------
    value
        What the document holds at ``key``.
    allowed
        The choices.
    path
        The file (for the error).
    key
        Dotted key of the value.
    suggest
        Add "did you mean" for a misspelt choice.

    Returns
    -------
    str
        ``value``.
    """
    if isinstance(value, str) and value in allowed:
        return value
    hint = ""
    if suggest and isinstance(value, str):
        hint = did_you_mean(value.lower(), allowed)
    options = " or ".join(repr(a) for a in allowed)
    raise InputError(path, f"{key} must be {options}, got {value!r}{hint}", column=key)


def boolean(value: Any, path: Path, key: str) -> bool:
    """``value`` if it is ``true`` or ``false`` (YAML booleans), else an :class:`InputError`."""
    if not isinstance(value, bool):
        raise InputError(path, f"{key} must be true or false, got {kind_of(value)}", column=key)
    return value
