"""gps.csv of a day of service, read whole (it is small: 20 h at 5 Hz is 360 000 fixes) and split into clock epochs.

The cells are checked as :func:`trackcal.io.run_reader.read_gps` checks them
(the same column and cell checks). Unlike a single run, time may jump back
(a clock reset mid-day): each stretch of increasing time is an epoch,
matched with the same epoch of the accelerometer clock, and the jump is
reported rather than fatal.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from trackcal.errors import InputError
from trackcal.io.run import GpsFixes
from trackcal.io.csv_table import (
    read_columns as _read_columns,
    read_header as _read_header,
    require_columns as _require_columns,
)
from trackcal.io.run import GPS_COLUMNS as _GPS_COLUMNS

__all__ = ["GpsEpoch", "read_gps_epochs", "split_epochs"]


def split_epochs(time_s: np.ndarray) -> list[tuple[int, int]]:
    """Ranges ``[start, stop)`` of strictly increasing time:
    a new epoch starts where the clock jumps back or repeats."""
    t = np.asarray(time_s, dtype=float)
    if t.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(t) <= 0) + 1
    edges = np.concatenate([[0], breaks, [t.size]])
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


@dataclass
class GpsEpoch:
    """The fixes of one clock epoch; ``first_row`` is the 1-based data row of its first fix."""

    fixes: GpsFixes
    first_row: int


def read_gps_epochs(path: str | Path) -> tuple[list[GpsEpoch], list[str]]:
    """Fixes per clock epoch, and a message per clock jump (naming the file, the row and the times)."""
    path = Path(path)
    header = _read_header(path)
    _require_columns(path, header, _GPS_COLUMNS, "gps.csv needs t [s], lat, lon [degree, WGS84] and alt [m]")
    values = _read_columns(path, header, list(_GPS_COLUMNS))
    t = values["t"]
    if t.size < 2:
        raise InputError(path, f"gps.csv has {t.size} fix(es); at least 2 are needed to position the run")
    for column, limit in (("lat", 90.0), ("lon", 180.0)):
        outside = np.flatnonzero(np.abs(values[column]) > limit)
        if outside.size:
            raise InputError(
                path, f"{column} is outside [-{limit:g}, {limit:g}] degrees", column=column, row=int(outside[0]) + 1
            )
    epochs, messages = [], []
    for number, (a, b) in enumerate(split_epochs(t)):
        if number:
            messages.append(
                f"{path.name}: the clock jumps back from t = {t[a - 1]:.2f} s to t = {t[a]:.2f} s at data row {a + 1}: "
                f"a new clock epoch ({number}) starts there"
            )
        fixes = GpsFixes(
            time_s=t[a:b].copy(),
            latitude_deg=values["lat"][a:b].copy(),
            longitude_deg=values["lon"][a:b].copy(),
            altitude_m=values["alt"][a:b].copy(),
        )
        epochs.append(GpsEpoch(fixes, a + 1))
    return epochs, messages
