"""Unknown names are errors that suggest the right one: one wording everywhere."""

from __future__ import annotations

import difflib
from typing import Iterable, Sequence

__all__ = ["unknown_name_message", "reject_unknown"]


def unknown_name_message(name: str, known: Sequence[str], what: str) -> str:
    """``unknown <what> 'name'; did you mean 'closest'?`` (or the known names when none is close)."""
    close = difflib.get_close_matches(str(name), list(known), n=1)
    hint = f"; did you mean {close[0]!r}?" if close else f"; known: {', '.join(known)}"
    return f"unknown {what} {name!r}{hint}"


def reject_unknown(names: Iterable[str], known: Sequence[str], what: str) -> None:
    """Raise ``ValueError`` with :func:`unknown_name_message` for the first name not in ``known``."""
    for name in names:
        if name not in known:
            raise ValueError(unknown_name_message(name, known, what))
