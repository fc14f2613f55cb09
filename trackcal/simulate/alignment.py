"""Horizontal alignment: straights, clothoids and circular arcs in a projected CRS.

The alignment is defined by its curvature along the milepost ``s``
(piecewise linear: 0 on straights, ``+-1/R`` on arcs, linear on clothoids,
positive for a left turn). The heading ``theta(s)`` (counter-clockwise from
grid east) is then piecewise quadratic and known exactly, and the position
is ``(x, y)(s) = (x, y)(s0) + integral e^{i theta}``, integrated exactly to
rounding by Gauss-Legendre quadrature between tabulated points that
include every element boundary (the integrand is smooth within an element).

Mileposts here are lengths in the plane of the projection (grid metres).
On ED50 / UTM 30N near Alicante the grid scale is about 1.00035, so a
grid length exceeds the ground length by 0.35 mm per metre; the simulator
keeps everything in grid metres, which is what a survey in that CRS reads.

The alignment is placed by an anchor: the point of a given milepost has
given coordinates and the direction of increasing mileposts there has a
given azimuth (clockwise from grid north).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["AlignmentElement", "Alignment"]

_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(8)
_TABLE_STEP_M = 1.0


@dataclass(frozen=True)
class AlignmentElement:
    """One element: curvature varies linearly from ``start_curvature`` to ``end_curvature`` [1/m] over ``length_m``."""

    kind: str  # 'straight' | 'arc' | 'clothoid'
    length_m: float
    start_curvature_per_m: float
    end_curvature_per_m: float


class Alignment:
    """A horizontal alignment from ``start_milepost_m`` over its elements.

    Parameters
    ----------
    elements
        Elements in order of increasing milepost.
    start_milepost_m
        Milepost of the first element's start [m].
    anchor_milepost_m, anchor_x_m, anchor_y_m
        A point of the alignment and its coordinates in the survey CRS [m].
    anchor_azimuth_deg
        Direction of increasing mileposts at the anchor, clockwise from grid
        north [deg].
    """

    def __init__(
        self,
        elements: list[AlignmentElement],
        start_milepost_m: float,
        anchor_milepost_m: float,
        anchor_x_m: float,
        anchor_y_m: float,
        anchor_azimuth_deg: float,
    ):
        if not elements:
            raise ValueError("an alignment needs at least one element")
        for element in elements:
            if not element.length_m > 0:
                raise ValueError(f"element length must be positive, got {element.length_m}")
        self.elements = list(elements)
        lengths = np.array([e.length_m for e in elements], dtype=float)
        self.boundaries_m = start_milepost_m + np.concatenate([[0.0], np.cumsum(lengths)])
        self.start_milepost_m = float(self.boundaries_m[0])
        self.end_milepost_m = float(self.boundaries_m[-1])
        if not self.start_milepost_m <= anchor_milepost_m <= self.end_milepost_m:
            raise ValueError(
                f"anchor milepost {anchor_milepost_m} lies outside the alignment "
                f"[{self.start_milepost_m}, {self.end_milepost_m}]"
            )
        self._k0 = np.array([e.start_curvature_per_m for e in elements], dtype=float)
        self._k1 = np.array([e.end_curvature_per_m for e in elements], dtype=float)
        self._length = lengths
        # heading at each element start, relative to 0 at the alignment start
        turn = self._k0 * lengths + 0.5 * (self._k1 - self._k0) * lengths
        self._theta_start = np.concatenate([[0.0], np.cumsum(turn)])[:-1]
        anchor_theta = np.pi / 2 - np.radians(anchor_azimuth_deg)
        self._theta_start += anchor_theta - self._relative_heading(np.array([anchor_milepost_m]))[0]
        # table of positions, element boundaries included
        table = np.arange(self.start_milepost_m, self.end_milepost_m, _TABLE_STEP_M)
        table = np.unique(np.concatenate([table, self.boundaries_m]))
        increments = self._integrate(table[:-1], table[1:])
        positions = np.concatenate([[0.0 + 0.0j], np.cumsum(increments)])
        anchor_raw = self._position_from_table(np.array([anchor_milepost_m]), table, positions)[0]
        self._table = table
        self._table_positions = positions + (complex(anchor_x_m, anchor_y_m) - anchor_raw)

    # -- curvature and heading --------------------------------------------------

    def _element_of(self, milepost_m: np.ndarray) -> np.ndarray:
        s = np.asarray(milepost_m, dtype=float)
        if np.any(s < self.start_milepost_m - 1e-9) or np.any(s > self.end_milepost_m + 1e-9):
            raise ValueError(
                f"milepost outside the alignment [{self.start_milepost_m}, {self.end_milepost_m}]: "
                f"{float(np.min(s))} .. {float(np.max(s))}"
            )
        return np.clip(np.searchsorted(self.boundaries_m, s, side="right") - 1, 0, len(self.elements) - 1)

    def curvature(self, milepost_m: np.ndarray) -> np.ndarray:
        """Curvature [1/m], positive for a left turn."""
        s = np.asarray(milepost_m, dtype=float)
        e = self._element_of(s)
        u = (s - self.boundaries_m[e]) / self._length[e]
        return self._k0[e] + (self._k1[e] - self._k0[e]) * u

    def _relative_heading(self, milepost_m: np.ndarray) -> np.ndarray:
        s = np.asarray(milepost_m, dtype=float)
        e = self._element_of(s)
        d = s - self.boundaries_m[e]
        return self._theta_start[e] + self._k0[e] * d + 0.5 * (self._k1[e] - self._k0[e]) / self._length[e] * d * d

    def heading_rad(self, milepost_m: np.ndarray) -> np.ndarray:
        """Heading [rad], counter-clockwise from grid east."""
        return self._relative_heading(milepost_m)

    def azimuth_deg(self, milepost_m: np.ndarray) -> np.ndarray:
        """Direction of increasing mileposts [deg], clockwise from grid north, in [0, 360)."""
        return np.mod(90.0 - np.degrees(self.heading_rad(milepost_m)), 360.0)

    # -- position -------------------------------------------------------------

    def _integrate(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``integral_a^b e^{i theta(s)} ds`` for intervals inside one element each (exact to rounding)."""
        half = 0.5 * (b - a)
        middle = 0.5 * (b + a)
        # element from the midpoint, so that an interval ending on a boundary uses its own element
        element = self._element_of(middle)
        points = middle[:, None] + half[:, None] * _GAUSS_NODES[None, :]
        d = points - self.boundaries_m[element][:, None]
        theta = (
            self._theta_start[element][:, None]
            + self._k0[element][:, None] * d
            + 0.5 * ((self._k1[element] - self._k0[element]) / self._length[element])[:, None] * d * d
        )
        return half * (np.exp(1j * theta) @ _GAUSS_WEIGHTS)

    def _position_from_table(self, s: np.ndarray, table: np.ndarray, positions: np.ndarray) -> np.ndarray:
        i = np.clip(np.searchsorted(table, s, side="right") - 1, 0, table.size - 2)
        return positions[i] + self._integrate(table[i], s)

    def position(self, milepost_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centreline coordinates ``(x, y)`` [m] in the survey CRS."""
        s = np.asarray(milepost_m, dtype=float)
        self._element_of(s)
        z = self._position_from_table(s.ravel(), self._table, self._table_positions).reshape(s.shape)
        return z.real, z.imag
