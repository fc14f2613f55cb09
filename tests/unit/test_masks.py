"""trackcal.model.masks.true_runs: the runs of a boolean mask as half-open index ranges."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from trackcal.model.masks import true_runs


def test_runs_are_half_open_and_in_order():
    mask = np.array([True, True, False, True, False, False, True])
    assert true_runs(mask) == [(0, 2), (3, 4), (6, 7)]


def test_no_true_value_gives_no_run():
    assert true_runs(np.zeros(0, dtype=bool)) == []
    assert true_runs(np.zeros(4, dtype=bool)) == []
    assert true_runs(np.ones(4, dtype=bool)) == [(0, 4)]


def test_zero_and_one_count_as_false_and_true():
    assert true_runs(np.array([0, 1, 1, 0, 1])) == [(1, 3), (4, 5)]


@given(st.lists(st.booleans(), max_size=60))
def test_the_runs_cover_exactly_the_true_values(values):
    mask = np.array(values, dtype=bool)
    runs = true_runs(mask)
    rebuilt = np.zeros(mask.size, dtype=bool)
    for start, stop in runs:
        assert start < stop and mask[start:stop].all()
        assert start == 0 or not mask[start - 1]
        assert stop == mask.size or not mask[stop]
        rebuilt[start:stop] = True
    assert np.array_equal(rebuilt, mask)  # exact: booleans, set from the runs
    assert all(a[1] < b[0] for a, b in zip(runs, runs[1:]))
