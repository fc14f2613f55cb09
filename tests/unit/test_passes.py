"""Pass detection and the leading axle, against tracks and signals built by hand."""

import numpy as np
import pytest

from trackcal.positioning.passes import find_passes, leading_axle_from_lag, path_length_decimated, split_epochs


def _shuttle(rng, *, length_m=1500.0, speed_m_per_s=12.0, dwell_s=60.0, passes=4, noise_m=1.5):
    """Fixes at 5 Hz of a tram shuttling on an L-shaped line (a straight, then a quarter circle)."""
    radius = 300.0
    straight = length_m - 0.5 * np.pi * radius

    def xy(s):
        s = np.asarray(s, dtype=float)
        on_arc = s > straight
        angle = (s - straight) / radius
        x = np.where(on_arc, straight + radius * np.sin(angle), s)
        y = np.where(on_arc, radius * (1 - np.cos(angle)), 0.0)
        return x, y

    duration = length_m / speed_m_per_s
    truth = []
    t = dwell_s
    for number in range(passes):
        truth.append((t, t + duration, 1 if number % 2 == 0 else -1))
        t += duration + dwell_s
    fix_t = np.arange(0.0, t, 0.2)
    s = np.zeros_like(fix_t)
    for start, end, heading in truth:
        inside = (fix_t >= start) & (fix_t <= end)
        travelled = speed_m_per_s * (fix_t[inside] - start)
        s[inside] = travelled if heading > 0 else length_m - travelled
        after = fix_t > end
        s[after] = length_m if heading > 0 else 0.0
    x, y = xy(s)
    return fix_t, x + rng.normal(0, noise_m, fix_t.size), y + rng.normal(0, noise_m, fix_t.size), truth


def test_finds_every_pass_of_a_shuttle_with_its_ends_and_heading():
    rng = np.random.default_rng(3)
    t, x, y, truth = _shuttle(rng)
    passes, standstills, _ = find_passes(t, x, y)
    assert len(passes) == len(truth)
    for found, (start, end, heading) in zip(passes, truth):
        # the standstill detector's window is centred and 8 s long: a jump to full speed shows up to half of it early
        assert abs(found.t_start_s - start) <= 4.2 and abs(found.t_end_s - end) <= 4.2
        assert found.heading_class == heading
        assert found.approximate_length_m == pytest.approx(1500.0, rel=0.03)
    assert [p.cut_before for p in passes] == ["start", "reversal", "reversal", "reversal"]
    assert len(standstills) == 3


def test_a_station_stop_does_not_cut_a_pass_and_a_gps_outage_does():
    rng = np.random.default_rng(4)
    t, x, y, truth = _shuttle(rng, passes=1)
    # a 30 s station stop in the middle: hold the position
    middle = truth[0][0] + 0.5 * (truth[0][1] - truth[0][0])
    stop = (t >= middle) & (t < middle + 30.0)
    x[stop] = x[stop][0] + rng.normal(0, 1.5, stop.sum())
    y[stop] = y[stop][0] + rng.normal(0, 1.5, stop.sum())
    passes, _, _ = find_passes(t, x, y)
    assert len(passes) == 1 and passes[0].standstill_s > 15.0
    # no fixes for two minutes while moving: the pass is cut into two pieces, both in the same heading
    t2, x2, y2, truth2 = _shuttle(rng, passes=1, length_m=4000.0)
    outage = (t2 > truth2[0][0] + 100.0) & (t2 < truth2[0][0] + 220.0)
    pieces, _, _ = find_passes(t2[~outage], x2[~outage], y2[~outage])
    assert len(pieces) == 2
    assert pieces[0].cut_after.startswith("gps gap") and pieces[1].cut_before.startswith("gps gap")
    assert pieces[0].heading_class == pieces[1].heading_class


def test_heading_classes_carry_over_a_clock_epoch():
    rng = np.random.default_rng(5)
    t, x, y, truth = _shuttle(rng, passes=4)
    cut = np.searchsorted(t, 0.5 * (truth[1][1] + truth[2][0]))  # a reset during the second layover
    first, _, heading = find_passes(t[:cut], x[:cut], y[:cut])
    second, _, _ = find_passes(
        t[cut:] - t[cut], x[cut:], y[cut:], first_heading_class=first[-1].heading_class, reference_heading=heading
    )
    assert [p.heading_class for p in first + second] == [1, -1, 1, -1]


def test_split_epochs_and_decimated_length():
    assert split_epochs(np.array([0.0, 1.0, 2.0, 0.5, 1.5, 1.5, 3.0])) == [(0, 3), (3, 5), (5, 7)]
    t = np.arange(0, 100, 0.2)
    assert path_length_decimated(t, 10.0 * t, 0.0 * t) == pytest.approx(10.0 * t[-1], rel=1e-9)


@pytest.mark.parametrize("leading", [1, 2])
def test_the_trailing_axle_lags_by_wheelbase_over_speed(leading):
    rng = np.random.default_rng(6)
    dt, wheelbase, speed = 0.01, 1.8, 12.0
    t = np.arange(0, 60, dt)
    lag = int(round(wheelbase / speed / dt))
    source = rng.normal(size=t.size + lag)
    first, second = source[lag:], source[:-lag]  # `second` sees at t what `first` saw at t - lag
    noise = lambda: 0.3 * rng.normal(size=t.size)  # noqa: E731
    a1, a2 = (first + noise(), second + noise()) if leading == 1 else (second + noise(), first + noise())
    axle, contrast = leading_axle_from_lag(t, a1, a2, np.full(t.size, speed), wheelbase)
    assert axle == leading and abs(contrast) > 0.5
