"""The one field checker of the YAML readers (trackcal.io.fields):
one wording per fault, naming the file and the key."""

from pathlib import Path

import pytest

from trackcal.errors import InputError
from trackcal.io.fields import boolean, check_keys, choice, number, require_mapping

FILE = Path("some/file.yaml")


def _error(call, *args, **kwargs) -> InputError:
    with pytest.raises(InputError) as caught:
        call(*args, **kwargs)
    assert caught.value.path == FILE
    return caught.value


def test_a_mapping_is_required_where_one_is_expected():
    assert require_mapping({"a": 1}, FILE, "rails") == {"a": 1}
    error = _error(require_mapping, [1, 2], FILE, "rails")
    assert error.column == "rails" and error.message == "'rails' must be a mapping of keys to values, got a list"
    assert (
        _error(require_mapping, "text", FILE, "").message == "the file must be a mapping of keys to values, got 'text'"
    )


def test_an_unknown_key_names_the_nearest_and_the_known_ones():
    check_keys({"gain_1": 1}, ("gain_1", "gain_2"), FILE, "rails.left.filter")
    error = _error(check_keys, {"gain2": 1}, ("gain_1", "gain_2"), FILE, "rails.left.filter")
    assert error.column == "rails.left.filter.gain2"
    assert error.message == (
        "unknown key 'gain2' in rails.left.filter; did you mean 'gain_2'? "
        "(known keys in rails.left.filter: gain_1, gain_2)"
    )
    check_keys({"anything": 1, "delay_s": 0.1}, None, FILE, "timing", required=("delay_s",))  # None: any key


def test_a_missing_key_names_what_is_required():
    error = _error(check_keys, {}, ("delay_s", "method"), FILE, "timing", required=("delay_s",))
    assert error.column == "timing.delay_s"
    assert error.message == "required key timing.delay_s is missing (required in timing: delay_s)"


@pytest.mark.parametrize("value, expected", [(1, 1.0), (2.5, 2.5), ("1.55e7", 1.55e7), (" 3 ", 3.0)])
def test_numbers_and_numeric_text_are_numbers(value, expected):
    assert number(value, FILE, "k") == expected  # exact: float() of a decimal literal, as in the expectation


@pytest.mark.parametrize(
    "value, message",
    [
        (True, "k must be a number, got True"),
        ("soon", "k must be a number, got 'soon'"),
        ({"a": 1}, "k must be a number, got a mapping"),
        (float("inf"), "k must be finite, got inf"),
        (10**400, "k must be a finite number, got an integer of 401 digits"),
    ],
)
def test_what_is_not_a_finite_number_is_one_error(value, message):
    error = _error(number, value, FILE, "k")
    assert error.column == "k" and error.message == message


def test_positive_refuses_zero():
    assert _error(number, 0, FILE, "vehicle.m1_kg", positive=True).message == "vehicle.m1_kg must be > 0, got 0"


def test_a_choice_suggests_the_nearest_and_a_boolean_is_true_or_false():
    assert choice("left", ("left", "right"), FILE, "rail") == "left"
    error = _error(choice, "Rigth", ("left", "right"), FILE, "rail")
    assert error.message == "rail must be 'left' or 'right', got 'Rigth'; did you mean 'right'?"
    assert boolean(False, FILE, "timing.separable") is False
    assert (
        _error(boolean, "yes", FILE, "timing.separable").message == "timing.separable must be true or false, got 'yes'"
    )
