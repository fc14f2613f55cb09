"""Parameter dataclasses of the signal chain and the vehicle model.

Field names carry their units. Values may be floats (processing) or CasADi
symbols (calibration): the dataclasses do no arithmetic themselves, and
:meth:`FilterParameters.check` / :meth:`VehicleParameters.check` validate
numeric sets only.

Conventions
-----------
The phase parameters ``phase_slope_m`` (a) and ``phase_offset_rad`` (b) are
stored in the *paper's* convention (its eq. 2 uses e^{+i...} in the forward
DFT), exactly as printed in Table 2. :mod:`trackcal.model.spectral` converts to
numpy's convention where the phase is imposed.

References
----------
.. [1] Real et al., "Development of a system to obtain vertical track
   geometry measuring axle-box accelerations from in-service trains",
   Journal of Vibroengineering. Table 2 (filter and phase), Table 3
   (vehicle), eqs. (4), (5), (9)-(12).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from typing import Any, TypeVar

from trackcal.model.names import reject_unknown

__all__ = ["ParameterSet", "FilterParameters", "VehicleParameters", "FILTER_FIELDS", "VEHICLE_FIELDS"]


_Set = TypeVar("_Set", bound="ParameterSet")


class ParameterSet:
    """What the parameter dataclasses (:class:`FilterParameters`, :class:`VehicleParameters`) share: their values by
    field name and a copy with some changed."""

    def as_dict(self) -> dict[str, Any]:
        """The values by field name.

        Returns
        -------
        dict of str to float or CasADi symbol
            Field name (with its unit) -> value, in the order of the fields (:data:`FILTER_FIELDS`,
            :data:`VEHICLE_FIELDS`).
        """
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def replace(self: _Set, **changes: Any) -> _Set:
        """A copy with some fields changed (:func:`dataclasses.replace`).

        Parameters
        ----------
        **changes
            Field name -> new value, in the field's unit; an unknown name raises ``TypeError``.

        Returns
        -------
        FilterParameters or VehicleParameters
            The new set, of the same class (not checked).
        """
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class FilterParameters(ParameterSet):
    """The 11 parameters of the gain L(k) (eq. 4) and phase P(k) (eq. 5).

    Attributes
    ----------
    k_a_rad_per_m, k_b_rad_per_m, k_c_rad_per_m, k_d_rad_per_m, k_e_rad_per_m
        Breakpoints of the piecewise-linear gain [rad/m], strictly increasing.
    gain_1, gain_2, gain_3
        Gains L1, L2, L3 of the three flat sections [-].
    phase_cutoff_rad_per_m
        k_phi0: beyond it the measured phase is replaced [rad/m].
    phase_slope_m
        a: slope of the imposed phase, paper's convention [m] (rad per rad/m).
    phase_offset_rad
        b: offset of the imposed phase, paper's convention [rad].
    """

    k_a_rad_per_m: Any
    k_b_rad_per_m: Any
    k_c_rad_per_m: Any
    k_d_rad_per_m: Any
    k_e_rad_per_m: Any
    gain_1: Any
    gain_2: Any
    gain_3: Any
    phase_cutoff_rad_per_m: Any
    phase_slope_m: Any
    phase_offset_rad: Any

    def check(self) -> "FilterParameters":
        """Raise ``ValueError`` unless the numeric values are a valid set.

        All finite, ``k_a_rad_per_m >= 0``, breakpoints strictly increasing, ``phase_cutoff_rad_per_m >= 0``.

        Returns
        -------
        FilterParameters
            ``self``, so that a check can be chained.
        """
        values = self.as_dict()
        for name, value in values.items():
            if not math.isfinite(float(value)):
                raise ValueError(f"filter parameter {name} is not finite: {value!r}")
        breakpoints = [
            self.k_a_rad_per_m,
            self.k_b_rad_per_m,
            self.k_c_rad_per_m,
            self.k_d_rad_per_m,
            self.k_e_rad_per_m,
        ]
        if breakpoints[0] < 0:
            raise ValueError(f"k_a_rad_per_m must be >= 0, got {breakpoints[0]}")
        for low, high, name_low, name_high in zip(
            breakpoints[:-1], breakpoints[1:], BREAKPOINT_FIELDS[:-1], BREAKPOINT_FIELDS[1:]
        ):
            if not low < high:
                raise ValueError(f"breakpoints must increase: {name_low}={low} >= {name_high}={high}")
        if self.phase_cutoff_rad_per_m < 0:
            raise ValueError("phase_cutoff_rad_per_m must be >= 0")
        return self

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> "FilterParameters":
        """Build from a mapping of all 11 field names.

        Parameters
        ----------
        values : dict of str to float
            Field name -> value in the field's unit; every field is needed, and an unknown name is an error
            suggesting the closest known one.

        Returns
        -------
        FilterParameters
            The set, values converted with ``float`` (not checked).
        """
        _reject_unknown(values, FILTER_FIELDS, "filter parameter")
        missing = [name for name in FILTER_FIELDS if name not in values]
        if missing:
            raise ValueError(f"missing filter parameter(s): {', '.join(missing)}")
        return cls(**{name: float(values[name]) for name in FILTER_FIELDS})


@dataclass(frozen=True)
class VehicleParameters(ParameterSet):
    """The 2-DOF quarter-bogie of eqs. (9)-(12).

    The paper's Table 3 values live in
    ``data/parameters/real_vibroengineering_table3_vehicle.yaml``
    (:func:`trackcal.io.paramfile.table3_vehicle`); no number is repeated here.

    Attributes
    ----------
    m1_kg
        Lower mass: half an axle [kg].
    m2_kg
        Upper mass: a quarter of bogie frame and car body [kg].
    k1_N_per_m
        Vertical track stiffness in series with the Hertz contact [N/m].
    k2_N_per_m
        Primary suspension stiffness [N/m].
    c2_N_s_per_m
        Primary suspension damping [N s/m].
    wheelbase_m
        Axle spacing of the instrumented bogie [m].
    """

    m1_kg: Any
    m2_kg: Any
    k1_N_per_m: Any
    k2_N_per_m: Any
    c2_N_s_per_m: Any
    wheelbase_m: Any

    def check(self) -> "VehicleParameters":
        """Raise ``ValueError`` unless every numeric value is positive and finite.

        Returns
        -------
        VehicleParameters
            ``self``, so that a check can be chained.
        """
        for name, value in self.as_dict().items():
            if not (math.isfinite(float(value)) and float(value) > 0):
                raise ValueError(f"vehicle parameter {name} must be positive and finite, got {value!r}")
        return self

    @classmethod
    def from_dict(cls, values: dict[str, Any], *, defaults: "VehicleParameters | None" = None) -> "VehicleParameters":
        """Build from a mapping; names not given come from ``defaults`` (all are needed without).

        Parameters
        ----------
        values : dict of str to float
            Field name -> value in the field's unit; an unknown name is an error suggesting the closest known one.
        defaults : VehicleParameters, optional
            Where the fields missing from ``values`` come from.

        Returns
        -------
        VehicleParameters
            The set, given values converted with ``float`` (not checked).
        """
        _reject_unknown(values, VEHICLE_FIELDS, "vehicle parameter")
        base = defaults.as_dict() if defaults is not None else {}
        base.update({name: float(value) for name, value in values.items()})
        missing = [name for name in VEHICLE_FIELDS if name not in base]
        if missing:
            raise ValueError(f"missing vehicle parameter(s): {', '.join(missing)}")
        return cls(**base)


BREAKPOINT_FIELDS = ("k_a_rad_per_m", "k_b_rad_per_m", "k_c_rad_per_m", "k_d_rad_per_m", "k_e_rad_per_m")
FILTER_FIELDS = tuple(f.name for f in fields(FilterParameters))
VEHICLE_FIELDS = tuple(f.name for f in fields(VehicleParameters))


def _reject_unknown(values: dict[str, Any], known: tuple[str, ...], what: str) -> None:
    reject_unknown(values, known, what)
