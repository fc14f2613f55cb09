"""The one result type every optimiser returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from trackcal.model.parameters import FILTER_FIELDS, FilterParameters, VehicleParameters

__all__ = ["RailResult", "CalibrationResult"]


@dataclass
class RailResult:
    """The calibration of one rail.

    Attributes
    ----------
    rail
        Rail name.
    variant
        Model variant name.
    values
        Physical values of *all* parameters of the variant (free and frozen),
        by name with units, plus ``position_offset_m``.
    free
        Names of the parameters that were fitted.
    cost
        Objective at the optimum: mean square misfit plus prior term [mm^2].
    misfit_rms_mm
        RMS of the band-limited misfit on the calibration samples [mm].
    gradient_norm
        Euclidean norm of the objective's gradient w.r.t. the parameterised
        free parameters ``u``, components at active bounds pointing outward
        removed [mm^2 per unit of u].
    evaluations
        Objective evaluations (global trials plus local function calls).
    wall_time_s
        Wall time of this rail [s].
    history
        ``(n, 2)`` array: evaluation index, objective [mm^2], in the order
        evaluated (local iterations placed at their share of the calls).
    method, seed
        ``hybrid``, ``optuna``, ``casadi`` or ``scipy``; the seed used.
    vehicle
        Quarter-bogie with the fitted k1, c2.
    smoothing_width_rad_per_m
        Width of L and P during the calibration [rad/m].
    u
        Optimum in the parameterised coordinates.
    status
        Solver message.
    stages
        Per stage (``global``, ``local``): evaluations, wall time, best cost, details.
    """

    rail: str
    variant: str
    values: dict[str, float]
    free: tuple[str, ...]
    cost: float
    misfit_rms_mm: float
    gradient_norm: float
    evaluations: int
    wall_time_s: float
    history: np.ndarray
    method: str
    seed: int | None
    vehicle: VehicleParameters
    smoothing_width_rad_per_m: float | None
    u: np.ndarray
    status: str = ""
    stages: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def filter_parameters(self) -> FilterParameters | None:
        """The 11 filter/phase parameters (paper variant), else None."""
        if not all(name in self.values for name in FILTER_FIELDS):
            return None
        return FilterParameters(**{name: float(self.values[name]) for name in FILTER_FIELDS})

    @property
    def position_offset_m(self) -> float:
        """The fitted (or frozen) GPS position offset, recorded minus true milepost [m]; 0 when absent."""
        return float(self.values.get("position_offset_m", 0.0))

    def summary(self) -> str:
        """One line: method, variant, cost [mm^2], misfit [mm RMS], gradient norm, evaluations, time, free values.

        Returns
        -------
        str
            The line, values to 5 significant digits.
        """
        free = ", ".join(f"{name}={self.values[name]:.5g}" for name in self.free)
        return (
            f"{self.rail}: {self.method} ({self.variant}) cost {self.cost:.6g} mm^2, "
            f"misfit {self.misfit_rms_mm:.4f} mm RMS, "
            f"|grad| {self.gradient_norm:.2e}, {self.evaluations} evaluations, {self.wall_time_s:.2f} s; {free}"
        )


@dataclass
class CalibrationResult:
    """The calibration of one or more rails by one method.

    Attributes
    ----------
    rails
        Per-rail results.
    method, seed
        Method and seed.
    wall_time_s
        Wall time of the whole calibration [s].
    """

    rails: dict[str, RailResult]
    method: str
    seed: int | None
    wall_time_s: float

    @property
    def cost(self) -> float:
        """Sum of the rails' objectives [mm^2]."""
        return float(sum(r.cost for r in self.rails.values()))

    @property
    def evaluations(self) -> int:
        """Objective evaluations of all rails together."""
        return int(sum(r.evaluations for r in self.rails.values()))

    @property
    def gradient_norm(self) -> float:
        """Largest of the rails' gradient norms."""
        return float(max(r.gradient_norm for r in self.rails.values()))

    @property
    def history(self) -> dict[str, np.ndarray]:
        """Per rail its ``(n, 2)`` history: evaluation index, objective [mm^2]."""
        return {rail: r.history for rail, r in self.rails.items()}

    @property
    def parameters(self) -> dict[str, FilterParameters | None]:
        """Per rail FilterParameters (paper variant)."""
        return {rail: r.filter_parameters for rail, r in self.rails.items()}

    @property
    def vehicles(self) -> dict[str, VehicleParameters]:
        """Per rail the quarter-bogie with its fitted k1 and c2."""
        return {rail: r.vehicle for rail, r in self.rails.items()}

    def __getitem__(self, rail: str) -> RailResult:
        return self.rails[rail]

    def summary(self) -> str:
        """A header line (method, seed, wall time, evaluations) and one line per rail (:meth:`RailResult.summary`).

        Returns
        -------
        str
            The lines joined by newlines.
        """
        lines = [f"{self.method} (seed {self.seed}): {self.wall_time_s:.2f} s, {self.evaluations} evaluations"]
        lines += ["  " + r.summary() for r in self.rails.values()]
        return "\n".join(lines)
