"""Figures of the processing chain, the calibration and the validation.

Each function consumes plain inputs (arrays, dicts, small dataclasses), draws
on the axes (``ax=``) or figure (``fig=``) it is given, or on a new one, and
returns it. matplotlib is imported inside the functions, and new figures are
``matplotlib.figure.Figure`` objects bound to the Agg canvas (no pyplot, no
GUI, no global state), so the module is safe in servers and tests.

Milepost axes read km+m (``38+250``), as on the line.

The figures follow the paper's (Real et al., Journal of Vibroengineering):
Fig. 5 :func:`plot_baseline_correction`, Fig. 6 :func:`plot_filter_functions`,
Fig. 8 :func:`plot_profile_comparison`, Fig. 9 :func:`plot_defect_map` (and
:func:`plot_defect_measure`), Fig. 10 :func:`plot_spectrum`; beyond the paper:
:func:`plot_bland_altman` and :func:`plot_identifiability`.
"""

from __future__ import annotations

import math
from io import BytesIO
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from trackcal.model.bands import EN13848_BANDS, WavelengthBand
from trackcal.model.defects import spectral_amplitude
from trackcal.model.integration import IntegrationResult
from trackcal.model.milepost import format_milepost
from trackcal.model.parameters import FilterParameters
from trackcal.model.rails import RAILS
from trackcal.io.atomic import atomic_write_bytes
from trackcal.model.spectral import gain_exact
from trackcal.validation.statistics import bland_altman

__all__ = [
    "format_milepost",
    "format_milepost_axis",
    "new_figure",
    "save_figure",
    "figure_png_bytes",
    "plot_baseline_correction",
    "plot_integration",
    "plot_filter_functions",
    "plot_profile_comparison",
    "plot_defect_map",
    "plot_defect_measure",
    "plot_spectrum",
    "plot_bland_altman",
    "plot_cost_profile",
    "plot_correlation_matrix",
    "plot_identifiability",
]

INERTIAL_COLOUR = "#d62728"
TROLLEY_COLOUR = "#1f77b4"
BAND_COLOURS = {"D1": "#fdd49e", "D2": "#c7e9c0", "D3": "#c6dbef"}


# --------------------------------------------------------------------------
# figure plumbing


def format_milepost_axis(ax: Any, axis: str = "x", decimals: int = 0) -> Any:
    """Label an axis of mileposts in km+m; returns ``ax``."""
    from matplotlib.ticker import FuncFormatter

    formatter = FuncFormatter(lambda value, _position: format_milepost(value, decimals))
    target = ax.xaxis if axis == "x" else ax.yaxis
    target.set_major_formatter(formatter)
    (ax.set_xlabel if axis == "x" else ax.set_ylabel)("milepost [km+m]")
    return ax


def new_figure(figsize: tuple[float, float] = (8.0, 4.5), **kwargs: Any) -> Any:
    """A ``Figure`` on the Agg canvas (no pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained", **kwargs)
    FigureCanvasAgg(fig)
    return fig


def _axes(ax: Any, figsize: tuple[float, float] = (8.0, 4.5)) -> Any:
    return ax if ax is not None else new_figure(figsize).add_subplot()


def _figure(fig: Any, figsize: tuple[float, float]) -> Any:
    if fig is None:
        return new_figure(figsize)
    fig.clear()
    return fig


def figure_png_bytes(fig: Any, dpi: int = 120) -> bytes:
    """The figure rendered by Agg as PNG bytes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    buffer = BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


def save_figure(fig: Any, path: str | Path, dpi: int = 150) -> Path:
    """Save with the Agg canvas, atomically (temp file in the folder, then ``os.replace``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    buffer = BytesIO()
    fig.savefig(buffer, format=path.suffix.lstrip(".") or "png", dpi=dpi)
    return atomic_write_bytes(path, buffer.getvalue())


WAVELENGTH_TICKS_M = (1, 2, 3, 5, 10, 25, 50, 70, 100, 150, 300, 500, 1000, 2000)


def _wavelength_ticks(ax: Any, low: float, high: float) -> None:
    """Plain-number ticks on a logarithmic wavelength axis (3, 25, 70, 150 m read better than 10^1)."""
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter

    ticks = [t for t in WAVELENGTH_TICKS_M if low <= t <= high]
    ax.xaxis.set_major_locator(FixedLocator(ticks))
    formatter = ScalarFormatter()
    formatter.set_scientific(False)
    ax.xaxis.set_major_formatter(formatter)
    ax.xaxis.set_minor_formatter(NullFormatter())


def _array(values: Any, name: str) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {array.shape}")
    return array


def _same_length(**arrays: np.ndarray) -> None:
    lengths = {name: a.size for name, a in arrays.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"arrays differ in length: {lengths}")


# --------------------------------------------------------------------------
# Fig. 5: baseline correction


def plot_baseline_correction(
    time_s: Any,
    velocity_m_per_s: Any,
    velocity_baseline_m_per_s: Any,
    displacement_m: Any,
    displacement_baseline_m: Any,
    *,
    title: str | None = None,
    fig: Any = None,
) -> Any:
    """Baseline correction of the integrated acceleration (paper Fig. 5).

    Two panels: the velocity integrated from the acceleration with its
    fitted baseline and the corrected velocity (their difference); the
    displacement integrated from the corrected velocity with its baseline and
    the corrected displacement.

    Parameters
    ----------
    time_s
        Time [s].
    velocity_m_per_s, velocity_baseline_m_per_s
        Integrated velocity and its fitted baseline [m/s] (drawn in mm/s).
    displacement_m, displacement_baseline_m
        Integrated displacement (of the corrected velocity) and its
        baseline [m] (drawn in mm).
    title
        Optional figure title.
    fig
        Figure to draw on (cleared), or None for a new one.

    Returns
    -------
    matplotlib.figure.Figure
    """
    t = _array(time_s, "time_s")
    v, vb = _array(velocity_m_per_s, "velocity_m_per_s"), _array(velocity_baseline_m_per_s, "velocity_baseline_m_per_s")
    d, db = _array(displacement_m, "displacement_m"), _array(displacement_baseline_m, "displacement_baseline_m")
    _same_length(time_s=t, velocity=v, velocity_baseline=vb, displacement=d, displacement_baseline=db)
    fig = _figure(fig, (8.0, 6.0))
    ax_v, ax_d = fig.subplots(2, 1, sharex=True)
    for ax, raw, baseline, label, unit in (
        (ax_v, v * 1e3, vb * 1e3, "velocity", "mm/s"),
        (ax_d, d * 1e3, db * 1e3, "displacement", "mm"),
    ):
        ax.plot(t, raw, color="0.55", lw=0.8, label=f"integrated {label}")
        ax.plot(t, baseline, color="k", lw=1.4, ls="--", label="fitted baseline")
        ax.plot(t, raw - baseline, color=INERTIAL_COLOUR, lw=0.8, label=f"corrected {label}")
        ax.set_ylabel(f"{label} [{unit}]")
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    ax_d.set_xlabel("time [s]")
    ax_v.set_title("velocity: integrated, baseline and corrected")
    ax_d.set_title("displacement: integrated, baseline and corrected")
    if title:
        fig.suptitle(title)
    return fig


def plot_integration(result: IntegrationResult, *, title: str | None = None, fig: Any = None) -> Any:
    """:func:`plot_baseline_correction` of a :class:`trackcal.model.integration.IntegrationResult`."""
    return plot_baseline_correction(
        result.time_s,
        result.velocity_raw,
        result.velocity_baseline,
        result.displacement_raw,
        result.displacement_baseline,
        title=title,
        fig=fig,
    )


# --------------------------------------------------------------------------
# Fig. 6: filter gain L(k) and phase P(k)


FILTER_TABLE_ROWS = (
    ("k_a_rad_per_m", "k_A [rad/m]"),
    ("k_b_rad_per_m", "k_B [rad/m]"),
    ("k_c_rad_per_m", "k_C [rad/m]"),
    ("k_d_rad_per_m", "k_D [rad/m]"),
    ("k_e_rad_per_m", "k_E [rad/m]"),
    ("gain_1", "L_1 [-]"),
    ("gain_2", "L_2 [-]"),
    ("gain_3", "L_3 [-]"),
    ("phase_slope_m", "a [m]"),
    ("phase_offset_rad", "b [rad]"),
    ("phase_cutoff_rad_per_m", "k_phi0 [rad/m]"),
)


def _filter_curves(parameters: FilterParameters, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:

    gain = gain_exact(k, parameters)
    # the imposed phase in the paper's convention (eq. 5): a k + b beyond k_phi0;
    # inside, the measured phase is kept, which is no curve
    phase = float(parameters.phase_slope_m) * k + float(parameters.phase_offset_rad)
    phase = np.where(k > float(parameters.phase_cutoff_rad_per_m), phase, np.nan)
    return gain, phase


def plot_filter_functions(
    parameters: Mapping[str, FilterParameters],
    *,
    reference: Mapping[str, FilterParameters] | None = None,
    x_axis: str = "wavenumber",
    k_max_rad_per_m: float = 3.0,
    show_table: bool = True,
    fig: Any = None,
) -> Any:
    """Calibrated gain L(k) and imposed phase for each rail (paper Fig. 6).

    Parameters
    ----------
    parameters
        ``{rail: FilterParameters}`` (any object with the 11 fields of
        :class:`trackcal.model.parameters.FilterParameters`): the calibrated sets,
        solid lines.
    reference
        ``{rail: FilterParameters}`` to compare with (e.g. the paper's
        Table 2), dashed; shown beside the calibrated values in the table.
    x_axis
        ``"wavenumber"`` (k [rad/m], linear) or ``"wavelength"``
        (2 pi / k [m], logarithmic).
    k_max_rad_per_m
        Largest wavenumber drawn [rad/m].
    show_table
        Draw the table of parameter values beside the curves.
    fig
        Figure to draw on (cleared), or None.

    Returns
    -------
    matplotlib.figure.Figure
        Axes: gain, phase, and (if ``show_table``) the table.
    """
    if x_axis not in ("wavenumber", "wavelength"):
        raise ValueError(f"x_axis must be 'wavenumber' or 'wavelength', got {x_axis!r}")
    fig = _figure(fig, (12.0, 5.5) if show_table else (8.0, 5.5))
    if show_table:
        grid = fig.add_gridspec(2, 2, width_ratios=(1.7, 1.0))
        ax_gain = fig.add_subplot(grid[0, 0])
        ax_phase = fig.add_subplot(grid[1, 0], sharex=ax_gain)
        ax_table = fig.add_subplot(grid[:, 1])
    else:
        ax_gain, ax_phase = fig.subplots(2, 1, sharex=True)
    # from a 1000 m wavelength: below k_A (0.04 rad/m, 157 m) L is 0 anyway
    k = np.linspace(2 * np.pi / 1000.0, k_max_rad_per_m, 3000)
    x = k if x_axis == "wavenumber" else 2 * np.pi / k
    colours = ("#d62728", "#1f77b4", "#2ca02c", "#9467bd")
    for index, (rail, values) in enumerate(parameters.items()):
        colour = colours[index % len(colours)]
        gain, phase = _filter_curves(values, k)
        ax_gain.plot(x, gain, color=colour, lw=1.6, label=f"{rail}: calibrated")
        ax_phase.plot(x, phase, color=colour, lw=1.6, label=f"{rail}: calibrated")
        if reference is not None and rail in reference:
            gain_ref, phase_ref = _filter_curves(reference[rail], k)
            ax_gain.plot(x, gain_ref, color=colour, lw=1.0, ls="--", label=f"{rail}: reference")
            ax_phase.plot(x, phase_ref, color=colour, lw=1.0, ls="--", label=f"{rail}: reference")
    ax_gain.set_ylabel("gain L(k) [-]")
    ax_gain.set_title("high-pass gain L(k), eq. (4)")
    ax_phase.set_ylabel("imposed phase a k + b [rad]")
    ax_phase.set_title("phase beyond k_phi0, eq. (5) (paper's sign convention)")
    for ax in (ax_gain, ax_phase):
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small", loc="best")
    if x_axis == "wavenumber":
        ax_phase.set_xlabel("wavenumber k [rad/m]")
    else:
        ax_phase.set_xscale("log")
        ax_phase.set_xlim(2 * np.pi / k_max_rad_per_m, 1000.0)
        _wavelength_ticks(ax_phase, 2 * np.pi / k_max_rad_per_m, 1000.0)
        ax_phase.set_xlabel("wavelength 2 pi / k [m]")
    if show_table:
        ax_table.axis("off")
        columns = []
        for rail in parameters:
            columns.append((f"{rail}", parameters[rail]))
            if reference is not None and rail in reference:
                columns.append((f"{rail} (ref.)", reference[rail]))
        cells = [[f"{float(getattr(values, name)):.3f}" for _, values in columns] for name, _ in FILTER_TABLE_ROWS]
        table = ax_table.table(
            cellText=cells,
            rowLabels=[label for _, label in FILTER_TABLE_ROWS],
            colLabels=[label for label, _ in columns],
            loc="center",
        )
        table.auto_set_font_size(False)
        table.set_fontsize(8)
        table.scale(1.0, 1.3)
        ax_table.set_title("filter parameters" + (" (ref. = reference set)" if reference else ""))
    return fig


# --------------------------------------------------------------------------
# Fig. 8: inertial against trolley


def plot_profile_comparison(
    milepost_m: Any,
    inertial_mm: Any,
    trolley_mm: Any,
    *,
    rail: str = "",
    calibration_stretch_m: Sequence[float] | None = None,
    gain_standard_error: float | None = None,
    ax: Any = None,
) -> Any:
    """Inertial and trolley profile of one rail along the window (paper Fig. 8).

    Parameters
    ----------
    milepost_m
        Mileposts [m].
    inertial_mm, trolley_mm
        Profiles [mm], positive up.
    rail
        Rail name for the title.
    calibration_stretch_m
        ``(start, end)`` [m] of the calibration stretch, shaded if given.
    gain_standard_error
        The calibrated chain's gain standard error (a share, 0.03 is 3 %):
        the inertial profile is drawn with a band of one standard error of
        its amplitude around it, if given.
    ax
        Axes to draw on, or None.

    Returns
    -------
    matplotlib.axes.Axes
    """
    s = _array(milepost_m, "milepost_m")
    inertial, trolley = _array(inertial_mm, "inertial_mm"), _array(trolley_mm, "trolley_mm")
    _same_length(milepost_m=s, inertial_mm=inertial, trolley_mm=trolley)
    ax = _axes(ax, (10.0, 4.0))
    ax.plot(s, trolley, color=TROLLEY_COLOUR, lw=1.8, label="trolley")  # wider: visible under the inertial line
    ax.plot(s, inertial, color=INERTIAL_COLOUR, lw=1.0, label="inertial")
    if gain_standard_error is not None and gain_standard_error > 0:
        spread = abs(float(gain_standard_error)) * np.abs(inertial)
        ax.fill_between(
            s,
            inertial - spread,
            inertial + spread,
            color=INERTIAL_COLOUR,
            alpha=0.25,
            lw=0,
            label=f"chain gain \u00b11 SE ({100 * gain_standard_error:.1f} %)",
        )
    if calibration_stretch_m is not None:
        start, end = (float(v) for v in calibration_stretch_m)
        ax.axvspan(start, end, color="0.85", zorder=0, label="calibration stretch")
    ax.set_ylabel("vertical profile [mm]")
    ax.set_title(f"vertical profile{' of the ' + rail + ' rail' if rail else ''}: inertial against trolley")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    format_milepost_axis(ax)
    return ax


# --------------------------------------------------------------------------
# Fig. 9: defects


def _limit_of(kind: str, defects: Iterable[Any], limits_mm: Mapping[str, float] | None) -> float | None:
    if limits_mm is not None and kind in limits_mm:
        return float(limits_mm[kind])
    for defect in defects:
        if str(defect.kind) == kind and getattr(defect, "limit_mm", None) is not None:
            return float(defect.limit_mm)
    return None


def plot_defect_map(
    inertial_defects: Iterable[Any],
    trolley_defects: Iterable[Any],
    *,
    window_m: Sequence[float],
    rails: Sequence[str] = RAILS,
    kinds: Sequence[str] = ("difference", "variation"),
    limits_mm: Mapping[str, float] | None = None,
    fig: Any = None,
) -> Any:
    """Where each method finds NRV defects, on both rails (paper Fig. 9).

    One panel per rail; one row per kind and method, a bar over each defect
    from ``start_m`` to ``end_m`` and a dot at its peak, so that overlapping
    bars of the two methods show agreement at a glance.

    Parameters
    ----------
    inertial_defects, trolley_defects
        Defects (objects with ``rail``, ``kind``, ``start_m``, ``end_m``,
        ``peak_milepost_m``, ``value_mm``; optionally ``limit_mm``).
    window_m
        ``(start, end)`` of the window [m].
    rails
        Rails, one panel each.
    kinds
        Defect kinds, one pair of rows each.
    limits_mm
        ``{kind: limit [mm]}`` shown in the row labels; otherwise taken from
        the defects' ``limit_mm`` where present.
    fig
        Figure to draw on (cleared), or None.

    Returns
    -------
    matplotlib.figure.Figure
    """
    inertial_defects, trolley_defects = list(inertial_defects), list(trolley_defects)
    start, end = (float(v) for v in window_m)
    fig = _figure(fig, (10.0, 1.2 + 1.3 * len(rails) * len(kinds)))
    axes = np.atleast_1d(fig.subplots(len(rails), 1, sharex=True, squeeze=False)[:, 0])
    width_floor = 0.002 * (end - start)  # a one-sample defect stays visible
    for ax, rail in zip(axes, rails):
        labels = []
        row = 0
        for kind in kinds:
            limit = _limit_of(kind, inertial_defects + trolley_defects, limits_mm)
            limit_text = f" > {limit:g} mm" if limit is not None else ""
            for method, defects, colour in (
                ("trolley", trolley_defects, TROLLEY_COLOUR),
                ("inertial", inertial_defects, INERTIAL_COLOUR),
            ):
                chosen = [d for d in defects if str(d.rail) == rail and str(d.kind) == kind]
                bars = [(float(d.start_m), max(float(d.end_m) - float(d.start_m), width_floor)) for d in chosen]
                if bars:
                    ax.broken_barh(bars, (row - 0.35, 0.7), facecolors=colour, alpha=0.75)
                    ax.plot([float(d.peak_milepost_m) for d in chosen], [row] * len(chosen), "k|", ms=10)
                labels.append(f"{method}: {kind}{limit_text}")
                row += 1
        ax.set_yticks(range(row), labels, fontsize="small")
        ax.set_ylim(-0.7, row - 0.3)
        ax.set_xlim(start, end)
        ax.grid(axis="x", alpha=0.3)
        ax.set_title(f"{rail} rail: NRV defects (bar = extent, tick = peak)")
    format_milepost_axis(axes[-1])
    return fig


def plot_defect_measure(
    milepost_m: Any,
    measures_mm: Mapping[str, Any],
    *,
    kind: str,
    limit_mm: float | None = None,
    rail: str = "",
    ax: Any = None,
) -> Any:
    """A defect measure along the track against its NRV limit.

    Parameters
    ----------
    milepost_m
        Mileposts [m].
    measures_mm
        ``{method: values [mm]}``, e.g. the difference ``|z(s)|`` or the
        variation ``|z(s) - z(s - 3 m)|`` of each method.
    kind
        ``"difference"`` or ``"variation"`` (label only).
    limit_mm
        NRV limit [mm], drawn as a horizontal line.
    rail
        Rail name for the title.
    ax
        Axes to draw on, or None.

    Returns
    -------
    matplotlib.axes.Axes
    """
    s = _array(milepost_m, "milepost_m")
    ax = _axes(ax, (10.0, 3.5))
    colours = {"inertial": INERTIAL_COLOUR, "trolley": TROLLEY_COLOUR}
    for method, values in measures_mm.items():
        values = _array(values, method)
        _same_length(milepost_m=s, **{method: values})
        ax.plot(s, values, lw=0.9, color=colours.get(method), label=method)
    if limit_mm is not None:
        ax.axhline(float(limit_mm), color="k", ls="--", lw=1.0, label=f"NRV limit {float(limit_mm):g} mm")
    ax.set_ylabel(f"{kind} [mm]")
    ax.set_title(f"{kind}{' of the ' + rail + ' rail' if rail else ''} against its NRV limit")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    format_milepost_axis(ax)
    return ax


# --------------------------------------------------------------------------
# Fig. 10: spectrum


def plot_spectrum(
    profiles_mm: Mapping[str, Any],
    spacing_m: float,
    *,
    wavelength_range_m: tuple[float, float] = (2.0, 300.0),
    bands: Mapping[str, WavelengthBand] = EN13848_BANDS,
    log_amplitude: bool = False,
    rail: str = "",
    ax: Any = None,
) -> Any:
    """Spectral amplitude against wavelength with the EN 13848 bands shaded (paper Fig. 10).

    The amplitude is :func:`trackcal.model.defects.spectral_amplitude` (eqs. 14-15) of each
    profile, mean removed; a profile with a NaN is left out (its spectrum is undefined).

    Parameters
    ----------
    profiles_mm
        ``{label: profile [mm]}`` on a grid of ``spacing_m`` (e.g. inertial
        and trolley).
    spacing_m
        Grid spacing [m].
    wavelength_range_m
        Wavelengths drawn [m] (logarithmic axis).
    bands
        Bands to shade; D1, D2, D3 are shaded (combined bands are not).
    log_amplitude
        Logarithmic amplitude axis (shows the weak short waves).
    rail
        Rail name for the title.
    ax
        Axes to draw on, or None.

    Returns
    -------
    matplotlib.axes.Axes
    """
    from matplotlib.transforms import blended_transform_factory

    ax = _axes(ax, (8.0, 4.5))
    for name in ("D1", "D2", "D3"):
        if name in bands:
            b = bands[name]
            ax.axvspan(b.shortest_m, b.longest_m, color=BAND_COLOURS[name], alpha=0.6, zorder=0, lw=0)
            centre = math.sqrt(b.shortest_m * b.longest_m)
            ax.text(
                centre,
                0.97,
                f"{name}\n{b.shortest_m:g}-{b.longest_m:g} m",
                ha="center",
                va="top",
                fontsize="small",
                transform=blended_transform_factory(ax.transData, ax.transAxes),
            )
    colours = {"inertial": INERTIAL_COLOUR, "trolley": TROLLEY_COLOUR}
    for label, profile in profiles_mm.items():
        z = _array(profile, label)
        if not np.all(np.isfinite(z)):
            continue  # its spectrum would be NaN throughout: nothing to draw
        wavelength, amplitude = spectral_amplitude(np.arange(z.size) * spacing_m, z)
        keep = (wavelength >= wavelength_range_m[0]) & (wavelength <= wavelength_range_m[1])
        ax.plot(wavelength[keep], amplitude[keep], lw=1.0, color=colours.get(label), label=label)
    ax.set_xscale("log")
    if log_amplitude:
        ax.set_yscale("log")
    ax.set_xlim(*wavelength_range_m)
    _wavelength_ticks(ax, *wavelength_range_m)
    ax.set_xlabel("wavelength [m]")
    ax.set_ylabel("amplitude [mm]")
    ax.set_title(f"spectral amplitude{' of the ' + rail + ' rail' if rail else ''}")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="center right", fontsize="small")
    return ax


# --------------------------------------------------------------------------
# Bland-Altman


def plot_bland_altman(
    inertial_mm: Any,
    trolley_mm: Any,
    *,
    rail: str = "",
    band: str = "",
    max_points: int = 5000,
    ax: Any = None,
) -> Any:
    """Bland-Altman plot: difference against mean with bias and 95 % limits.

    Parameters
    ----------
    inertial_mm, trolley_mm
        Profiles on the same grid [mm] (unfiltered or band-filtered).
    rail, band
        For the title.
    max_points
        At most this many points are drawn (evenly thinned); the lines use
        every sample.
    ax
        Axes to draw on, or None.

    Returns
    -------
    matplotlib.axes.Axes
    """

    inertial, trolley = _array(inertial_mm, "inertial_mm"), _array(trolley_mm, "trolley_mm")
    _same_length(inertial_mm=inertial, trolley_mm=trolley)
    limits = bland_altman(inertial, trolley)
    mean = 0.5 * (inertial + trolley)
    difference = inertial - trolley
    step = max(1, int(math.ceil(mean.size / max_points)))
    ax = _axes(ax, (6.0, 4.5))
    ax.plot(mean[::step], difference[::step], ".", ms=2, color="0.3", alpha=0.5)
    ax.axhline(limits.bias, color="k", lw=1.2, label=f"bias {limits.bias:.2f} mm")
    for value, label in ((limits.upper, "+1.96 SD"), (limits.lower, "-1.96 SD")):
        ax.axhline(value, color=INERTIAL_COLOUR, ls="--", lw=1.0, label=f"{label}: {value:.2f} mm")
    ax.set_xlabel("mean of inertial and trolley [mm]")
    ax.set_ylabel("inertial - trolley [mm]")
    where = " ".join(part for part in (f"{rail} rail" if rail else "", band) if part)
    ax.set_title("Bland-Altman" + (f": {where}" if where else ""))
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return ax


# --------------------------------------------------------------------------
# identifiability of the calibration


def plot_correction_response(
    wavelength_m: Any,
    responses: Mapping[str, Any],
    *,
    title: str = "correction Z/X1",
    bands: Mapping[str, WavelengthBand] = EN13848_BANDS,
    ax: Any = None,
) -> Any:
    """Gain and phase of a calibrated correction against wavelength, EN bands shaded.

    Works for any model variant (the paper's L(k) P(k) H1 or the sensor
    model): ``responses`` are the complex ratios Z/X1 per rail, e.g. from
    :func:`trackcal.workflows.validate.correction_response`.

    Parameters
    ----------
    wavelength_m
        Wavelengths [m].
    responses
        ``{rail: complex array}`` of the same length.
    title
        Axes title.
    bands
        Bands to shade (D1, D2, D3).
    ax
        Axes for the gain (a twin axes carries the phase), or None.

    Returns
    -------
    matplotlib.axes.Axes
        The gain axes.
    """
    wavelength = _array(wavelength_m, "wavelength_m")
    ax = _axes(ax, (8.0, 4.5))
    phase_ax = ax.twinx()
    styles = ("-", "--", ":")
    for (rail, response), style in zip(responses.items(), styles):
        response = np.asarray(response)
        _same_length(wavelength_m=wavelength, response=response)
        ax.plot(wavelength, np.abs(response), style, color=INERTIAL_COLOUR, lw=1.4, label=f"{rail}: gain")
        phase_ax.plot(
            wavelength, np.degrees(np.angle(response)), style, color="tab:purple", lw=1.0, label=f"{rail}: phase"
        )
    for name in ("D1", "D2", "D3"):
        if name in bands:
            band = bands[name]
            ax.axvspan(band.shortest_m, band.longest_m, color=BAND_COLOURS.get(name, "0.9"), alpha=0.25, lw=0)
            ax.text(
                np.sqrt(band.shortest_m * band.longest_m),
                0.02,
                name,
                transform=ax.get_xaxis_transform(),
                ha="center",
                fontsize="small",
            )
    ax.set_xscale("log")
    ax.set_xlabel("wavelength [m]")
    ax.set_ylabel("gain |Z/X1| [-]", color=INERTIAL_COLOUR)
    phase_ax.set_ylabel("phase of Z/X1 [deg] (numpy convention)", color="tab:purple")
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    lines = ax.get_legend_handles_labels()
    phase_lines = phase_ax.get_legend_handles_labels()
    ax.legend(lines[0] + phase_lines[0], lines[1] + phase_lines[1], fontsize="small", loc="upper left")
    return ax


def plot_cost_profile(
    values: Any,
    costs: Any,
    *,
    name: str,
    best: float | None = None,
    relative: bool = True,
    ax: Any = None,
) -> Any:
    """Cost along one parameter, the others fixed or re-optimised (a profile).

    Parameters
    ----------
    values
        Parameter values (units in ``name``, e.g. ``k1_N_per_m``).
    costs
        Cost at each value.
    name
        Parameter name with units, for the axis label.
    best
        Calibrated value, marked with a vertical line.
    relative
        Plot ``cost / min(cost)`` (a flat profile = weakly identifiable).
    ax
        Axes to draw on, or None.

    Returns
    -------
    matplotlib.axes.Axes
    """
    x, y = _array(values, "values"), _array(costs, "costs")
    _same_length(values=x, costs=y)
    ax = _axes(ax, (5.0, 3.5))
    finite = np.isfinite(y)
    lowest = float(np.min(y[finite])) if np.any(finite) else float("nan")
    y_plot = y / lowest if relative and lowest > 0 else y
    ax.plot(x, y_plot, "o-", ms=3, lw=1.2, color="k")
    if best is not None:
        ax.axvline(float(best), color=INERTIAL_COLOUR, ls="--", lw=1.0, label=f"calibrated {float(best):.4g}")
        ax.legend(fontsize="small", loc="best")
    ax.set_xlabel(name)
    ax.set_ylabel("cost / minimum [-]" if relative and lowest > 0 else "cost")
    ax.set_title(f"cost profile along {name}")
    ax.grid(alpha=0.3)
    return ax


def plot_correlation_matrix(matrix: Any, names: Sequence[str], *, ax: Any = None, annotate: bool = True) -> Any:
    """Heat-map of a parameter correlation matrix (values in [-1, 1]).

    Parameters
    ----------
    matrix
        Square correlation matrix.
    names
        Parameter names, one per row.
    ax
        Axes to draw on, or None.
    annotate
        Write each value in its cell.

    Returns
    -------
    matplotlib.axes.Axes
    """
    c = np.asarray(matrix, dtype=float)
    if c.ndim != 2 or c.shape[0] != c.shape[1] or c.shape[0] != len(names):
        raise ValueError(f"matrix must be square with one row per name; got shape {c.shape} and {len(names)} names")
    ax = _axes(ax, (6.0, 5.0))
    image = ax.imshow(c, vmin=-1.0, vmax=1.0, cmap="RdBu_r")
    ax.figure.colorbar(image, ax=ax, label="correlation [-]")
    ax.set_xticks(range(len(names)), names, rotation=60, ha="right", fontsize="small")
    ax.set_yticks(range(len(names)), names, fontsize="small")
    if annotate:
        for i in range(c.shape[0]):
            for j in range(c.shape[1]):
                if np.isfinite(c[i, j]):
                    ax.text(
                        j,
                        i,
                        f"{c[i, j]:.2f}",
                        ha="center",
                        va="center",
                        fontsize=6,
                        color="w" if abs(c[i, j]) > 0.6 else "k",
                    )
    ax.set_title("parameter correlation")
    return ax


def plot_identifiability(
    cost_profiles: Mapping[str, tuple[Any, Any]],
    correlation: Any,
    names: Sequence[str],
    *,
    best: Mapping[str, float] | None = None,
    fig: Any = None,
) -> Any:
    """Identifiability of the calibration: cost profiles and correlation matrix.

    Parameters
    ----------
    cost_profiles
        ``{parameter name: (values, costs)}``, e.g. along ``k1_N_per_m`` and
        ``c2_N_s_per_m``.
    correlation
        Correlation matrix of the estimates (e.g. from the Gauss-Newton
        covariance ``(J^T J)^-1``), one row per entry of ``names``.
    names
        Parameter names of the matrix.
    best
        ``{parameter name: calibrated value}`` marked on the profiles.
    fig
        Figure to draw on (cleared), or None.

    Returns
    -------
    matplotlib.figure.Figure
    """
    count = len(cost_profiles)
    fig = _figure(fig, (4.0 * max(count, 1) + 6.0, 4.5))
    grid = fig.add_gridspec(1, count + 1, width_ratios=[1.0] * count + [1.5])
    for index, (name, (values, costs)) in enumerate(cost_profiles.items()):
        plot_cost_profile(
            values, costs, name=name, best=None if best is None else best.get(name), ax=fig.add_subplot(grid[0, index])
        )
    plot_correlation_matrix(correlation, names, ax=fig.add_subplot(grid[0, count]))
    return fig
