"""The two rails of a track, named as everywhere in trackcal (run folders, parameter files, results)."""

from __future__ import annotations

from typing import Literal

__all__ = ["RAILS", "Rail"]

Rail = Literal["left", "right"]
"""A rail's name."""

RAILS: tuple[Rail, ...] = ("left", "right")
"""Both rails, left first: the order of columns, blocks and loops."""
