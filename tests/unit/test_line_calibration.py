"""The survey windows of a line calibration and the survey's clear defects that they leave out."""

from __future__ import annotations

import numpy as np
import pytest

from trackcal.calib.windows import survey_defects
from trackcal.workflows.line_calibration import MIN_SURVEY_PIECE_M, survey_windows


def random_profile(length_m: float, spacing_m: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A smooth random rail profile [m] (sum of waves 3-70 m, about 1.5 mm rms) on a uniform grid."""
    rng = np.random.default_rng(seed)
    s = np.arange(0.0, length_m, spacing_m)
    wavelengths = rng.uniform(3.0, 70.0, 60)
    z = sum(
        rng.normal(0.0, 0.3e-3 * (w / 20.0)) * np.sin(2 * np.pi * s / w + rng.uniform(0, 2 * np.pi))
        for w in wavelengths
    )
    return s, z


def cosine_dip(s: np.ndarray, centre_m: float, length_m: float, depth_m: float) -> np.ndarray:
    inside = np.abs(s - centre_m) < length_m / 2
    return np.where(inside, -0.5 * depth_m * (1 + np.cos(2 * np.pi * (s - centre_m) / length_m)), 0.0)


def test_a_deep_dip_on_one_rail_is_found_and_widened_and_the_random_track_is_not_flagged():
    s, left = random_profile(1000.0, 0.5, seed=3)
    _, right = random_profile(1000.0, 0.5, seed=4)
    assert survey_defects(s, [left, right], 0.25, (3.0, 70.0)) == []  # a Gaussian track: nothing beyond 5 sd
    dipped = left + cosine_dip(s, 600.0, 12.0, 0.030)
    found = survey_defects(s, [dipped, right], 0.25, (3.0, 70.0), margin_m=15.0)
    assert len(found) == 1
    start, end = found[0]
    # the dip's core (594-606 m) plus the 15 m margins, within the band-pass's spread of a few metres
    assert 575.0 < start < 592.0 and 608.0 < end < 625.0
    assert survey_defects(s, [dipped, right], 0.25, (3.0, 70.0), threshold_sd=0.0) == []  # 0: not looked for


def test_survey_windows_leave_out_the_defects_and_drop_short_pieces():
    windows = survey_windows(
        (1000.0, 1300.0), (0.0, 5000.0), 400.0, (1000.0, 1156.5), (), [(1100.0, 1140.0), (1270.0, 1320.0)]
    )
    assert windows == [(1000.0, 1100.0), (1140.0, 1270.0)]  # exact: one window per piece, its edges the numbers given
    # a piece shorter than the minimum is not used; without defects the extent is one window as before
    short = survey_windows(
        (1000.0, 1156.5), (0.0, 5000.0), 400.0, (1000.0, 1156.5), (), [(1000.0 + MIN_SURVEY_PIECE_M - 1.0, 1150.0)]
    )
    assert short == []
    assert survey_windows((1000.0, 1156.5), (0.0, 5000.0), 400.0, (1000.0, 1156.5)) == [
        (1000.0, 1156.5)
    ]  # exact: copied
    # long pieces are still cut into equal windows of at most 400 m
    long = survey_windows((0.0, 1000.0), (0.0, 5000.0), 400.0, None, (), [(480.0, 520.0)])
    assert [round(b - a, 6) for a, b in long] == [240.0, 240.0, 240.0, 240.0]
    assert long[1][1] == pytest.approx(480.0) and long[2][0] == pytest.approx(520.0)
