"""Standstills from the accelerations (trackcal.model.positioning.standstill) and positions through a stop.

The run is tests/helpers/positioning_sim.py's (exact trajectory, 5 Hz GPS with
white noise, a wandering bias and dropouts), which stands 20 s at a stop.
Its accelerations are made here from the true speed: a rolling wheel excites
the axle-box (broadband, its rms growing with speed up to 2 m/s, then level:
0.3 m/s^2), a standing one leaves the sensor noise (0.005 m/s^2 rms, the
0.0005 g of the paper's PCB 354C02). That is the assumption the detector
rests on; the test checks that it finds the standstill to within the window
(0.5 s) whatever the GPS does, and what the positions gain by it.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers.positioning_sim import simulate_run
from trackcal.model.positioning import locate
from trackcal.model.positioning.standstill import standstill_from_acceleration


def _accelerations(run, seed: int = 3) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    rolling = np.minimum(run.true_speed_m_per_s / 2.0, 1.0)
    return {
        name: 0.3 * rolling * rng.standard_normal(run.sample_time_s.size)
        + 0.005 * rng.standard_normal(run.sample_time_s.size)
        for name in ("a1", "a2")
    }


def _stop(run) -> tuple[float, float]:
    """The standstill between moving stretches (not the start's): (first, last) time at speed 0 [s]."""
    standing = run.true_speed_m_per_s <= 1e-3
    moved = np.cumsum(~standing) > 0
    inner = np.flatnonzero(standing & moved)
    inner = inner[inner < np.flatnonzero(~standing)[-1]]
    return float(run.sample_time_s[inner[0]]), float(run.sample_time_s[inner[-1]])


@pytest.fixture(scope="module", params=["gps during the stop", "no gps during the stop"])
def stop_case(request):
    probe = simulate_run(4, dropouts=())
    start, end = _stop(probe)
    dropouts = () if request.param == "gps during the stop" else ((start - 1.0, end - start + 2.0),)
    run = simulate_run(4, dropouts=dropouts)
    return request.param, run, (start, end)


def _locate(run, standing):
    return locate(
        run.fix_time_s,
        run.fix_x_m,
        run.fix_y_m,
        run.sample_time_s,
        reference_x_m=run.reference_x_m,
        reference_y_m=run.reference_y_m,
        reference_milepost_m=run.reference_milepost_m,
        travel=run.travel,
        noise_m=1.5,
        standing=standing,
    )


def test_the_standstill_is_found_from_the_accelerations_with_and_without_gps(stop_case):
    label, run, (start, end) = stop_case
    found = standstill_from_acceleration(run.sample_time_s, _accelerations(run))
    inner = [(a, b) for a, b in found.intervals_s if a > 1.0 and b < run.sample_time_s[-1] - 1.0]
    assert len(inner) == 1, found.intervals_s
    a, b = inner[0]
    # the window (0.5 s) and the slowest rolling (rms below 1.5 x the noise floor: under 0.05 m/s here)
    assert abs(a - start) <= 0.5 and abs(b - end) <= 0.5, (label, a, b, start, end)


def test_positions_through_the_stop_with_the_accelerations(stop_case):
    label, run, (start, end) = stop_case
    found = standstill_from_acceleration(run.sample_time_s, _accelerations(run))
    with_accel = _locate(run, found.standing)
    gps_only = _locate(run, None)
    core = (run.sample_time_s > start + 0.5) & (run.sample_time_s < end - 0.5)
    # standing: speed 0 and the milepost axis frozen (no creep, no jump) while the train stands
    # exact: standing, the speed is set to zero, not estimated
    assert np.all(with_accel.speed_m_per_s[core] == 0.0)
    # exact: standing, the milepost is held (set, not integrated)
    assert np.ptp(with_accel.milepost_m[core]) == 0.0
    if label == "no gps during the stop":
        # without fixes the GPS alone cannot see the stop: the smoother bridges it with motion
        assert np.max(gps_only.speed_m_per_s[core]) > 0.3
    # through the stop the milepost axis stretches only by the GPS's own error of distance (the smoothed |v|
    # is biased up at low speed): from 20 s before the stop to 20 s after it, seeds 4-6, measured +1.1 to +1.6 m
    # with fixes during the stop (GPS alone +0.9 to +1.4 m), +1.7 to +3.2 m without them (GPS alone +3.8 to
    # +15.4 m, creeping 0.1-12 m while the train stands)
    before, after = np.searchsorted(run.sample_time_s, [start - 20.0, end + 20.0])
    true_covered = run.true_milepost_m[after] - run.true_milepost_m[before]
    covered = with_accel.milepost_m[after] - with_accel.milepost_m[before]
    gps_covered = gps_only.milepost_m[after] - gps_only.milepost_m[before]
    limit = 2.0 if label == "gps during the stop" else 4.0
    assert abs(covered - true_covered) < limit, (label, covered, true_covered)
    if label == "no gps during the stop":
        assert abs(gps_covered - true_covered) > 2.0 * abs(covered - true_covered)


def test_no_standstill_on_a_run_that_never_stops():
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 60.0, 0.01)
    found = standstill_from_acceleration(
        t, {"a": 0.3 * rng.standard_normal(t.size) + 0.005 * rng.standard_normal(t.size)}
    )
    assert not np.any(found.standing) and "none" in found.notes[0]
