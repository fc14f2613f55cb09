"""A richer vertical bogie model than the paper's quarter-bogie, as a linear mechanical system.

Degrees of freedom (vertical plane and roll; small motions about static
equilibrium, z up, x forward, y to the left):

* car body share carried by this bogie: bounce ``zc`` and roll ``phic``
  (left out when ``car_body_mass_kg`` is 0);
* bogie frame: bounce ``zb``, pitch ``thetab``, roll ``phib``;
* two wheelsets (axle 1 leading at ``x = +wheelbase/2``, axle 2 at
  ``-wheelbase/2``): bounce ``zw`` and roll ``phiw`` each;
* a track mass under each of the four wheels: ``zt`` (left out with
  ``rigid_track``).

Connections: primary suspension (spring and damper per axle box, at
``y = +-primary_half_spacing_m``), secondary suspension (per side, at
``y = +-secondary_half_spacing_m``, bogie centre to car body), linearised
Hertz contact (spring per wheel, at ``y = +-contact_half_spacing_m``,
between the wheel and the rail head = track mass + rail irregularity) and
the track (spring and damper per wheel, track mass to ground).

The vertical displacement of a body point at ``(x, y)`` is
``z - x theta + y phi`` (pitch positive nose-down for x forward). Each
spring or damper contributes ``k g^T g`` to K (``c g^T g`` to C) where the
elongation is ``g q - h u``; the contact springs carry the rail inputs
through ``E = sum k g^T h``.

Inputs ``u`` and outputs are ordered (axle 1 left, axle 1 right, axle 2
left, axle 2 right). The outputs are the vertical accelerations of the axle
boxes at ``y = +-accelerometer_half_spacing_m``: ``zw'' +- b phiw''``.

Reduction to the paper's model: with no car body, a rigid track and equal
inputs under all four wheels, the response of a wheel is that of the
quarter-bogie of :mod:`trackcal.model.vehicle` with ``m1 = wheelset/2``,
``m2 = bogie frame/4``, ``k1 = contact stiffness``, ``k2``, ``c2`` = one
primary spring and damper (``tests/unit/test_bogie.py``).
:meth:`BogieParameters.equivalent_quarter_bogie` gives the quarter-bogie a
processing chain would assume for this bogie (rigid secondary suspension).

Defaults describe a tram of the paper's Table 3 class (a Vossloh 4100 of
Alicante line 1, metre gauge): masses split so that
``(bogie frame + car body share) / 4 = 8362.5 kg`` and
``wheelset / 2 = 130 kg``, primary 4.5e5 N/m and 3e4 N s/m per axle box,
and the track stiffness chosen so that track and Hertz contact in series
give Table 3's k1 = 1.55e7 N/m. Inertias, the secondary suspension, the
track mass and damping and the lateral spacings are assumptions of this
toolkit, stated here: air-spring secondary of 3e5 N/m and 2e4 N s/m per
side, track mass 60 kg and track damping 4e4 N s/m per wheel.

References
----------
.. [1] Real et al., Journal of Vibroengineering, eqs. (7)-(9), Table 3.
.. [2] S. Iwnicki (ed.), Handbook of Railway Vehicle Dynamics, CRC 2006,
   ch. 6-7 (suspension and track models).
.. [3] K. L. Knothe, S. L. Grassie, "Modelling of railway track and
   vehicle/track interaction at high frequencies", Vehicle System Dynamics
   22 (1993): track as mass-spring-damper under each wheel.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields

import numpy as np

from trackcal.model.lti import SecondOrderSystem
from trackcal.model.parameters import VehicleParameters
from trackcal.model.rails import RAILS
from trackcal.model.vehicle import hertz_stiffness_grassie, series_stiffness

__all__ = ["BogieParameters", "BOGIE_FIELDS", "STANDARD_GRAVITY_M_PER_S2", "bogie_system", "WHEELS"]

STANDARD_GRAVITY_M_PER_S2 = 9.80665
#: (axle, rail) of inputs and outputs, in order.
WHEELS = ((1, "left"), (1, "right"), (2, "left"), (2, "right"))


@dataclass(frozen=True)
class BogieParameters:
    """Parameters of the bogie of :func:`bogie_system` (per axle box, per side or per wheel as named).

    Attributes
    ----------
    wheelset_mass_kg
        One wheelset with its axle boxes [kg].
    wheelset_roll_inertia_kg_m2
        Of a wheelset about the track axis [kg m^2].
    bogie_frame_mass_kg, bogie_pitch_inertia_kg_m2, bogie_roll_inertia_kg_m2
        Bogie frame [kg], [kg m^2].
    car_body_mass_kg, car_body_roll_inertia_kg_m2
        The share of the car body carried by this bogie [kg], [kg m^2];
        mass 0 leaves the car body out.
    primary_stiffness_N_per_m, primary_damping_N_s_per_m
        Per axle box (four per bogie).
    secondary_stiffness_N_per_m, secondary_damping_N_s_per_m
        Per side (two per bogie).
    track_stiffness_N_per_m, track_damping_N_s_per_m, track_mass_kg
        Under each wheel; the track mass moves with the rail head.
    rigid_track
        True: no track masses, the contact spring sits on the rail
        irregularity directly (infinitely stiff track).
    contact_stiffness_N_per_m
        Linearised Hertz stiffness per wheel; None: Grassie's formula
        (:func:`trackcal.model.vehicle.hertz_stiffness_grassie`) at the static wheel
        load and the radii below.
    wheel_radius_m, rail_radius_m
        Rolling radius of the wheel and transverse radius of the rail head [m].
    wheelbase_m
        Axle spacing [m].
    contact_half_spacing_m, primary_half_spacing_m, secondary_half_spacing_m, accelerometer_half_spacing_m
        Lateral distances from the track axis [m] of the wheel-rail contacts
        (half the distance between contact points: 0.53 m on metre gauge),
        the primary springs, the secondary springs and the accelerometers.
    """

    wheelset_mass_kg: float = 260.0
    wheelset_roll_inertia_kg_m2: float = 65.0
    bogie_frame_mass_kg: float = 3450.0
    bogie_pitch_inertia_kg_m2: float = 1900.0
    bogie_roll_inertia_kg_m2: float = 1700.0
    car_body_mass_kg: float = 30000.0
    car_body_roll_inertia_kg_m2: float = 43000.0
    primary_stiffness_N_per_m: float = 4.5e5
    primary_damping_N_s_per_m: float = 30000.0
    secondary_stiffness_N_per_m: float = 3.0e5
    secondary_damping_N_s_per_m: float = 2.0e4
    track_stiffness_N_per_m: float = 1.569e7
    track_damping_N_s_per_m: float = 4.0e4
    track_mass_kg: float = 60.0
    rigid_track: bool = False
    contact_stiffness_N_per_m: float | None = None
    wheel_radius_m: float = 0.34
    rail_radius_m: float = 0.30
    wheelbase_m: float = 1.8
    contact_half_spacing_m: float = 0.53
    primary_half_spacing_m: float = 0.75
    secondary_half_spacing_m: float = 0.9
    accelerometer_half_spacing_m: float = 0.75

    def check(self) -> "BogieParameters":
        """Raise ``ValueError`` unless the values make a valid bogie.

        All finite; masses, inertias, stiffnesses and lengths positive (car body, track and dampings may be 0);
        a flexible track needs a track mass and stiffness, a car body a secondary stiffness and a roll inertia.

        Returns
        -------
        BogieParameters
            ``self``, so that a check can be chained.
        """
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("rigid_track",) or value is None:
                continue
            if not np.isfinite(value):
                raise ValueError(f"bogie parameter {f.name} must be finite, got {value!r}")
            may_be_zero = f.name.startswith("car_body") or f.name.startswith("track_") or "damping" in f.name
            if value < 0 or (value == 0 and not may_be_zero):
                raise ValueError(
                    f"bogie parameter {f.name} must be {'>= 0' if may_be_zero else 'positive'}, got {value!r}"
                )
        if not self.rigid_track:
            if not self.track_mass_kg > 0 or not self.track_stiffness_N_per_m > 0:
                raise ValueError(
                    "a flexible track needs track_mass_kg > 0 and track_stiffness_N_per_m > 0 (or rigid_track: true)"
                )
        if self.car_body_mass_kg > 0 and not self.secondary_stiffness_N_per_m > 0:
            raise ValueError("a car body needs secondary_stiffness_N_per_m > 0")
        if self.car_body_mass_kg > 0 and not self.car_body_roll_inertia_kg_m2 > 0:
            raise ValueError("a car body needs car_body_roll_inertia_kg_m2 > 0")
        return self

    def replace(self, **changes: object) -> "BogieParameters":
        """A copy with some fields changed (:func:`dataclasses.replace`).

        Parameters
        ----------
        **changes
            Field name -> new value, in the field's unit; an unknown name raises ``TypeError``.

        Returns
        -------
        BogieParameters
            The new bogie (not checked).
        """
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, object]:
        """The values by field name.

        Returns
        -------
        dict of str to object
            Field name (with its unit) -> value, in the order of :data:`BOGIE_FIELDS`.
        """
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @property
    def has_car_body(self) -> bool:
        """Whether the car body is modelled (``car_body_mass_kg > 0``)."""
        return self.car_body_mass_kg > 0

    def static_wheel_load_N(self) -> float:
        """Weight carried by one wheel-rail contact [N] (the track mass's own weight excluded).

        Returns
        -------
        float
            A quarter of the car body share, bogie frame and two wheelsets, times standard gravity [N].
        """
        total = self.car_body_mass_kg + self.bogie_frame_mass_kg + 2 * self.wheelset_mass_kg
        return total * STANDARD_GRAVITY_M_PER_S2 / 4.0

    def contact_stiffness(self) -> float:
        """Linearised Hertz stiffness per wheel [N/m]: the given value or Grassie's at the static load.

        Returns
        -------
        float
            ``contact_stiffness_N_per_m``, or :func:`~trackcal.model.vehicle.hertz_stiffness_grassie` at
            :meth:`static_wheel_load_N` and the two radii [N/m].
        """
        if self.contact_stiffness_N_per_m is not None:
            return float(self.contact_stiffness_N_per_m)
        return hertz_stiffness_grassie(self.static_wheel_load_N(), self.wheel_radius_m, self.rail_radius_m)

    def equivalent_quarter_bogie(self) -> VehicleParameters:
        """The paper's quarter-bogie that lumps this bogie (rigid secondary, massless track).

        ``m1 = wheelset/2``, ``m2 = (frame + car body share)/4``,
        ``k1 = contact in series with track`` (eq. 7), ``k2``, ``c2`` per axle box.

        Returns
        -------
        VehicleParameters
            Masses [kg], stiffnesses [N/m], damping [N s/m] and the wheelbase [m] of the lumped model.
        """
        k1 = (
            self.contact_stiffness()
            if self.rigid_track
            else series_stiffness(self.contact_stiffness(), self.track_stiffness_N_per_m)
        )
        return VehicleParameters(
            m1_kg=self.wheelset_mass_kg / 2.0,
            m2_kg=(self.bogie_frame_mass_kg + self.car_body_mass_kg) / 4.0,
            k1_N_per_m=k1,
            k2_N_per_m=self.primary_stiffness_N_per_m,
            c2_N_s_per_m=self.primary_damping_N_s_per_m,
            wheelbase_m=self.wheelbase_m,
        )


BOGIE_FIELDS = tuple(f.name for f in fields(BogieParameters))


class _Assembler:
    def __init__(self, dof_names: list[str], input_count: int):
        self.index = {name: i for i, name in enumerate(dof_names)}
        n = len(dof_names)
        self.stiffness = np.zeros((n, n))
        self.damping = np.zeros((n, n))
        self.input_matrix = np.zeros((n, input_count))

    def vector(self, terms: dict[str, float]) -> np.ndarray:
        g = np.zeros(len(self.index))
        for name, coefficient in terms.items():
            g[self.index[name]] += coefficient
        return g

    def spring(self, g: np.ndarray, k: float, c: float = 0.0, input_number: int | None = None) -> None:
        self.stiffness += k * np.outer(g, g)
        self.damping += c * np.outer(g, g)
        if input_number is not None:
            self.input_matrix[:, input_number] += k * g


def bogie_system(
    parameters: BogieParameters, track_stiffness_factors: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
) -> tuple[SecondOrderSystem, list[str]]:
    """Mass, damping, stiffness and input matrices of the bogie, with axle-box acceleration outputs.

    Parameters
    ----------
    parameters
        The bogie.
    track_stiffness_factors
        Multipliers of ``track_stiffness_N_per_m`` under each wheel, in the
        order of :data:`WHEELS` (a track stiffness varying along the line).
        With ``rigid_track`` they are ignored.

    Returns
    -------
    system, dof_names
        The system (inputs: rail irregularity [m] under each wheel; outputs:
        axle-box accelerations [m/s^2] in the order of :data:`WHEELS`) and
        the names of its degrees of freedom.
    """
    p = parameters.check()
    if len(track_stiffness_factors) != 4 or not all(f > 0 for f in track_stiffness_factors):
        raise ValueError(f"need four positive track stiffness factors, got {track_stiffness_factors}")
    names: list[str] = []
    masses: list[float] = []
    if p.has_car_body:
        names += ["car_body_bounce", "car_body_roll"]
        masses += [p.car_body_mass_kg, p.car_body_roll_inertia_kg_m2]
    names += ["bogie_bounce", "bogie_pitch", "bogie_roll"]
    masses += [p.bogie_frame_mass_kg, p.bogie_pitch_inertia_kg_m2, p.bogie_roll_inertia_kg_m2]
    for axle in (1, 2):
        names += [f"wheelset{axle}_bounce", f"wheelset{axle}_roll"]
        masses += [p.wheelset_mass_kg, p.wheelset_roll_inertia_kg_m2]
    if not p.rigid_track:
        for axle, rail in WHEELS:
            names.append(f"track{axle}_{rail}")
            masses.append(p.track_mass_kg)
    assembler = _Assembler(names, 4)
    half = 0.5 * p.wheelbase_m
    axle_x = {1: +half, 2: -half}
    side_y = {"left": 1.0, "right": -1.0}

    def bogie_point(x: float, y: float) -> dict[str, float]:
        return {"bogie_bounce": 1.0, "bogie_pitch": -x, "bogie_roll": y}

    def wheelset_point(axle: int, y: float) -> dict[str, float]:
        return {f"wheelset{axle}_bounce": 1.0, f"wheelset{axle}_roll": y}

    # primary suspension: axle box to bogie frame
    for axle, rail in WHEELS:
        y = side_y[rail] * p.primary_half_spacing_m
        g = assembler.vector(bogie_point(axle_x[axle], y)) - assembler.vector(wheelset_point(axle, y))
        assembler.spring(g, p.primary_stiffness_N_per_m, p.primary_damping_N_s_per_m)
    # secondary suspension: bogie centre to car body
    if p.has_car_body:
        for rail in RAILS:
            y = side_y[rail] * p.secondary_half_spacing_m
            g = assembler.vector({"car_body_bounce": 1.0, "car_body_roll": y}) - assembler.vector(bogie_point(0.0, y))
            assembler.spring(g, p.secondary_stiffness_N_per_m, p.secondary_damping_N_s_per_m)
    # contact (wheel to rail head = track mass + irregularity) and track (track mass to ground)
    contact = p.contact_stiffness()
    for number, (axle, rail) in enumerate(WHEELS):
        y = side_y[rail] * p.contact_half_spacing_m
        wheel = assembler.vector(wheelset_point(axle, y))
        if p.rigid_track:
            assembler.spring(wheel, contact, 0.0, input_number=number)
        else:
            track = assembler.vector({f"track{axle}_{rail}": 1.0})
            assembler.spring(wheel - track, contact, 0.0, input_number=number)
            assembler.spring(
                track, p.track_stiffness_N_per_m * track_stiffness_factors[number], p.track_damping_N_s_per_m
            )
    n = len(names)
    accel = np.zeros((4, n))
    for number, (axle, rail) in enumerate(WHEELS):
        accel[number] = assembler.vector(wheelset_point(axle, side_y[rail] * p.accelerometer_half_spacing_m))
    system = SecondOrderSystem(
        mass=np.diag(masses),
        damping=assembler.damping,
        stiffness=assembler.stiffness,
        input_matrix=assembler.input_matrix,
        displacement_outputs=np.zeros((4, n)),
        acceleration_outputs=accel,
    )
    return system, names


def gravity_load(parameters: BogieParameters, dof_names: list[str]) -> np.ndarray:
    """Generalised gravity force [N] on each degree of freedom (-m g on bounce, 0 on rotations).

    Parameters
    ----------
    parameters : BogieParameters
        The bogie (masses are read).
    dof_names : list of str
        Degrees of freedom, as :func:`bogie_system` returns them.

    Returns
    -------
    numpy.ndarray
        (len(dof_names),) force [N] (0 [N m] on rotations), z up.
    """
    p = parameters
    weights = {
        "car_body_bounce": p.car_body_mass_kg,
        "bogie_bounce": p.bogie_frame_mass_kg,
        "wheelset1_bounce": p.wheelset_mass_kg,
        "wheelset2_bounce": p.wheelset_mass_kg,
    }
    for axle, rail in WHEELS:
        weights[f"track{axle}_{rail}"] = p.track_mass_kg
    return np.array([-weights.get(name, 0.0) * STANDARD_GRAVITY_M_PER_S2 for name in dof_names])


__all__.append("gravity_load")
