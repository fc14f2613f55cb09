"""Model variants that can be calibrated: the faithful paper model and a sensor model.

Each variant names its parameters (:class:`trackcal.calib.parameterisation.ParameterSpec`)
and gives its forward operator ``Z(k) = F(X1(k); parameters)`` written once
against :class:`trackcal.model.ops.Ops`, so that the same definition is evaluated in
numpy and symbolically in CasADi.

``paper``
    The paper's chain, exactly: ``Z = H1(v k) L(k) P(k) X1`` by
    :func:`trackcal.model.spectral.forward_parts` (eqs. 4-6, 11, 12), with the 11
    filter/phase parameters of Table 2 and the uncertain vehicle parameters
    k1, c2 of Table 3. L and P are smoothed with a documented width.
``sensor``
    A physically grounded alternative: instead of an empirical gain and a
    phase replaced beyond k_phi0, the inverse of what distorted the signal,
    acting in *time* frequency ``omega = v k``: the accelerometer's
    first-order high-pass (corner ``sensor_corner_hz``) and optionally a
    second first-order corner (the acquisition's AC coupling) at
    ``second_corner_ratio`` times the first (0 = absent, at most 1: the
    ratio keeps the two corners from swapping labels, which would make the
    optimum non-unique), a sensitivity ``gain``, and the
    same quarter-bogie H1. ``Z = gain * S^-1(v k) * H1(v k) * X1`` (faded
    out beyond ``longest_wavelength_m`` and below ``lowest_frequency_hz``,
    both fixed: there the inverse would only amplify noise and drift) with, for
    each corner, ``S^-1 = (i w + w_c) / (i w) = 1 - i w_c / w`` (numpy's DFT
    convention, d/dt -> +i w). Four parameters where the paper has 11, and
    they carry over between speeds because they act at ``omega = v k``.

Both variants share the GPS position offset that the calibration problem
applies on top (:mod:`trackcal.calib.problem`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping


from trackcal.calib.parameterisation import ParameterSpec
from trackcal.model.names import unknown_name_message
from trackcal.model.parameters import FILTER_FIELDS, VehicleParameters
from trackcal.model.variants import (
    SENSOR_LONGEST_WAVELENGTH_M,
    SENSOR_LOWEST_FREQUENCY_HZ,
    paper_forward_parts,
    sensor_forward_parts,
    sensor_inverse_parts,
)

__all__ = [
    "Variant",
    "PAPER",
    "SENSOR",
    "VARIANTS",
    "get_variant",
    "sensor_inverse_parts",
    "DEFAULT_VARIANT",
]

BREAKPOINTS = ("k_a_rad_per_m", "k_b_rad_per_m", "k_c_rad_per_m", "k_d_rad_per_m", "k_e_rad_per_m")
VEHICLE_FREE = ("k1_N_per_m", "c2_N_s_per_m")
#: Factor either side of the run.yaml (or Table 3) value that bounds k1 and c2.
VEHICLE_BOUND_FACTOR = 10.0


@dataclass(frozen=True)
class Variant:
    """A calibratable model.

    Attributes
    ----------
    name
        ``paper`` or ``sensor``.
    description
        One line for reports.
    default_free
        Parameters free unless the caller says otherwise.
    ordered
        Groups of parameters that must increase strictly.
    make_specs
        ``(rail, vehicle, initial) -> list[ParameterSpec]``; ``initial`` are
        optional start values by name.
    forward
        ``(re, im, k, speed, values, vehicle, width, ops) -> (re, im)``.
    """

    name: str
    description: str
    default_free: tuple[str, ...]
    ordered: tuple[tuple[str, ...], ...]
    make_specs: Callable[[str, VehicleParameters, Mapping[str, float]], list[ParameterSpec]]
    forward: Callable[..., tuple[Any, Any]]

    def specs(
        self, rail: str, vehicle: VehicleParameters, initial: Mapping[str, float] | None = None
    ) -> list[ParameterSpec]:
        """The variant's parameters for one rail, with their start values, bounds and transforms.

        Parameters
        ----------
        rail : str
            ``left`` or ``right``: selects the paper variant's Table 2 column for the start values.
        vehicle : VehicleParameters
            Quarter-bogie; k1 [N/m] and c2 [N s/m] are the centres of their bounds.
        initial : mapping of str to float, optional
            Start values by name replacing the defaults; a name the variant does not have is an error
            suggesting the closest.

        Returns
        -------
        list of ParameterSpec
            Every parameter of the variant, in its order.
        """
        specs = self.make_specs(rail, vehicle, dict(initial or {}))
        known = [spec.name for spec in specs]
        for name in initial or {}:
            if name not in known:
                raise ValueError(unknown_name_message(name, known, f"parameter of variant {self.name!r}"))
        return specs


def _vehicle_specs(vehicle: VehicleParameters, initial: Mapping[str, float]) -> list[ParameterSpec]:
    k1 = float(vehicle.k1_N_per_m)
    c2 = float(vehicle.c2_N_s_per_m)
    f = VEHICLE_BOUND_FACTOR
    return [
        ParameterSpec(
            "k1_N_per_m", float(initial.get("k1_N_per_m", k1)), k1 / f, k1 * f, "log", "vertical track stiffness k1"
        ),
        ParameterSpec(
            "c2_N_s_per_m", float(initial.get("c2_N_s_per_m", c2)), c2 / f, c2 * f, "log", "primary damping c2"
        ),
    ]


# ---------------------------------------------------------------- paper
_PAPER_BOUNDS = {
    "k_a_rad_per_m": (0.002, 0.5),
    "k_b_rad_per_m": (0.003, 0.8),
    "k_c_rad_per_m": (0.004, 1.2),
    "k_d_rad_per_m": (0.02, 2.0),
    "k_e_rad_per_m": (0.05, 3.0),
    "gain_1": (0.0, 5.0),
    "gain_2": (0.0, 5.0),
    "gain_3": (0.0, 5.0),
    "phase_cutoff_rad_per_m": (0.0, 3.5),
    "phase_slope_m": (-5.0, 5.0),
    "phase_offset_rad": (-math.pi, math.pi),
}
_PAPER_DESCRIPTIONS = {
    "k_a_rad_per_m": "breakpoint kA of L(k)",
    "k_b_rad_per_m": "breakpoint kB of L(k)",
    "k_c_rad_per_m": "breakpoint kC of L(k)",
    "k_d_rad_per_m": "breakpoint kD of L(k)",
    "k_e_rad_per_m": "breakpoint kE of L(k)",
    "gain_1": "gain L1",
    "gain_2": "gain L2",
    "gain_3": "gain L3",
    "phase_cutoff_rad_per_m": "phase cut-off k_phi0",
    "phase_slope_m": "phase slope a (paper's convention)",
    "phase_offset_rad": "phase offset b (paper's convention)",
}


def _paper_specs(rail: str, vehicle: VehicleParameters, initial: Mapping[str, float]) -> list[ParameterSpec]:
    missing = [name for name in FILTER_FIELDS if name not in initial]
    if missing:
        raise ValueError(
            f"the paper variant starts from given values of L(k) and P(k); missing: {', '.join(missing)} "
            "(the paper's Table 2 of the rail: trackcal.io.paramfile.table2_filters())"
        )
    specs = []
    for name in FILTER_FIELDS:
        lower, upper = _PAPER_BOUNDS[name]
        transform = "ordered" if name in BREAKPOINTS else "identity"
        specs.append(ParameterSpec(name, float(initial[name]), lower, upper, transform, _PAPER_DESCRIPTIONS[name]))
    return specs + _vehicle_specs(vehicle, initial)


PAPER = Variant(
    name="paper",
    description="paper's model: Z = H1(v k) L(k) P(k) X1 (eqs. 4-6, 11-12), L and P smoothed",
    # kA, kB, kC and L1 act only below k = 0.09 rad/m (wavelengths over 70 m), outside
    # the default band (see trackcal.calib.identifiability and the report): frozen by default.
    default_free=(
        "k_d_rad_per_m",
        "k_e_rad_per_m",
        "gain_2",
        "gain_3",
        "phase_cutoff_rad_per_m",
        "phase_slope_m",
        "phase_offset_rad",
        "k1_N_per_m",
        "c2_N_s_per_m",
    ),
    ordered=(BREAKPOINTS,),
    make_specs=_paper_specs,
    forward=paper_forward_parts,
)


# ---------------------------------------------------------------- sensor
def _sensor_specs(rail: str, vehicle: VehicleParameters, initial: Mapping[str, float]) -> list[ParameterSpec]:
    return [
        ParameterSpec(
            "sensor_corner_hz",
            float(initial.get("sensor_corner_hz", 0.5)),
            0.02,
            5.0,
            "log",
            "accelerometer high-pass corner",
        ),
        ParameterSpec(
            "second_corner_ratio",
            float(initial.get("second_corner_ratio", 0.0)),
            0.0,
            1.0,
            "identity",
            "second high-pass corner / sensor corner (0 = none)",
        ),
        ParameterSpec("gain", float(initial.get("gain", 1.0)), 0.2, 5.0, "identity", "sensitivity correction"),
        ParameterSpec(
            "longest_wavelength_m",
            float(initial.get("longest_wavelength_m", SENSOR_LONGEST_WAVELENGTH_M)),
            20.0,
            5000.0,
            "identity",
            "beyond it the output fades out (fixed, not fitted)",
        ),
        ParameterSpec(
            "lowest_frequency_hz",
            float(initial.get("lowest_frequency_hz", SENSOR_LOWEST_FREQUENCY_HZ)),
            1e-3,
            1.0,
            "identity",
            "below it the inverse high-pass fades out (fixed, not fitted)",
        ),
    ] + _vehicle_specs(vehicle, initial)


SENSOR = Variant(
    name="sensor",
    description="sensor model: Z = gain (1 - i w_c/w) H1(w) X1 at w = v k (first-order high-pass inverted)",
    # Both corners free: on a simulated second-order (Butterworth) sensor the second
    # corner cut the validation error 3x; on a first-order sensor it goes to 0.
    default_free=("sensor_corner_hz", "second_corner_ratio", "gain", "k1_N_per_m", "c2_N_s_per_m", "position_offset_m"),
    ordered=(),
    make_specs=_sensor_specs,
    forward=sensor_forward_parts,
)

VARIANTS: dict[str, Variant] = {"paper": PAPER, "sensor": SENSOR}
#: The default variant of a calibration. ``sensor``: on simulated runs whose truth is
#: not the fitted model (time-domain quarter-bogie, causal sensor high-pass of first
#: or second order, polynomial baseline, speed 9-15 m/s, GPS offset 1 m) its error
#: on validation windows away from the stretch (and at other speeds) was 2-10x lower
#: than the calibrated paper model's (benchmarks/bench_calibration.py prints the
#: figures). The paper model stays available as ``paper``.
DEFAULT_VARIANT = "sensor"


def get_variant(name: str | Variant) -> Variant:
    """The variant called ``name`` (``paper`` or ``sensor``).

    Parameters
    ----------
    name : str or Variant
        The variant's name, or a variant (returned as it is).

    Returns
    -------
    Variant
        The variant; an unknown name raises ``ValueError`` suggesting the closest.
    """
    if isinstance(name, Variant):
        return name
    try:
        return VARIANTS[name]
    except KeyError:
        raise ValueError(unknown_name_message(name, tuple(VARIANTS), "model variant")) from None
