"""Plotting: every function runs on synthetic inputs, draws on the axes it is given and returns them."""

from __future__ import annotations

import re
from types import SimpleNamespace

import numpy as np
import pytest

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from trackcal.model.parameters import FilterParameters  # noqa: E402
from trackcal.report import figures as plotting  # noqa: E402

RIGHT = FilterParameters(0.040, 0.042, 0.063, 0.251, 0.628, 1.000, 1.300, 0.200, 2.271, 0.248, 1.347)
LEFT = FilterParameters(0.040, 0.042, 0.063, 0.251, 0.419, 1.000, 0.700, 0.500, 0.251, 0.300, 1.800)


def axes():
    fig = Figure(figsize=(6, 4))
    FigureCanvasAgg(fig)
    return fig.add_subplot()


def figure():
    fig = Figure(figsize=(8, 6))
    FigureCanvasAgg(fig)
    return fig


@pytest.fixture(scope="module")
def profiles():
    spacing = 0.5
    s = 38000.0 + np.arange(0.0, 1000.0, spacing)
    rng = np.random.default_rng(4)
    trolley = np.cumsum(rng.normal(size=s.size)) * 0.05
    trolley -= trolley.mean()
    return s, trolley + rng.normal(0, 0.2, s.size), trolley, spacing


def defect(rail, kind, peak, width=4.0):
    return SimpleNamespace(
        rail=rail,
        kind=kind,
        start_m=peak - width / 2,
        end_m=peak + width / 2,
        peak_milepost_m=peak,
        value_mm=7.5,
        limit_mm=5.5,
    )


@pytest.mark.parametrize(
    "value, decimals, text",
    [
        (38250.0, 0, "38+250"),
        (38999.7, 0, "39+000"),
        (250.0, 0, "0+250"),
        (-120.0, 0, "-0+120"),
        (40038.0, 0, "40+038"),
        (38250.26, 1, "38+250.3"),
        (1005.0, 1, "1+005.0"),
    ],
)
def test_format_milepost(value, decimals, text):
    assert plotting.format_milepost(value, decimals) == text


def tick_texts(ax):
    ax.figure.canvas.draw()
    return [t.get_text() for t in ax.get_xticklabels() if t.get_text()]


def test_profile_comparison_draws_on_the_given_axes_with_km_m_ticks(profiles):
    s, inertial, trolley, _ = profiles
    ax = axes()
    returned = plotting.plot_profile_comparison(
        s, inertial, trolley, rail="right", calibration_stretch_m=(38100.0, 38256.5), ax=ax
    )
    assert returned is ax
    assert len(ax.get_lines()) == 2
    texts = tick_texts(ax)
    assert texts and all(re.fullmatch(r"\d+\+\d{3}", text) for text in texts)
    assert "mm" in ax.get_ylabel() and "km+m" in ax.get_xlabel()


def test_profile_comparison_new_axes(profiles):
    s, inertial, trolley, _ = profiles
    ax = plotting.plot_profile_comparison(s, inertial, trolley)
    assert isinstance(ax.figure.canvas, FigureCanvasAgg)


def test_baseline_correction_figure():
    t = np.linspace(0, 30, 3001)
    velocity = 0.02 * t + 0.001 * np.sin(t)
    fig = figure()
    returned = plotting.plot_baseline_correction(t, velocity, 0.02 * t, 0.5 * velocity, 0.01 * t, fig=fig)
    assert returned is fig and len(fig.axes) == 2
    # corrected = integrated - baseline, drawn in mm/s
    corrected = fig.axes[0].get_lines()[2].get_ydata()
    assert np.allclose(corrected, 1e3 * 0.001 * np.sin(t))
    assert "[mm/s]" in fig.axes[0].get_ylabel() and "[mm]" in fig.axes[1].get_ylabel()


def test_plot_integration_takes_an_integration_result():
    t = np.linspace(0, 10, 1001)
    result = SimpleNamespace(
        time_s=t, velocity_raw=t**2, velocity_baseline=t**2 - 0.01, displacement_raw=t, displacement_baseline=t - 0.002
    )
    fig = plotting.plot_integration(result, title="axle 1 left")
    assert np.allclose(fig.axes[0].get_lines()[2].get_ydata(), 10.0)  # 0.01 m/s in mm/s
    assert np.allclose(fig.axes[1].get_lines()[2].get_ydata(), 2.0)  # 0.002 m in mm


@pytest.mark.parametrize("x_axis", ["wavenumber", "wavelength"])
def test_filter_functions_figure(x_axis):
    fig = figure()
    returned = plotting.plot_filter_functions(
        {"right": RIGHT, "left": LEFT}, reference={"right": RIGHT, "left": LEFT}, x_axis=x_axis, fig=fig
    )
    assert returned is fig and len(fig.axes) == 3
    gain_axes = fig.axes[0]
    right = gain_axes.get_lines()[0]
    k = right.get_xdata() if x_axis == "wavenumber" else 2 * np.pi / right.get_xdata()
    gain = right.get_ydata()
    # Table 2, right rail: L2 = 1.3 between k_C and k_D, L3 = 0.2 beyond k_E
    assert np.allclose(gain[(k > 0.07) & (k < 0.25)], 1.3)
    assert np.allclose(gain[k > 0.63], 0.2)
    fig.canvas.draw()


def test_filter_functions_reject_unknown_axis():
    with pytest.raises(ValueError, match="x_axis"):
        plotting.plot_filter_functions({"right": RIGHT}, x_axis="frequency")


def test_defect_map_and_measure(profiles):
    s, inertial, trolley, _ = profiles
    found = [defect("left", "variation", 38200.0), defect("right", "difference", 38600.0)]
    reference = [defect("left", "variation", 38203.0), defect("right", "variation", 38900.0)]
    fig = figure()
    returned = plotting.plot_defect_map(found, reference, window_m=(38000.0, 39000.0), fig=fig)
    assert returned is fig and len(fig.axes) == 2
    labels = [t.get_text() for t in fig.axes[0].get_yticklabels()]
    assert "inertial: difference > 5.5 mm" in labels
    fig.canvas.draw()
    ax = axes()
    returned = plotting.plot_defect_measure(
        s, {"inertial": np.abs(inertial), "trolley": np.abs(trolley)}, kind="difference", limit_mm=5.5, ax=ax
    )
    assert returned is ax and len(ax.get_lines()) == 3


def test_spectrum_of_a_sinusoid_peaks_at_its_wavelength_and_amplitude():
    spacing = 0.5
    s = np.arange(0.0, 1000.0, spacing)
    ax = axes()
    plotting.plot_spectrum({"inertial": 2.5 * np.sin(2 * np.pi * s / 40.0) + 3.0}, spacing, ax=ax)
    wavelength, amplitude = ax.get_lines()[0].get_data()
    peak = int(np.argmax(amplitude))
    assert wavelength[peak] == pytest.approx(40.0)
    assert amplitude[peak] == pytest.approx(2.5, rel=1e-9)
    assert np.sum(amplitude > 1e-9) == 1


def test_spectrum_shades_the_bands(profiles):
    _, inertial, trolley, spacing = profiles
    ax = axes()
    returned = plotting.plot_spectrum({"inertial": inertial, "trolley": trolley}, spacing, log_amplitude=True, ax=ax)
    assert returned is ax
    assert len(ax.patches) == 3  # D1, D2, D3
    assert ax.get_xscale() == "log" and "[m]" in ax.get_xlabel()
    texts = tick_texts(ax)
    assert "25" in texts and "70" in texts and "150" in texts


def test_bland_altman_plot(profiles):
    _, inertial, trolley, _ = profiles
    ax = axes()
    assert plotting.plot_bland_altman(inertial, trolley, rail="left", band="D1", ax=ax) is ax
    bias = np.mean(inertial - trolley)
    assert ax.get_lines()[1].get_ydata()[0] == pytest.approx(bias)


def test_identifiability_figure():
    k1 = np.linspace(1.0e7, 2.0e7, 11)
    c2 = np.linspace(1.0e4, 5.0e4, 11)
    names = ["k1_N_per_m", "c2_N_s_per_m", "gain_2"]
    correlation = np.array([[1.0, 0.8, -0.2], [0.8, 1.0, 0.1], [-0.2, 0.1, 1.0]])
    fig = figure()
    returned = plotting.plot_identifiability(
        {"k1_N_per_m": (k1, 2.0 + ((k1 - 1.55e7) / 1e7) ** 2), "c2_N_s_per_m": (c2, np.full(c2.size, 2.0))},
        correlation,
        names,
        best={"k1_N_per_m": 1.55e7},
        fig=fig,
    )
    assert returned is fig
    assert len(fig.axes) == 4  # two profiles, the matrix, its colour bar
    relative = fig.axes[0].get_lines()[0].get_ydata()
    assert relative.min() == pytest.approx(1.0)
    fig.canvas.draw()
    ax = axes()
    assert plotting.plot_correlation_matrix(correlation, names, ax=ax) is ax
    with pytest.raises(ValueError, match="square"):
        plotting.plot_correlation_matrix(correlation, names[:2])


def test_save_figure_writes_a_png_atomically(tmp_path, profiles):
    s, inertial, trolley, _ = profiles
    ax = plotting.plot_profile_comparison(s, inertial, trolley)
    path = plotting.save_figure(ax.figure, tmp_path / "figures" / "profile.png", dpi=60)
    assert path.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
    assert [p.name for p in path.parent.iterdir()] == ["profile.png"]
