"""Exact discretisation and the switched simulation of trackcal.model.lti, against closed-form solutions."""

from __future__ import annotations

import numpy as np
import pytest

from trackcal.model.bogie import BogieParameters, bogie_system
from trackcal.model.lti import StateSpace, discretise_foh, simulate_switched


def first_order(a: float, b: float) -> StateSpace:
    # x' = -a x + b u, y = x
    return StateSpace(np.array([[-a]]), np.array([[b]]), np.array([[1.0]]), np.array([[0.0]]))


def test_first_order_hold_is_exact_for_a_ramp():
    a, b, h = 3.0, 2.0, 0.01
    t = np.arange(0, 301) * h
    u = t.copy()  # linear input: the hold is exact
    system = discretise_foh(first_order(a, b), h)
    y, _ = simulate_switched([system], np.zeros(t.size - 1, dtype=int), u[:, None], np.zeros(1))
    exact = b / a * (t - (1.0 - np.exp(-a * t)) / a)
    np.testing.assert_allclose(y[:, 0], exact, rtol=1e-12, atol=1e-14)


def test_second_order_oscillator_free_response_is_exact():
    # undamped oscillator x'' = -w^2 x, large steps: discretisation error would show at once
    w, h = 2 * np.pi * 55.0, 0.0005
    system = StateSpace(np.array([[0.0, 1.0], [-w * w, 0.0]]), np.zeros((2, 1)), np.array([[1.0, 0.0]]), np.zeros((1, 1)))
    discrete = discretise_foh(system, h)
    steps = 4000
    y, _ = simulate_switched([discrete], np.zeros(steps - 1, dtype=int), np.zeros((steps, 1)), np.array([1.0, 0.0]))
    np.testing.assert_allclose(y[:, 0], np.cos(w * h * np.arange(steps)), atol=1e-10)


def test_modal_and_expm_discretisations_agree():
    state_space = bogie_system(BogieParameters())[0].state_space()
    by_expm = discretise_foh(state_space, 5e-4, method="expm")
    by_modes = discretise_foh(state_space, 5e-4, method="modal")
    for name in ("phi", "gamma_a", "gamma_b"):
        reference = getattr(by_expm, name)
        assert np.max(np.abs(getattr(by_modes, name) - reference)) < 1e-10 * np.max(np.abs(reference))


def test_switching_equals_running_the_pieces_one_after_the_other():
    h = 0.01
    slow, fast = discretise_foh(first_order(1.0, 1.0), h), discretise_foh(first_order(20.0, 5.0), h)
    rng = np.random.default_rng(0)
    u = rng.normal(size=(400, 1))
    index = np.where(np.arange(399) < 150, 0, 1)
    y, final = simulate_switched([slow, fast], index, u, np.array([0.3]), chunk_steps=64)
    y1, x1 = simulate_switched([slow], np.zeros(150, dtype=int), u[:151], np.array([0.3]))
    y2, x2 = simulate_switched([fast], np.zeros(249, dtype=int), u[150:], x1)
    np.testing.assert_allclose(y[:150, 0], y1[:150, 0], rtol=1e-13)
    np.testing.assert_allclose(y[151:, 0], y2[1:, 0], rtol=1e-12, atol=1e-15)
    assert final[0] == pytest.approx(x2[0], rel=1e-12)


def test_output_stride_picks_every_nth_sample():
    system = discretise_foh(first_order(5.0, 1.0), 0.001)
    u = np.random.default_rng(2).normal(size=(1001, 1))
    full, _ = simulate_switched([system], np.zeros(1000, dtype=int), u, np.zeros(1), chunk_steps=97)
    strided, _ = simulate_switched([system], np.zeros(1000, dtype=int), u, np.zeros(1), chunk_steps=97, output_stride=20)
    np.testing.assert_array_equal(strided, full[::20])


def test_chunking_does_not_change_the_result():
    system = discretise_foh(bogie_system(BogieParameters())[0].state_space(), 5e-4)
    rng = np.random.default_rng(1)
    u = rng.normal(size=(5000, 4)) * 1e-3
    index = np.zeros(4999, dtype=int)
    a, _ = simulate_switched([system], index, u, np.zeros(26), chunk_steps=16384)
    b, _ = simulate_switched([system], index, u, np.zeros(26), chunk_steps=333)
    np.testing.assert_array_equal(a, b)
