"""Mileposts as people write them: kilometres and metres, ``38+250``."""

from __future__ import annotations

import math

__all__ = ["format_milepost"]


def format_milepost(value_m: float, decimals: int = 0) -> str:
    """A milepost in km+m, e.g. ``38250 -> "38+250"``, ``-120 -> "-0+120"``.

    Parameters
    ----------
    value_m
        Milepost [m].
    decimals
        Decimals of the metres.

    Returns
    -------
    str
        ``"<km>+<metres>"`` with the metres zero-padded to three digits; ``str(value_m)`` for NaN or infinity.
    """
    if not math.isfinite(value_m):
        return str(value_m)
    sign = "-" if value_m < 0 else ""
    # round first so that 38999.7 reads 39+000, not 38+1000
    scale = 10**decimals
    rounded = round(abs(value_m) * scale)
    km, metres = divmod(rounded, 1000 * scale)
    width = 3 + (decimals + 1 if decimals else 0)
    return f"{sign}{int(km)}+{metres / scale:0{width}.{decimals}f}"
