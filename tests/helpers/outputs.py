"""Comparing outputs of two runs of a command: what may differ is when and where they were made."""

from __future__ import annotations

#: Keys of a parameter file that say when, how long, with what and where to.
WHEN_KEYS = {"created_utc", "date", "versions", "command", "wall_time_s"}


def strip_when(value):
    """A parsed parameter file without what says when, how long, with what and where to."""
    if isinstance(value, dict):
        return {key: strip_when(item) for key, item in value.items() if key not in WHEN_KEYS}
    if isinstance(value, list):
        return [strip_when(item) for item in value]
    return value
