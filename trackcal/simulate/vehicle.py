"""Time-domain simulation of the vehicle over the rail profile.

Two models:

* ``quarter_bogie``: the paper's 2-DOF model (eq. 9, matrices from
  :func:`trackcal.model.vehicle.quarter_bogie_matrices`), one independent copy under
  each of the four wheels, each fed with the profile of its own rail at
  its own position;
* ``bogie``: :func:`trackcal.model.bogie.bogie_system`, two axles at the wheelbase,
  bogie frame bounce, pitch and roll, car body on the secondary
  suspension, a track mass under each wheel, linearised Hertz contact.

Both are linear and time-invariant between changes of track stiffness;
:func:`trackcal.model.lti.discretise_foh` makes them exact for inputs linear
between internal samples, and one discretisation is cached for each set of
stiffness factors met under the wheels. The state starts at the static
equilibrium on the profile under the wheels (the train standing at the
start), or moving at the lead-in speed after a run-in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg

from trackcal.model.bogie import WHEELS, BogieParameters, bogie_system
from trackcal.model.gridding import axle_offset_along_travel_m
from trackcal.model.lti import SecondOrderSystem, discretise_foh, simulate_switched
from trackcal.model.parameters import VehicleParameters
from trackcal.model.vehicle import quarter_bogie_matrices
from trackcal.simulate.sensor import acquisition_state_space
from trackcal.simulate.track import TrackProfile

__all__ = ["quarter_bogie_system", "vehicle_system", "VehicleResponse", "simulate_vehicle", "wheel_offsets_m"]


def quarter_bogie_system(
    vehicle: VehicleParameters, stiffness_factors: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
) -> SecondOrderSystem:
    """Four independent quarter-bogies (one per wheel, order of :data:`trackcal.model.bogie.WHEELS`).

    Degrees of freedom ``(x1, x2)`` per wheel; inputs: rail height under each
    wheel [m]; outputs: ``x1''`` of each wheel [m/s^2]. ``k1`` of wheel j is
    multiplied by ``stiffness_factors[j]``.
    """
    blocks_m, blocks_c, blocks_k, blocks_f = [], [], [], []
    for factor in stiffness_factors:
        m, c, k, f = quarter_bogie_matrices(vehicle.replace(k1_N_per_m=float(vehicle.k1_N_per_m) * factor))
        blocks_m.append(m)
        blocks_c.append(c)
        blocks_k.append(k)
        blocks_f.append(f[:, None])
    count = len(stiffness_factors)
    accel = np.zeros((count, 2 * count))
    accel[np.arange(count), 2 * np.arange(count)] = 1.0
    return SecondOrderSystem(
        mass=linalg.block_diag(*blocks_m),
        damping=linalg.block_diag(*blocks_c),
        stiffness=linalg.block_diag(*blocks_k),
        input_matrix=linalg.block_diag(*blocks_f),
        displacement_outputs=np.zeros((count, 2 * count)),
        acceleration_outputs=accel,
    )


def vehicle_system(
    model: VehicleParameters | BogieParameters, stiffness_factors: tuple[float, ...]
) -> SecondOrderSystem:
    """The simulated system of either model, inputs and outputs in the order of :data:`WHEELS`."""
    if isinstance(model, BogieParameters):
        return bogie_system(model, stiffness_factors)[0]
    return quarter_bogie_system(model, stiffness_factors)


def wheel_offsets_m(model: VehicleParameters | BogieParameters) -> np.ndarray:
    """Distance of each wheel behind the leading axle [m], order of :data:`WHEELS`."""
    return np.array([-axle_offset_along_travel_m(axle, model.wheelbase_m) for axle, _ in WHEELS])


@dataclass
class VehicleResponse:
    """Simulated outputs at the output samples (every ``output_stride``-th internal sample).

    ``acceleration_m_per_s2``: true axle-box accelerations, order of
    :data:`WHEELS`; ``acquired_m_per_s2``: the channels after gain and
    analog chain (None without an acquisition); ``wheel_milepost_m`` and
    ``wheel_input_m`` at the output samples too.
    """

    time_s: np.ndarray
    acceleration_m_per_s2: np.ndarray  # (J, 4)
    acquired_m_per_s2: np.ndarray | None  # (J, channels)
    wheel_milepost_m: np.ndarray  # (J, 4)
    wheel_input_m: np.ndarray  # (J, 4)
    distinct_systems: int


def simulate_vehicle(
    model: VehicleParameters | BogieParameters,
    track: TrackProfile,
    time_s: np.ndarray,
    leading_milepost_m: np.ndarray,
    *,
    acquisition: tuple[np.ndarray, np.ndarray, object] | None = None,
    output_stride: int = 1,
    direction: int = 1,
) -> VehicleResponse:
    """Axle-box accelerations over the track for a given motion of the leading axle.

    Parameters
    ----------
    model
        Quarter-bogie (:class:`VehicleParameters`) or bogie (:class:`BogieParameters`).
    track
        Rail profiles and track stiffness along the line.
    time_s
        Uniform internal time grid [s].
    leading_milepost_m
        Milepost of the leading axle at each time [m].
    acquisition
        ``(selection, gains, chain)`` of
        :func:`trackcal.simulate.sensor.acquisition_state_space`: simulate
        the channels' analog chains in series with the vehicle.
    output_stride
        Outputs at every ``output_stride``-th sample (the sampling of the
        acquisition).
    direction
        +1 when the vehicle runs towards growing mileposts, -1 otherwise:
        the other wheels trail the leading axle, at lower mileposts in the
        first case and higher ones in the second.

    Returns
    -------
    VehicleResponse
    """
    time_s = np.asarray(time_s, dtype=float)
    step = float(time_s[1] - time_s[0])
    offsets = wheel_offsets_m(model)
    wheel_s = np.asarray(leading_milepost_m, dtype=float)[:, None] - direction * offsets[None, :]
    inputs = np.column_stack([track.wheel_input(rail, wheel_s[:, j]) for j, (_, rail) in enumerate(WHEELS)])
    # which piece of constant stiffness is under each wheel, as one integer per step: sorting
    # integers finds the distinct systems much faster than sorting rows of factors
    sections = np.column_stack([track.stiffness_section(wheel_s[:-1, j]) for j in range(len(WHEELS))]).astype(np.int64)
    base = np.int64(track.stiffness_values.size)
    if base ** len(WHEELS) >= np.iinfo(np.int64).max:
        raise ValueError(f"too many pieces of track stiffness ({base}) to index")
    keys = ((sections[:, 0] * base + sections[:, 1]) * base + sections[:, 2]) * base + sections[:, 3]
    _, first_step, index = np.unique(keys, return_index=True, return_inverse=True)
    index = index.ravel()
    distinct = track.stiffness_values[sections[first_step]]  # (systems, 4) factors

    def state_space(row: tuple[float, ...]):
        vehicle = vehicle_system(model, row).state_space()
        return vehicle if acquisition is None else acquisition_state_space(vehicle, *acquisition)

    systems = [discretise_foh(state_space(tuple(row)), step) for row in distinct]
    first = vehicle_system(model, tuple(track.stiffness_factor(wheel_s[0])))
    q0 = first.static_response(inputs[0])  # standing (or run-in) at static equilibrium; filters at rest
    x0 = np.zeros(systems[0].phi.shape[0])
    x0[: q0.size] = q0
    outputs, _ = simulate_switched(systems, index, inputs, x0, output_stride=output_stride)
    channels = 0 if acquisition is None else np.asarray(acquisition[0]).shape[0]
    sampled = slice(None, None, output_stride)
    return VehicleResponse(
        time_s=time_s[sampled],
        acceleration_m_per_s2=outputs[:, channels:],
        acquired_m_per_s2=outputs[:, :channels] if channels else None,
        wheel_milepost_m=wheel_s[sampled],
        wheel_input_m=inputs[sampled],
        distinct_systems=len(systems),
    )
