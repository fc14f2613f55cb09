"""The speed profile: limits obeyed, stops kept, and time and distance consistent."""

from __future__ import annotations

import numpy as np
import pytest

from trackcal.simulate.config import Speed
from trackcal.simulate.motion import plan_motion


def speed(**changes):
    values = dict(
        start_milepost_m=0.0,
        end_milepost_m=2000.0,
        acceleration_m_per_s2=1.0,
        braking_m_per_s2=1.2,
        dwell_start_s=5.0,
        dwell_end_s=4.0,
        targets=[
            {"from_m": 0.0, "speed_kmh": 50.0},
            {"from_m": 700.0, "speed_kmh": 70.0},
            {"from_m": 1300.0, "speed_kmh": 40.0},
        ],
    )
    values.update(changes)
    return Speed.model_validate(values)


def sampled(motion, rate_hz=200.0):
    t = motion.recording_start_s + np.arange(0.0, motion.duration_s, 1.0 / rate_hz)
    s, v = motion.state(t)
    return t, s, v


def test_limits_targets_and_rest_at_the_ends():
    spec = speed()
    motion = plan_motion(spec)
    t, s, v = sampled(motion)
    a = np.diff(v) / np.diff(t)
    assert np.max(a) <= 1.0 + 1e-6 and np.min(a) >= -1.2 - 1e-6
    target = np.where(s < 700, 50, np.where(s < 1300, 70, 40)) / 3.6
    assert np.all(v <= target + 1e-9)
    assert v.max() == pytest.approx(70 / 3.6, rel=1e-9)
    # standing at the start for its dwell, and at the end
    # exact: standing still, position and speed are set to zero, not integrated
    assert np.all(s[t < 5.0] == 0.0) and np.all(v[t < 5.0] == 0.0)
    # exact: at the end the speed is set to zero, not integrated
    assert s[-1] == pytest.approx(2000.0, abs=1e-9) and v[-1] == 0.0
    assert np.all(s[t > motion.duration_s - 4.0 + 0.01] == pytest.approx(2000.0, abs=1e-9))
    # braking ends exactly at the lower target, not after it
    assert v[np.searchsorted(s, 1300.0)] == pytest.approx(40 / 3.6, abs=0.01)


def test_distance_is_the_integral_of_speed():
    motion = plan_motion(speed())
    t, s, v = sampled(motion, rate_hz=1000.0)
    travelled = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    assert np.max(np.abs(travelled - (s - s[0]))) < 1e-3  # trapezoid error of the speed ramps
    # time table against the kinematics of the first acceleration: s = a (t - 5)^2 / 2
    early = (t > 5.0) & (t < 5.0 + 50 / 3.6 - 0.01)
    np.testing.assert_allclose(s[early], 0.5 * (t[early] - 5.0) ** 2, atol=1e-9)


def test_intermediate_stop_and_moving_start():
    spec = speed(stops=[{"milepost_m": 1000.0, "dwell_s": 20.0}])
    t, s, v = sampled(plan_motion(spec))
    at_stop = np.abs(s - 1000.0) < 1e-9
    assert at_stop.sum() / 200.0 == pytest.approx(20.0, abs=0.02)
    assert np.all(v[at_stop] < 1e-6)
    moving = plan_motion(speed(start_speed_kmh=50.0, lead_in_s=10.0))
    assert moving.recording_start_s == pytest.approx(10.0, abs=1e-6)
    s0, v0 = moving.state(np.array([moving.recording_start_s]))
    assert s0[0] == pytest.approx(0.0, abs=1e-6) and v0[0] == pytest.approx(50 / 3.6)
    assert moving.milepost_m[0] == pytest.approx(-50 / 3.6 * 10.0)


def test_unreachable_speeds_are_errors():
    with pytest.raises(ValueError, match="cannot be reached"):
        plan_motion(speed(end_milepost_m=30.0, end_speed_kmh=50.0, targets=[{"from_m": 0.0, "speed_kmh": 60.0}]))
