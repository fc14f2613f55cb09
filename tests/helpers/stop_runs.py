"""A synthetic run through a station stop, simulated in time (not by the chain under test).

A random rail profile (German low-disturbance spectrum, 2-150 m), the
train from rest to a cruise, braking to a stop, standing, pulling away and
braking to rest (:func:`trackcal.simulate.motion.plan_motion`: exact
kinematics at constant acceleration), the Table 3 quarter-bogie driven by
the rail height under the wheel in the time domain at 400 Hz
(``scipy.signal.lsim`` in :func:`trackcal.calib.synthetic.quarter_bogie_response`)
and differentiated twice (central differences), its axle-box acceleration through a causal
first-order high-pass (the accelerometer's lower corner, bilinear) and a
zero-phase anti-alias low-pass at 35 Hz (the lower mass rings near 55 Hz,
above the 50 Hz Nyquist frequency), then every fourth sample (100 Hz). Positions and speeds are the true ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, sosfiltfilt

from trackcal.calib.synthetic import first_order_highpass, german_profile, quarter_bogie_response
from trackcal.model.parameters import VehicleParameters
from trackcal.simulate.config import Speed, SpeedTarget, Stop
from trackcal.simulate.motion import plan_motion

SIMULATION_RATE_HZ = 400.0
SAMPLE_RATE_HZ = 100.0
PROFILE_SPACING_M = 0.05


@dataclass
class StopRun:
    time_s: np.ndarray
    acceleration_m_per_s2: np.ndarray
    milepost_m: np.ndarray
    speed_m_per_s: np.ndarray
    profile_milepost_m: np.ndarray
    profile_m: np.ndarray
    stop_milepost_m: float


def _axle_acceleration(time_s: np.ndarray, rail_z_m: np.ndarray, vehicle: VehicleParameters) -> np.ndarray:
    """Acceleration of the lower mass of eq. (9) driven by z(t), from static equilibrium: the second central
    difference of the lsim displacement (at 400 Hz its relative error is (w h)^2 / 12: 2e-5 at 1 Hz, 6e-3 at 20 Hz)."""
    x1 = quarter_bogie_response(time_s, rail_z_m, vehicle)
    step = time_s[1] - time_s[0]
    acceleration = np.empty_like(x1)
    acceleration[1:-1] = (x1[2:] - 2.0 * x1[1:-1] + x1[:-2]) / step**2
    acceleration[0], acceleration[-1] = acceleration[1], acceleration[-2]
    return acceleration


def stop_run(
    acceleration_m_per_s2: float,
    vehicle: VehicleParameters,
    *,
    sensor_corner_hz: float = 0.3,
    cruise_m_per_s: float = 12.0,
    length_m: float = 800.0,
    stop_milepost_m: float = 400.0,
    dwell_s: float = 10.0,
    noise_m_per_s2: float = 0.0,
    seed: int = 17,
    longest_m: float = 60.0,
) -> StopRun:
    """A run from rest at 0 m, through a stop at ``stop_milepost_m``, to rest at ``length_m - 20`` m."""
    rng = np.random.default_rng(seed)
    profile = german_profile(length_m + 40.0, PROFILE_SPACING_M, rng, shortest_m=2.0, longest_m=longest_m)
    profile_milepost = -20.0 + PROFILE_SPACING_M * np.arange(profile.size)
    speed = Speed(
        start_milepost_m=0.0,
        end_milepost_m=length_m - 20.0,
        dwell_start_s=5.0,
        dwell_end_s=5.0,
        acceleration_m_per_s2=acceleration_m_per_s2,
        braking_m_per_s2=acceleration_m_per_s2,
        targets=[SpeedTarget(from_m=0.0, speed_kmh=3.6 * cruise_m_per_s)],
        stops=[Stop(milepost_m=stop_milepost_m, dwell_s=dwell_s)],
    )
    motion = plan_motion(speed)
    fine_time = np.arange(0.0, motion.duration_s, 1.0 / SIMULATION_RATE_HZ)
    milepost, velocity = motion.state(motion.recording_start_s + fine_time)
    rail = np.interp(milepost, profile_milepost, profile)
    acceleration = first_order_highpass(
        _axle_acceleration(fine_time, rail, vehicle), SIMULATION_RATE_HZ, sensor_corner_hz
    )
    # an ideal acquisition: zero-phase anti-alias below the 100 Hz Nyquist (the lower mass rings near 55 Hz)
    acceleration = sosfiltfilt(butter(6, 35.0, fs=SIMULATION_RATE_HZ, output="sos"), acceleration)
    step = int(round(SIMULATION_RATE_HZ / SAMPLE_RATE_HZ))
    acceleration = acceleration[::step] + noise_m_per_s2 * rng.standard_normal(fine_time[::step].size)
    return StopRun(
        fine_time[::step], acceleration, milepost[::step], velocity[::step], profile_milepost, profile, stop_milepost_m
    )
