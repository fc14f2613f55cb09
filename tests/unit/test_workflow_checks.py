"""The range checks of trackcal.workflows.checks, against numbers worked out by hand."""

from __future__ import annotations

import pytest

from trackcal.errors import ConfigError, InputError
from trackcal.workflows.checks import check_band, check_range_in_survey, check_stretch_resolves_band

SURVEY = (38060.0, 38296.0)  # the survey of the example


def test_stretch_beyond_the_survey_says_where_the_survey_is_and_by_how_much():
    with pytest.raises(InputError) as caught:
        check_range_in_survey((39000.0, 39156.5), SURVEY, path="run/trolley.csv")
    message = str(caught.value)
    assert caught.value.column == "milepost_m" and str(caught.value.path) == "run/trolley.csv"
    assert "lies outside the trolley survey" in message and "38060.0-38296.0 m" in message
    assert "starts 704.0 m beyond the end of the survey" in message  # 39000 - 38296


def test_stretch_before_the_survey():
    with pytest.raises(InputError, match="ends 60.0 m before the start of the survey"):
        check_range_in_survey((37843.5, 38000.0), SURVEY, path="t.csv")


@pytest.mark.parametrize(
    "stretch, parts, inside",
    [
        ((38200.0, 38356.5), ["60.5 m beyond its end"], "38200.0:38296.0"),
        ((38000.0, 38156.5), ["60.0 m before its start"], "38060.0:38156.5"),
        ((38000.0, 38400.0), ["60.0 m before its start", "104.0 m beyond its end"], "38060.0:38296.0"),
    ],
)
def test_stretch_partly_outside_says_by_how_much_and_what_is_inside(stretch, parts, inside):
    with pytest.raises(InputError) as caught:
        check_range_in_survey(stretch, SURVEY, path="t.csv", option="--window", what="window")
    message = str(caught.value)
    assert "--window" in message and "partly outside" in message and f"the part inside it is {inside}" in message
    for part in parts:
        assert part in message


def test_a_range_inside_the_survey_or_within_half_a_metre_of_its_ends_passes():
    assert check_range_in_survey((38100.0, 38256.5), SURVEY, path="t.csv") == (38100.0, 38256.5)
    # within the grid slack: the part the survey covers is what comes back
    assert check_range_in_survey((38059.6, 38296.4), SURVEY, path="t.csv") == (SURVEY[0], SURVEY[1])
    with pytest.raises(InputError, match="partly outside"):
        check_range_in_survey((SURVEY[0] - 0.6, 38200.0), SURVEY, path="t.csv")


def test_a_5_m_stretch_cannot_resolve_the_3_70_m_band():
    with pytest.raises(ConfigError) as caught:
        check_stretch_resolves_band((38100.0, 38105.0), (3.0, 70.0))
    message = str(caught.value)
    assert "5.0 m long" in message and "cannot resolve the band 3-70 m" in message
    assert "at least 70 m, 65.0 m more" in message and "up to about 5.0 m" in message and "--band 3:5" in message


def test_a_stretch_shorter_than_the_shortest_wavelength_holds_none_of_the_band():
    with pytest.raises(ConfigError, match="holds no wavelength of the band"):
        check_stretch_resolves_band((0.0, 2.0), (3.0, 70.0))


def test_a_stretch_as_long_as_the_longest_wavelength_passes():
    check_stretch_resolves_band((38000.0, 38070.0), (3.0, 70.0))
    check_stretch_resolves_band((38000.0, 38156.5), (3.0, 70.0))
    # and a tenth of a metre shorter does not
    with pytest.raises(ConfigError, match="69.9 m long"):
        check_stretch_resolves_band((38000.0, 38069.9), (3.0, 70.0))


@pytest.mark.parametrize("band", [(70.0, 3.0), (0.0, 70.0), (-3.0, 70.0), (3.0, float("inf")), (float("nan"), 70.0)])
def test_bad_bands(band):
    with pytest.raises(ConfigError, match="0 < SHORT < LONG"):
        check_band(band)
