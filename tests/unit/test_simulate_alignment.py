"""Horizontal alignment against geometry: circles, Fresnel integrals, lengths, the anchor."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import special

from trackcal.simulate.alignment import Alignment, AlignmentElement
from trackcal.simulate.config import load_config
from trackcal.simulate.runner import build_alignment
from trackcal.io.shipped import LINES_DIR


def line(elements, anchor_azimuth_deg=90.0):
    return Alignment(elements, 1000.0, 1000.0, 500000.0, 4000000.0, anchor_azimuth_deg)


def test_straight_runs_along_its_azimuth():
    a = line([AlignmentElement("straight", 100.0, 0.0, 0.0)], anchor_azimuth_deg=30.0)
    x, y = a.position(np.array([1000.0, 1100.0]))
    assert x[1] - x[0] == pytest.approx(100 * np.sin(np.radians(30)), abs=1e-9)
    assert y[1] - y[0] == pytest.approx(100 * np.cos(np.radians(30)), abs=1e-9)


def test_arc_points_lie_on_a_circle():
    radius = 160.0
    a = line([AlignmentElement("straight", 50.0, 0.0, 0.0), AlignmentElement("arc", 200.0, 1 / radius, 1 / radius)])
    # heading east at the arc start (milepost 1050), a left turn: the centre lies radius to the north
    x0, y0 = a.position(np.array([1050.0]))
    centre = np.array([x0[0], y0[0] + radius])
    s = np.linspace(1050.0, 1250.0, 101)
    x, y = a.position(s)
    np.testing.assert_allclose(np.hypot(x - centre[0], y - centre[1]), radius, atol=1e-8)  # ULP of 4e6 m is 5e-10 m
    assert a.heading_rad(np.array([1250.0]))[0] == pytest.approx(200.0 / radius, rel=1e-12)


def test_clothoid_against_fresnel_integrals():
    length, radius = 60.0, 250.0
    a = line([AlignmentElement("clothoid", length, 0.0, -1 / radius)])  # a right-hand transition
    s = np.linspace(0.0, length, 31)
    x, y = a.position(1000.0 + s)
    # clothoid with A^2 = R L: x = A sqrt(pi) C(s / (A sqrt(pi))), y = -A sqrt(pi) S(...) for a right turn
    scale = np.sqrt(radius * length * np.pi)
    fresnel_s, fresnel_c = special.fresnel(s / scale)
    np.testing.assert_allclose(x - 500000.0, scale * fresnel_c, atol=1e-9)
    np.testing.assert_allclose(y - 4000000.0, -scale * fresnel_s, atol=1e-9)
    np.testing.assert_allclose(a.curvature(1000.0 + s), -s / (radius * length), atol=1e-15)


def test_positions_are_parametrised_by_length():
    a = line(
        [
            AlignmentElement("straight", 30.0, 0.0, 0.0),
            AlignmentElement("clothoid", 40.0, 0.0, 1 / 120.0),
            AlignmentElement("arc", 80.0, 1 / 120.0, 1 / 120.0),
            AlignmentElement("clothoid", 40.0, 1 / 120.0, 0.0),
        ]
    )
    s = np.linspace(1000.0, 1190.0, 19001)
    x, y = a.position(s)
    chords = np.hypot(np.diff(x), np.diff(y))
    assert np.sum(chords) == pytest.approx(190.0, rel=1e-9)
    # heading continuous across element boundaries
    for boundary in (1030.0, 1070.0, 1150.0):
        before, after = a.heading_rad(np.array([boundary - 1e-9, boundary + 1e-9]))
        assert after == pytest.approx(before, abs=1e-9)


def test_outside_the_alignment_is_an_error():
    a = line([AlignmentElement("straight", 10.0, 0.0, 0.0)])
    with pytest.raises(ValueError, match="outside the alignment"):
        a.position(np.array([1011.0]))


def test_default_line_ends_at_the_reference_point():
    config = load_config(LINES_DIR / "alicante-l1" / "config.yaml")
    a = build_alignment(config)
    x, y = a.position(np.array([40038.0]))
    assert (x[0], y[0]) == pytest.approx((747864.7, 4270939.0), abs=1e-6)
    assert a.azimuth_deg(np.array([40038.0]))[0] == pytest.approx(48.0, abs=1e-9)
    assert a.start_milepost_m <= 37642 - 20 and a.end_milepost_m >= 40038 + 20
    # a tram line: curvature within 1/150 m
    s = np.arange(a.start_milepost_m, a.end_milepost_m, 1.0)
    assert np.max(np.abs(a.curvature(s))) <= 1 / 150.0
