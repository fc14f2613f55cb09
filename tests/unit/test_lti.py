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
    system = StateSpace(
        np.array([[0.0, 1.0], [-w * w, 0.0]]), np.zeros((2, 1)), np.array([[1.0, 0.0]]), np.zeros((1, 1))
    )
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
    strided, _ = simulate_switched(
        [system], np.zeros(1000, dtype=int), u, np.zeros(1), chunk_steps=97, output_stride=20
    )
    # exact: the states are the same computation on the same chunks in both calls, and a one-state,
    # one-input output is C x + D u: two products and one sum, each rounded once whatever the BLAS kernel.
    np.testing.assert_array_equal(strided, full[::20])


def _gamma(terms: int) -> float:
    """Higham's gamma_m = m u / (1 - m u): the relative bound of an m-term dot product's rounding."""
    unit = np.finfo(float).eps / 2
    return terms * unit / (1 - terms * unit)


def test_chunking_changes_the_result_by_no_more_than_rounding():
    """Chunks of 333 and 16384 steps give the same outputs to within a forward error bound.

    The forced terms ``Gamma_a u[k] + Gamma_b u[k+1]`` and the outputs are
    matrix products over a chunk: the BLAS kernel (chosen by the CPU) may sum
    their terms in another order for another number of rows, so the two runs
    need not agree bit for bit. What they must agree to is the rounding bound
    of the recursion: each step's difference ``e[k]`` is at most
    ``2 gamma_m (|Phi| |x[k]| + |Gamma_a| |u[k]| + |Gamma_b| |u[k+1]|)`` with
    m the number of terms in a row, and it is carried forward by ``Phi``, so
    ``|delta[k]| <= sum_j ||Phi^j||_inf max e``; the outputs add
    ``||C||_inf |delta| + 2 gamma (|C| |x| + |D| |u|)``.
    """
    system = discretise_foh(bogie_system(BogieParameters())[0].state_space(), 5e-4)
    rng = np.random.default_rng(1)
    u = rng.normal(size=(5000, 4)) * 1e-3
    index = np.zeros(4999, dtype=int)
    a, _ = simulate_switched([system], index, u, np.zeros(26), chunk_steps=16384)
    b, _ = simulate_switched([system], index, u, np.zeros(26), chunk_steps=333)

    n, m = system.phi.shape[0], u.shape[1]
    states = np.zeros((u.shape[0], n))  # the recursion step by step, for |x[k]|
    for k in range(u.shape[0] - 1):
        states[k + 1] = system.phi @ states[k] + system.gamma_a @ u[k] + system.gamma_b @ u[k + 1]
    abs_u = np.abs(u)
    step_size = np.abs(states[:-1]) @ np.abs(system.phi).T + abs_u[:-1] @ np.abs(system.gamma_a).T
    step_size += abs_u[1:] @ np.abs(system.gamma_b).T
    step_error = 2 * _gamma(n + 2 * m + 2) * float(step_size.max())
    carried, power = 0.0, np.eye(n)
    for _ in range(u.shape[0]):
        carried += np.abs(power).sum(axis=1).max()
        power = power @ system.phi
    state_error = carried * step_error
    output_size = np.abs(states) @ np.abs(system.c).T + abs_u @ np.abs(system.d).T
    bound = np.abs(system.c).sum(axis=1).max() * state_error + 2 * _gamma(n + m + 1) * output_size
    assert np.all(np.abs(a - b) <= bound)
    # Not a tolerance chosen to pass: a worst-case bound set by the recursion's amplification
    # sum_j ||Phi^j||_inf (6e4 for the lightly damped bogie over 5000 steps of 0.5 ms). It is loose (seen:
    # 3.6e-12, a quarter of an ulp of the largest output, under OpenBLAS's Haswell kernel) but holds on
    # every kernel, and it stays below 1e-5 of the outputs, far under any error of the recursion itself.
    assert carried < 1e6 and float(bound.max()) < 1e-5 * float(np.abs(a).max())
