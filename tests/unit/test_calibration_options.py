"""CalibrationOptions: the search is one SearchOptions, and an unknown keyword is an error that names the right one."""

import pytest

from trackcal.calib.optimise import DEFAULT_LOCAL_STARTS, SearchOptions
from trackcal.errors import ConfigError
from trackcal.workflows.calibration_options import CalibrationOptions


def test_the_search_is_one_search_options_with_its_defaults():
    options = CalibrationOptions()
    assert options.search == SearchOptions()
    assert (options.search.method, options.search.trials, options.search.seed, options.search.local_starts) == (
        "hybrid",
        None,
        0,
        DEFAULT_LOCAL_STARTS,
    )
    given = CalibrationOptions.from_keywords(search=SearchOptions(seed=3, trials=10), holdout_fraction=0.0)
    # exact: values passed through, not computed
    assert given.search.seed == 3 and given.search.trials == 10 and given.holdout_fraction == 0.0


def test_a_search_field_given_flat_says_to_give_it_inside_search():
    with pytest.raises(ConfigError, match=r"'seed' is a search option: give it as search=SearchOptions\(seed=...\)"):
        CalibrationOptions.from_keywords(seed=3)


def test_an_unknown_keyword_suggests_the_closest_field():
    with pytest.raises(ConfigError, match="did you mean 'holdout_fraction'"):
        CalibrationOptions.from_keywords(holdout_fractio=0.1)
    with pytest.raises(ConfigError, match="did you mean 'search'"):
        CalibrationOptions.from_keywords(serch=SearchOptions())
