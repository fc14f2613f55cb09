"""Validation of a processed run against its trolley survey, and the report.

:func:`validate_run` processes the run with a parameter set, brings the
trolley onto the same milepost grid, and compares both over a window
(:mod:`trackcal.validation`); :func:`write_validation` writes
``metrics.json``, the figures and the report, all or nothing.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from trackcal.model.rails import RAILS
from trackcal.model.defects import Defect, find_defects
from trackcal.io.atomic import atomic_output_dir
from trackcal.io.text import write_utf8
from trackcal.errors import InputError
from trackcal.io.paramfile import CalibratedParameters, paper_parameters
from trackcal.workflows.process import ProcessingOptions, ProcessingResult, process_run
from trackcal.io.run import Run
from trackcal.validation.comparison import compare_profiles
from trackcal.validation.defects import match_defects
from trackcal.validation.overlap import check_overlap
from trackcal.validation.result import ValidationResult
from trackcal.report import figures as plotting
from trackcal.report.document import ReportSection, glance_section, line_view_section, validation_sections, write_report
from trackcal.report.line_view import write_line_view
from trackcal.workflows.process import rail_corrections
from trackcal.workflows.checks import check_range_in_survey, survey_extent_m

__all__ = [
    "ValidationOutcome",
    "trolley_on_grid",
    "validate_run",
    "correction_response",
    "validation_figures",
    "write_validation",
]


@dataclass
class ValidationOutcome:
    """What :func:`validate_run` found.

    Attributes
    ----------
    result
        The comparison figures (metrics.json).
    processing
        The processed run (whole run, not only the window).
    window_m
        Validation window [m].
    milepost_m
        Grid of the window [m].
    inertial_mm, trolley_mm
        Per rail, both profiles on that grid [mm].
    inertial_defects, trolley_defects
        NRV defects of each method inside the window.
    calibration_stretch_m
        Stretch the parameters were calibrated on, if known.
    """

    result: ValidationResult
    processing: ProcessingResult
    window_m: tuple[float, float]
    milepost_m: np.ndarray
    inertial_mm: dict[str, np.ndarray]
    trolley_mm: dict[str, np.ndarray]
    inertial_defects: list[Defect]
    trolley_defects: list[Defect]
    calibration_stretch_m: tuple[float, float] | None = None
    notes: list[str] = field(default_factory=list)


def trolley_on_grid(run: Run, milepost_m: np.ndarray) -> dict[str, np.ndarray]:
    """The trolley profile of each rail linearly interpolated onto a grid [mm] (NaN outside)."""
    trolley = run.trolley
    if trolley is None:
        raise InputError(run.path or "run", "validation needs trolley.csv", column=None)
    survey_milepost, _ = run.survey_mileposts
    order = np.argsort(survey_milepost)
    s = np.asarray(survey_milepost, dtype=float)[order]
    out = {}
    for rail, values in (("left", trolley.z_left_mm), ("right", trolley.z_right_mm)):
        z = np.asarray(values, dtype=float)[order]
        out[rail] = np.interp(milepost_m, s, z, left=np.nan, right=np.nan)
    return out


def validate_run(
    run: Run,
    parameters: CalibratedParameters,
    window_m: Sequence[float],
    *,
    allow_overlap: bool = False,
    options: ProcessingOptions | None = None,
    processing: ProcessingResult | None = None,
    max_defect_distance_m: float = 10.0,
) -> ValidationOutcome:
    """Compare the inertial profile of a run with its trolley survey over a window.

    Parameters
    ----------
    run
        Run with trolley.csv.
    parameters
        Parameter set; its provenance ``stretch_m`` is the calibration
        stretch that the window must not overlap.
    window_m
        ``(start, end)`` milepost of the validation window [m].
    allow_overlap
        Accept a window that overlaps the calibration stretch (recorded and
        reported; the figures are then flattered).
    options
        Processing options.
    processing
        An already processed run (skips processing).
    max_defect_distance_m
        Largest peak distance at which two defects are one [m].

    Returns
    -------
    ValidationOutcome
    """
    window = (float(min(window_m)), float(max(window_m)))

    check_range_in_survey(
        window, survey_extent_m(run), path=Path(run.path or "run") / "trolley.csv", option="--window", what="window"
    )
    stretch = parameters.provenance.get("stretch_m") if parameters.provenance else None
    stretch = tuple(float(v) for v in stretch) if stretch else None
    overlap = check_overlap(window, stretch, allow=allow_overlap)
    processing = processing or process_run(run, parameters, options)
    grid = processing.milepost_m
    inside = (grid >= window[0]) & (grid <= window[1])
    milepost = grid[inside]
    trolley = trolley_on_grid(run, milepost)
    spacing = float(np.median(np.diff(grid)))
    comparisons = {}
    inertial_mm: dict[str, np.ndarray] = {}
    trolley_mm: dict[str, np.ndarray] = {}
    notes: list[str] = []
    block, milepost = _compared_block(run, processing, inside, milepost, trolley, window, notes)
    for rail in RAILS:
        z = processing.z_mm.get(rail)
        if z is None:
            continue
        inertial = z[inside][block]
        reference = trolley[rail][block]
        if not (np.all(np.isfinite(inertial)) and np.all(np.isfinite(reference))):
            notes.append(f"{rail} rail: gaps inside the window; not validated")
            continue
        inertial_mm[rail], trolley_mm[rail] = inertial, reference
        comparisons[rail] = compare_profiles(milepost, inertial, reference, rail=rail, spacing_m=spacing)
    limits, line_speed = processing.nrv_limits, processing.line_speed_km_per_h
    inertial_defects = [
        d for rail in inertial_mm for d in find_defects(milepost, inertial_mm[rail], rail, limits, line_speed)
    ]
    trolley_defects = [
        d for rail in trolley_mm for d in find_defects(milepost, trolley_mm[rail], rail, limits, line_speed)
    ]
    matching = match_defects(
        inertial_defects,
        trolley_defects,
        max_distance_m=max_defect_distance_m,
        window_length_m=float(milepost[-1] - milepost[0]),
    )
    provenance = {
        "run": run.metadata.name,
        "run_sha256": run.sha256,
        "parameters": str(parameters.source) if parameters.source else parameters.kind,
        "parameter_provenance": parameters.provenance,
        "model_variant": parameters.variant,
        "line_speed_km_per_h": line_speed,
        "notes": notes,
    }
    result = ValidationResult(rails=comparisons, defects=matching, overlap=overlap, provenance=provenance)
    return ValidationOutcome(
        result=result,
        processing=processing,
        window_m=window,
        milepost_m=milepost,
        inertial_mm=inertial_mm,
        trolley_mm=trolley_mm,
        inertial_defects=inertial_defects,
        trolley_defects=trolley_defects,
        calibration_stretch_m=stretch,
        notes=notes,
    )


def _compared_block(
    run: Run,
    processing: ProcessingResult,
    inside: np.ndarray,
    milepost: np.ndarray,
    trolley: dict[str, np.ndarray],
    window: tuple[float, float],
    notes: list[str],
) -> tuple[slice, np.ndarray]:
    """The contiguous block of the window's grid where both profiles of every rail are finite, and its mileposts."""
    common = np.ones(milepost.size, dtype=bool)
    for rail in RAILS:
        z = processing.z_mm.get(rail)
        if z is None:
            notes.append(f"{rail} rail: no inertial profile; not validated")
            continue
        common &= np.isfinite(z[inside]) & np.isfinite(trolley[rail])
    if not np.any(common):
        raise InputError(
            run.path or "run",
            f"no milepost of the window {window[0]:.1f}-{window[1]:.1f} m has both an inertial and a trolley profile",
        )
    # one contiguous block, so that band-pass filters and lags see a uniform grid
    first, last = np.flatnonzero(common)[[0, -1]]
    if not np.all(common[first : last + 1]):
        notes.append(
            "the window has gaps in the inertial or trolley profile; "
            "compared from the first to the last point with both"
        )
    block = slice(first, last + 1)
    milepost = milepost[block]
    if milepost[-1] - milepost[0] < 0.9 * (window[1] - window[0]):
        notes.append(
            f"only {milepost[-1] - milepost[0]:.0f} m of the {window[1] - window[0]:.0f} m window have both profiles"
        )
    return block, milepost


def correction_response(outcome: ValidationOutcome, wavelength_m: np.ndarray) -> dict[str, np.ndarray]:
    """Per rail, the complex response Z/X1 of the correction at the run's mean moving speed."""

    processing = outcome.processing
    moving_speed = processing.positions.speed_m_per_s[processing.positions.moving]
    speed = float(np.mean(moving_speed)) if moving_speed.size else 10.0
    k = 2 * np.pi / np.asarray(wavelength_m, dtype=float)
    run_vehicle = next(iter(processing.vehicles.values()))
    operators, _, _ = rail_corrections(
        processing.parameters, list(processing.vehicles), run_vehicle, apply_position_offset=False
    )
    return {rail: operator(np.ones_like(k, dtype=complex), k, speed) for rail, operator in operators.items()}


def gain_standard_error(
    parameters: Any, rail: str, speed_m_per_s: float | None, bands: tuple[str, ...] = ("D1", "D2")
) -> float | None:
    """The calibrated chain's gain standard error [share] for ``rail`` at the speed nearest ``speed_m_per_s``.

    The largest over ``bands`` of what the parameter file records
    (``provenance.rails.<rail>.uncertainty.gain_standard_error``,
    :mod:`trackcal.calib.uncertainty`); None where it records none.
    """
    try:
        table = parameters.provenance["rails"][rail]["uncertainty"]["gain_standard_error"]
    except (KeyError, TypeError):
        return None
    values = []
    for band in bands:
        row = table.get(band) or {}
        if not row:
            continue
        speeds = {float(key.split("_")[0]): value for key, value in row.items()}
        nearest = min(speeds, key=lambda km_per_h: abs(km_per_h / 3.6 - (speed_m_per_s or km_per_h / 3.6)))
        values.append(float(speeds[nearest]))
    return max(values) if values else None


def _moving_speed(processing: Any) -> float | None:
    """The run's mean speed while moving [m/s]."""
    positions = processing.positions
    moving = np.asarray(positions.moving, dtype=bool)
    return float(np.mean(np.asarray(positions.speed_m_per_s)[moving])) if moving.any() else None


def validation_figures(outcome: ValidationOutcome) -> dict[str, Any]:
    """The figures of a validation (paper Figs. 6, 8, 9, 10 and more), by file stem."""

    figures: dict[str, Any] = {}
    stretch = outcome.calibration_stretch_m
    fig = plotting.new_figure(figsize=(10, 6.5))
    axes = fig.subplots(len(outcome.inertial_mm), 1, sharex=True, squeeze=False)[:, 0]
    for ax, rail in zip(axes, outcome.inertial_mm):
        plotting.plot_profile_comparison(
            outcome.milepost_m,
            outcome.inertial_mm[rail],
            outcome.trolley_mm[rail],
            rail=rail,
            calibration_stretch_m=stretch,
            gain_standard_error=gain_standard_error(
                outcome.processing.parameters, rail, _moving_speed(outcome.processing)
            ),
            ax=ax,
        )
    figures["profiles"] = fig

    limits = outcome.processing.nrv_limits
    figures["defect_map"] = plotting.plot_defect_map(
        outcome.inertial_defects,
        outcome.trolley_defects,
        window_m=outcome.window_m,
        limits_mm={
            "difference": limits.difference_mm,
            "variation": limits.variation_limit_mm(outcome.processing.line_speed_km_per_h),
        },
        fig=plotting.new_figure(figsize=(10, 5)),
    )
    spacing = float(np.median(np.diff(outcome.milepost_m)))
    fig = plotting.new_figure(figsize=(10, 4.5))
    axes = fig.subplots(1, len(outcome.inertial_mm), squeeze=False)[0]
    for ax, rail in zip(axes, outcome.inertial_mm):
        plotting.plot_spectrum(
            {"inertial": outcome.inertial_mm[rail], "trolley": outcome.trolley_mm[rail]}, spacing, rail=rail, ax=ax
        )
    figures["spectrum"] = fig

    fig = plotting.new_figure(figsize=(10, 4.5))
    axes = fig.subplots(1, len(outcome.inertial_mm), squeeze=False)[0]
    for ax, rail in zip(axes, outcome.inertial_mm):
        plotting.plot_bland_altman(outcome.inertial_mm[rail], outcome.trolley_mm[rail], rail=rail, ax=ax)
    figures["bland_altman"] = fig

    parameters = outcome.processing.parameters
    if parameters.variant == "paper" and all(p.filter is not None for p in parameters.rails.values()):
        reference = {rail: p.filter for rail, p in paper_parameters().rails.items()}
        figures["filter_functions"] = plotting.plot_filter_functions(
            {rail: p.filter for rail, p in parameters.rails.items()},
            reference=reference,
            fig=plotting.new_figure(figsize=(11, 4.5)),
        )
    wavelength = np.geomspace(2.0, 300.0, 400)
    figures["correction_response"] = plotting.plot_correction_response(
        wavelength,
        correction_response(outcome, wavelength),
        ax=None,
        title=f"correction Z/X1 at the mean speed ({parameters.variant} variant)",
    ).figure
    return figures


def write_validation(
    outcome: ValidationOutcome,
    out_dir: str | Path,
    *,
    title: str = "trackcal validation",
    extra_sections: Sequence[ReportSection] = (),
    extra_figures: Mapping[str, Any] | None = None,
    headline_extra: Mapping[str, Any] | None = None,
    line_map: Any | None = None,
    trailing_sections: Sequence[ReportSection] = (),
) -> dict[str, Path]:
    """Write metrics.json, one PNG per figure, report.html and report.pdf, all or nothing.

    With ``line_map`` (a :class:`trackcal.linemap.snapshot.MapSnapshot`) the
    folder also gets ``line.html``, the map's interactive page, and the report
    a "Line map" section that links to it.

    The report opens on :func:`trackcal.report.document.glance_section` (verdict, headline table with the rails as
    columns, the profile figure), then ``extra_sections``, the validation's sections and the other figures, then
    the line map and ``trailing_sections`` (long notes). metrics.json keeps the flat ``headline``.
    """

    out_dir = Path(out_dir)
    figures = validation_figures(outcome)
    figures.update(extra_figures or {})
    document = outcome.result.to_json_dict()
    # the report opens on the verdict, the headline table (rails as columns) and the profiles; the rest follows
    glance = glance_section(outcome.result, figures.get("profiles"), headline_extra)
    sections = [glance] + list(extra_sections) + validation_sections(outcome.result)
    others = [figure for stem, figure in figures.items() if stem != "profiles"]
    sections.append(
        ReportSection(
            "Figures",
            "Defect map (NRV 7-3-5.5), spectral amplitude with the EN 13848 bands, "
            "Bland-Altman, and the calibrated correction.",
            figures=others,
            tables=[],
        )
    )
    with atomic_output_dir(out_dir) as staging:
        write_utf8(staging / "metrics.json", json.dumps(document, indent=2, allow_nan=False) + "\n")
        figure_dir = staging / "figures"
        figure_dir.mkdir()
        for stem, figure in figures.items():
            plotting.save_figure(figure, figure_dir / f"{stem}.png")
        if line_map is not None:
            summary = write_line_view(line_map, staging / "line.html")
            sections.append(line_view_section(summary, line_map, "line.html"))
        sections += list(trailing_sections)
        paths = write_report(staging, title, {}, sections)
    written = {
        "metrics": out_dir / "metrics.json",
        "html": out_dir / Path(paths.html).name,
        "pdf": out_dir / Path(paths.pdf).name,
        "figures": out_dir / "figures",
    }
    if line_map is not None:
        written["line_view"] = out_dir / "line.html"
    return written
