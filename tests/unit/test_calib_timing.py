"""trackcal.calib.timing: the delay and the passes' biases recovered from lags made at known values."""

import numpy as np
import pytest

from trackcal.calib.timing import estimate_delay


def _lags(rng, tau, speeds_km_per_h, directions, *, bias_m=0.5, noise_m=0.1, windows=3, ramp=0.0):
    y, v, s, j, biases = [], [], [], [], []
    for p, (km_per_h, d) in enumerate(zip(speeds_km_per_h, directions)):
        b = rng.normal(0.0, bias_m)
        biases.append(b)
        for w in range(windows):
            speed = km_per_h / 3.6 * (1.0 + ramp * (w - (windows - 1) / 2))
            y.append(b + d * speed * tau + rng.normal(0.0, noise_m))
            v.append(speed)
            s.append(d)
            j.append(p)
    return np.array(y), np.array(v), np.array(s), np.array(j), np.array(biases)


def test_delay_recovered_within_its_standard_error_across_many_draws():
    rng = np.random.default_rng(7)
    inside, errors = 0, []
    draws = 400
    for _ in range(draws):
        y, v, s, j, _ = _lags(rng, 0.15, (35, 50, 65, 75), (1, -1, 1, 1))
        estimate = estimate_delay(y, v, s, j, bias_prior_m=0.5, max_standard_error_s=1.0)
        assert estimate.method == "random_effects"
        inside += abs(estimate.delay_s - 0.15) <= 2 * estimate.delay_standard_error_s
        errors.append(estimate.delay_s - 0.15)
    # the stated standard error is honest: about 95 % of draws within 2 SE, no bias
    assert 0.92 <= inside / draws <= 0.99
    assert abs(np.mean(errors)) < 0.003
    assert np.std(errors) < 0.03


def test_biases_recovered_with_many_passes_and_each_pass_shift_with_few():
    rng = np.random.default_rng(3)
    speeds = (40, 70) * 8
    directions = (1, 1, -1, -1) * 4
    y, v, s, j, biases = _lags(rng, 0.12, speeds, directions, bias_m=0.8, noise_m=0.05, windows=5)
    estimate = estimate_delay(y, v, s, j, bias_prior_m=0.8)
    assert estimate.delay_s == pytest.approx(0.12, abs=2 * estimate.delay_standard_error_s)
    # a bias is off by s v times the delay's error: with 16 passes that is small
    np.testing.assert_allclose(estimate.bias_m, biases, atol=3 * 20.0 * estimate.delay_standard_error_s)
    # with 4 passes the delay is less sure, but each pass's whole shift b + s v tau is still reproduced
    y, v, s, j, biases = _lags(rng, 0.12, speeds[:4], directions[:4], bias_m=0.8, noise_m=0.05, windows=5)
    estimate = estimate_delay(y, v, s, j, bias_prior_m=0.8)
    mean_speed = np.array([v[j == p].mean() for p in range(4)])
    sign = np.array([s[j == p][0] for p in range(4)])
    np.testing.assert_allclose(
        np.array(estimate.bias_m) + sign * mean_speed * estimate.delay_s, biases + sign * mean_speed * 0.12, atol=0.1
    )


def test_one_pass_at_constant_speed_is_not_separable():
    rng = np.random.default_rng(1)
    y, v, s, j, _ = _lags(rng, 0.15, (50,), (1,))
    estimate = estimate_delay(y, v, s, j, bias_prior_m=0.5, delay_prior_s=0.05)
    assert not estimate.separable and estimate.method == "prior"
    # exact: the value given is passed through unchanged, no arithmetic (the prior delay)
    assert estimate.delay_s == 0.05 and estimate.delay_standard_error_s is None
    assert estimate.across_delay_s is None
    assert estimate.signed_speed_spread_m_per_s < 0.01
    assert "NOT separable" in estimate.assumption and "0.05 s" in estimate.assumption
    # the whole lag is left in the pass's bias
    assert estimate.bias_m[0] == pytest.approx(np.mean(y) - 0.05 * np.mean(v), abs=1e-9)


def test_one_pass_whose_speed_varies_separates_within_the_pass():
    rng = np.random.default_rng(2)
    # accelerating through the stretch: 20 to 80 % of 60 km/h
    y, v, s, j, _ = _lags(rng, 0.15, (60,), (1,), bias_m=1.0, noise_m=0.02, windows=6, ramp=0.25)
    estimate = estimate_delay(y, v, s, j, bias_prior_m=1.0)
    assert estimate.separable and estimate.method == "within_passes"
    assert estimate.delay_s == pytest.approx(0.15, abs=2 * estimate.delay_standard_error_s)


def test_the_other_direction_flips_the_sign_of_the_lag():
    # with no bias and no noise, two passes in opposite directions give the delay exactly
    v = np.array([15.0, 15.0])
    estimate = estimate_delay(
        np.array([15.0 * 0.1, -15.0 * 0.1]), v, np.array([1, -1]), np.array([0, 1]), bias_prior_m=0.5
    )
    assert estimate.delay_s == pytest.approx(0.1, abs=1e-6)


@pytest.mark.parametrize(
    "bad",
    [
        dict(speed=np.array([0.0])),
        dict(direction=np.array([2])),
        dict(pass_index=np.array([1])),
    ],
)
def test_bad_input_is_one_error(bad):
    arguments = dict(lag=np.array([1.0]), speed=np.array([10.0]), direction=np.array([1]), pass_index=np.array([0]))
    arguments.update(bad)
    with pytest.raises(ValueError):
        estimate_delay(
            arguments["lag"], arguments["speed"], arguments["direction"], arguments["pass_index"], bias_prior_m=0.5
        )


def test_a_steady_change_of_speed_does_not_separate_a_drifting_bias():
    rng = np.random.default_rng(2)
    # the same accelerating pass, windows 2 s apart: speed grows linearly in time, like a drifting bias
    y, v, s, j, _ = _lags(rng, 0.15, (60,), (1,), bias_m=1.0, noise_m=0.02, windows=6, ramp=0.25)
    estimate = estimate_delay(y, v, s, j, bias_prior_m=1.0, time_s=2.0 * np.arange(6))
    assert not estimate.separable and estimate.method == "prior"
    assert "within passes" in estimate.assumption and "NOT separable" in estimate.assumption
    # speed that goes down and up again (a slowing for a curve) still separates
    speeds = 60 / 3.6 * np.array([1.0, 0.8, 0.6, 0.6, 0.8, 1.0])
    lags = 0.4 + speeds * 0.15 + rng.normal(0, 0.02, 6)
    estimate = estimate_delay(
        lags, speeds, np.ones(6), np.zeros(6, dtype=int), bias_prior_m=1.0, time_s=2.0 * np.arange(6)
    )
    assert estimate.separable and estimate.delay_s == pytest.approx(0.15, abs=2 * estimate.delay_standard_error_s)
