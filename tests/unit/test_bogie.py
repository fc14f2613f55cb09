"""The richer bogie against known limits: natural frequencies, static deflection, the quarter-bogie.

References independent of the assembly code: single-degree-of-freedom
frequencies sqrt(k/m), weight over stiffness in series, and the paper's
quarter-bogie transfer function H1 of trackcal.model.vehicle (itself proven against
eq. 9 elsewhere).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from trackcal.model.bogie import STANDARD_GRAVITY_M_PER_S2, WHEELS, BogieParameters, bogie_system, gravity_load
from trackcal.model.lti import discretise_foh, frequency_response, simulate_switched
from trackcal.model.parameters import VehicleParameters
from trackcal.model.vehicle import h1, hertz_stiffness_grassie, series_stiffness
from trackcal.io.paramfile import table3_vehicle

G = STANDARD_GRAVITY_M_PER_S2
RIGID = 1e13  # N/m: a contact that does not deflect


def _closest(frequencies: np.ndarray, value: float) -> float:
    return float(frequencies[np.argmin(np.abs(frequencies - value))])


def test_bogie_frame_on_primary_suspension_over_fixed_wheels():
    p = BogieParameters(car_body_mass_kg=0.0, rigid_track=True, contact_stiffness_N_per_m=RIGID)
    system, names = bogie_system(p)
    assert "car_body_bounce" not in names and "track1_left" not in names
    f = system.natural_frequencies_hz()
    k, a, b = p.primary_stiffness_N_per_m, p.wheelbase_m / 2, p.primary_half_spacing_m
    bounce = np.sqrt(4 * k / p.bogie_frame_mass_kg) / (2 * np.pi)
    pitch = np.sqrt(4 * k * a * a / p.bogie_pitch_inertia_kg_m2) / (2 * np.pi)
    roll = np.sqrt(4 * k * b * b / p.bogie_roll_inertia_kg_m2) / (2 * np.pi)
    for expected in (bounce, pitch, roll):
        assert _closest(f, expected) == pytest.approx(expected, rel=1e-6)


def test_car_body_on_secondary_suspension_over_a_fixed_bogie():
    p = BogieParameters(rigid_track=True, contact_stiffness_N_per_m=RIGID, primary_stiffness_N_per_m=RIGID)
    f = bogie_system(p)[0].natural_frequencies_hz()
    bounce = np.sqrt(2 * p.secondary_stiffness_N_per_m / p.car_body_mass_kg) / (2 * np.pi)
    roll = np.sqrt(
        2 * p.secondary_stiffness_N_per_m * p.secondary_half_spacing_m**2 / p.car_body_roll_inertia_kg_m2
    ) / (2 * np.pi)
    assert _closest(f, bounce) == pytest.approx(bounce, rel=1e-6)
    assert _closest(f, roll) == pytest.approx(roll, rel=1e-6)


def test_static_deflection_is_weight_over_stiffness():
    p = BogieParameters()
    system, names = bogie_system(p)
    q = np.linalg.solve(system.stiffness, gravity_load(p, names))
    at = dict(zip(names, q))
    wheel_load = (p.car_body_mass_kg + p.bogie_frame_mass_kg + 2 * p.wheelset_mass_kg) * G / 4
    assert p.static_wheel_load_N() == pytest.approx(wheel_load)
    track = -(wheel_load + p.track_mass_kg * G) / p.track_stiffness_N_per_m
    wheel = track - wheel_load / hertz_stiffness_grassie(wheel_load)
    frame = wheel - (p.car_body_mass_kg + p.bogie_frame_mass_kg) * G / 4 / p.primary_stiffness_N_per_m
    body = frame - p.car_body_mass_kg * G / 2 / p.secondary_stiffness_N_per_m
    for axle, rail in WHEELS:
        assert at[f"track{axle}_{rail}"] == pytest.approx(track, rel=1e-9)
    for axle in (1, 2):
        assert at[f"wheelset{axle}_bounce"] == pytest.approx(wheel, rel=1e-9)
        assert at[f"wheelset{axle}_roll"] == pytest.approx(0.0, abs=1e-12)
    assert at["bogie_bounce"] == pytest.approx(frame, rel=1e-9)
    assert at["bogie_pitch"] == pytest.approx(0.0, abs=1e-12)
    assert at["car_body_bounce"] == pytest.approx(body, rel=1e-9)


def _reduced() -> tuple[BogieParameters, VehicleParameters]:
    p = BogieParameters(car_body_mass_kg=0.0, rigid_track=True)
    quarter = VehicleParameters(
        m1_kg=p.wheelset_mass_kg / 2,
        m2_kg=p.bogie_frame_mass_kg / 4,
        k1_N_per_m=p.contact_stiffness(),
        k2_N_per_m=p.primary_stiffness_N_per_m,
        c2_N_s_per_m=p.primary_damping_N_s_per_m,
        wheelbase_m=p.wheelbase_m,
    )
    return p, quarter


@pytest.mark.parametrize("frequency_hz", [0.3, 1.0, 4.0, 12.0, 55.0, 300.0])
def test_equal_inputs_reduce_to_the_quarter_bogie(frequency_hz):
    p, quarter = _reduced()
    system, _ = bogie_system(p)
    w = 2 * np.pi * frequency_hz
    # the same rail height under all four wheels: no pitch, no roll
    response = frequency_response(system.state_space(), np.array([w]))[0] @ np.ones(4)
    expected = -w * w / h1(np.array([w]), quarter)[0]  # axle-box acceleration per unit rail height
    np.testing.assert_allclose(response, expected, rtol=1e-8)


def _displacement_outputs(system):
    # the displacement of the axle box at the accelerometer instead of its acceleration: its
    # response falls off at high frequency, so the sampled output carries no images of the hold
    return dataclasses.replace(
        system, displacement_outputs=system.acceleration_outputs, acceleration_outputs=0 * system.acceleration_outputs
    )


def hold_equivalent(response, frequency_hz: float, step_s: float, images: int = 200) -> np.ndarray:
    """What a first-order-hold simulation sampled every step_s shows at frequency f.

    The hold turns the sampled cosine into a piecewise-linear one: its
    spectrum is the cosine's at f + k/h weighted by sinc^2(f h + k); the
    system responds to each line and sampling folds them back onto f:
    ``sum_k H(f + k/h) sinc^2(f h + k)``. For k = 0 alone this is H(f) up to
    sinc^2(f h); the images matter where H stays large at high frequency.
    """
    k = np.arange(-images, images + 1)
    frequencies = frequency_hz + k / step_s
    values = np.array([response(2 * np.pi * f) for f in frequencies])
    weights = np.sinc(frequency_hz * step_s + k) ** 2
    return np.tensordot(weights, values, axes=(0, 0))


def _fit(t: np.ndarray, y: np.ndarray, w: float) -> complex:
    basis = np.column_stack([np.cos(w * t), np.sin(w * t)])
    c, s = np.linalg.lstsq(basis, y, rcond=None)[0]
    return complex(c, -s)  # y = Re(Y e^{iwt})


@pytest.mark.parametrize("frequency_hz", [2.0, 20.0, 60.0])
def test_equal_inputs_reduce_to_the_quarter_bogie_in_the_time_domain(frequency_hz):
    p, quarter = _reduced()
    system = _displacement_outputs(bogie_system(p)[0])
    h = 1.0 / 2000
    t = np.arange(0, 6.0, h)
    w = 2 * np.pi * frequency_hz
    z = 1e-3 * np.cos(w * t)
    q0 = system.static_response(np.full(4, z[0]))
    discrete = discretise_foh(system.state_space(), h)
    y, _ = simulate_switched(
        [discrete], np.zeros(t.size - 1, dtype=int), np.repeat(z[:, None], 4, axis=1), np.concatenate([q0, 0 * q0])
    )
    tail = t > 3.0
    simulated = _fit(t[tail], y[tail, 0], w) / 1e-3
    expected = hold_equivalent(lambda omega: 1.0 / h1(np.array([omega]), quarter)[0], frequency_hz, h)
    assert abs(simulated / expected - 1) < 1e-7
    # the hold's effect beyond its sinc^2 on the fundamental (the images) is small: the physics is H1's
    assert abs(simulated * h1(np.array([w]), quarter)[0] / np.sinc(frequency_hz * h) ** 2 - 1) < 1e-4


def test_full_bogie_time_domain_matches_its_frequency_response():
    p = BogieParameters()
    system = _displacement_outputs(bogie_system(p, (1.0, 1.2, 0.9, 1.1))[0])
    h = 1.0 / 2000
    t = np.arange(0, 8.0, h)
    w = 2 * np.pi * 7.0
    z = np.zeros((t.size, 4))
    z[:, 1] = 1e-3 * np.cos(w * t)  # right wheel of axle 1 only: excites bounce, pitch and roll
    y, _ = simulate_switched(
        [discretise_foh(system.state_space(), h)],
        np.zeros(t.size - 1, dtype=int),
        z,
        np.zeros(2 * system.mass.shape[0]),
    )
    state_space = system.state_space()
    expected = hold_equivalent(
        lambda omega: frequency_response(state_space, np.array([omega]))[0][:, 1], 7.0, h, images=40
    )
    tail = t > 5.0
    for output in range(4):
        assert abs(_fit(t[tail], y[tail, output], w) / 1e-3 - expected[output]) < 1e-7 * np.max(np.abs(expected))


def test_equivalent_quarter_bogie_of_the_defaults_is_table_3():
    q = BogieParameters().equivalent_quarter_bogie()
    table3 = table3_vehicle()
    for name, value in table3.as_dict().items():
        assert getattr(q, name) == pytest.approx(value, rel=1e-4), name
    p = BogieParameters()
    assert q.k1_N_per_m == pytest.approx(series_stiffness(p.contact_stiffness(), p.track_stiffness_N_per_m))


def test_bad_parameters_are_rejected():
    with pytest.raises(ValueError, match="wheelset_mass_kg"):
        bogie_system(BogieParameters(wheelset_mass_kg=0.0))
    with pytest.raises(ValueError, match="rigid_track"):
        bogie_system(BogieParameters(track_mass_kg=0.0))
    with pytest.raises(ValueError, match="four positive"):
        bogie_system(BogieParameters(), (1.0, 1.0, 1.0))
