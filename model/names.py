"""Unknown names are errors that suggest the right one: the one helper every reader and checker uses."""

from __future__ import annotations

import difflib
from typing import Iterable, Sequence

__all__ = ["close_names", "did_you_mean", "unknown_name_message", "reject_unknown"]


def close_names(name: str, known: Iterable[str], *, count: int = 1, cutoff: float = 0.6) -> list[str]:
    """Up to ``count`` known names close to ``name``, best first (:func:`difflib.get_close_matches`)."""
    return difflib.get_close_matches(str(name), list(known), n=count, cutoff=cutoff)


def did_you_mean(name: str, known: Iterable[str], *, count: int = 1, cutoff: float = 0.6, prefix: str = "") -> str:
    """``"; did you mean 'closest'?"`` (``'a' or 'b'`` for ``count=2``), or ``""`` when no known name is close.

    ``prefix`` is put before each suggested name (e.g. the dotted path of its parent).
    """
    close = close_names(name, known, count=count, cutoff=cutoff)
    if not close:
        return ""
    return "; did you mean " + " or ".join(repr(prefix + c) for c in close) + "?"


def unknown_name_message(name: str, known: Sequence[str], what: str) -> str:
    """``unknown <what> 'name'; did you mean 'closest'?`` (or the known names when none is close)."""
    hint = did_you_mean(name, known) or f"; known: {', '.join(known)}"
    return f"unknown {what} {name!r}{hint}"


def reject_unknown(names: Iterable[str], known: Sequence[str], what: str) -> None:
    """Raise ``ValueError`` with :func:`unknown_name_message` for the first name not in ``known``."""
    for name in names:
        if name not in known:
            raise ValueError(unknown_name_message(name, known, what))
