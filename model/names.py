"""Unknown names are errors that suggest the right one: the one helper every reader and checker uses."""

from __future__ import annotations

import difflib
from typing import Iterable, Sequence

__all__ = ["close_names", "did_you_mean", "unknown_name_message", "reject_unknown"]


def close_names(name: str, known: Iterable[str], *, count: int = 1, cutoff: float = 0.6) -> list[str]:
    """Up to ``count`` known names close to ``name``, best first (:func:`difflib.get_close_matches`).

    Parameters
    ----------
    name : str
        The name that was given (converted with ``str``).
    known : iterable of str
        The names that exist.
    count : int
        Most suggestions to return.
    cutoff : float
        Least similarity ratio in [0, 1] for a known name to count as close.

    Returns
    -------
    list of str
        At most ``count`` known names, most similar first; empty when none reaches ``cutoff``.
    """
    return difflib.get_close_matches(str(name), list(known), n=count, cutoff=cutoff)


def did_you_mean(name: str, known: Iterable[str], *, count: int = 1, cutoff: float = 0.6, prefix: str = "") -> str:
    """``"; did you mean 'closest'?"`` (``'a' or 'b'`` for ``count=2``), or ``""`` when no known name is close.

    ``prefix`` is put before each suggested name (e.g. the dotted path of its parent).

    Parameters
    ----------
    name : str
        The name that was given.
    known : iterable of str
        The names that exist.
    count : int
        Most suggestions to offer.
    cutoff : float
        Least similarity ratio in [0, 1] for a known name to be suggested.
    prefix : str
        Text put before each suggested name.

    Returns
    -------
    str
        The hint to append to an error message, or ``""``.
    """
    close = close_names(name, known, count=count, cutoff=cutoff)
    if not close:
        return ""
    return "; did you mean " + " or ".join(repr(prefix + c) for c in close) + "?"


def unknown_name_message(name: str, known: Sequence[str], what: str) -> str:
    """``unknown <what> 'name'; did you mean 'closest'?`` (or the known names when none is close).

    Parameters
    ----------
    name : str
        The name that was given.
    known : sequence of str
        The names that exist, listed in the message when none is close.
    what : str
        What kind of name it is, e.g. ``"band"`` or ``"key"``.

    Returns
    -------
    str
        The whole error message.
    """
    hint = did_you_mean(name, known) or f"; known: {', '.join(known)}"
    return f"unknown {what} {name!r}{hint}"


def reject_unknown(names: Iterable[str], known: Sequence[str], what: str) -> None:
    """Raise ``ValueError`` with :func:`unknown_name_message` for the first name not in ``known``.

    Parameters
    ----------
    names : iterable of str
        The names that were given, checked in order.
    known : sequence of str
        The names that exist.
    what : str
        What kind of name they are, for the message.
    """
    for name in names:
        if name not in known:
            raise ValueError(unknown_name_message(name, known, what))
