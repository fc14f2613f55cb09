"""The main job: calibrate on the paper's 156.5 m stretch, validate over 1500 m, report.

``trackcal demo`` (and ``make demo``) runs it on the embedded default line
(``data/lines/alicante-l1``, a simulated recording of Alicante tram line 1
between mileposts 37+642 and 40+038). Three parameter sets are compared on
the same validation window, which does not overlap the calibration stretch:

- the paper's Table 2 and Table 3 as printed;
- the paper's model (L(k), P(k), H1) calibrated on the stretch;
- the sensor model (the default variant, :mod:`trackcal.calib.variants`) calibrated on
  the stretch; its figures are the headline.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from trackcal.calib.optimise import SearchOptions
from trackcal.io.atomic import atomic_output_dir
from trackcal.io.paramfile import paper_parameters, save_parameters
from trackcal.io.run import Run
from trackcal.io.run_reader import read_run
from trackcal.io.shipped import LINES_DIR
from trackcal.model.chain_types import ChainOptions
from trackcal.model.moving_segments import moving_segments
from trackcal.model.integration import integrate_acceleration
from trackcal.report import figures as plotting
from trackcal.report.document import ReportSection
from trackcal.report.tables import identifiability_rows
from trackcal.workflows.calibrate import RunCalibration, calibrate_run, calibrate_runs
from trackcal.workflows.calibration_options import CalibrationOptions
from trackcal.workflows.demo_map import DemoRun, cut_survey, demo_line_map, simulate_line_runs
from trackcal.workflows.process import ProcessingOptions, ProcessingResult, process_run, write_outputs
from trackcal.workflows.validate import ValidationOutcome, validate_run, write_validation
from trackcal.errors import ConfigError
from trackcal.workflows.checks import check_range_in_survey, check_stretch_resolves_band, survey_extent_m


__all__ = ["DemoSettings", "run_demo", "DEFAULT_LINE"]

DEFAULT_LINE = "alicante-l1"
PROCESS_FOLDER = "process"
VALIDATION_FOLDER = "validation"


@dataclass(frozen=True)
class DemoSettings:
    """Where the demo calibrates and validates.

    Parameters
    ----------
    run_folder
        Run folder with trolley.csv; ``None`` takes the default line.
    stretch_m
        Calibration stretch [m]: the paper's 156.5 m.
    window_m
        Validation window [m]: the paper's 1500 m, not overlapping the stretch.
    seed
        Seed of the global search.
    trials
        Optuna trials per rail (``None``: the method's default).
    identifiability
        Run the identifiability analysis (cost profiles along k1 and c2).
    line_map
        Also register more runs of the line into ``DIR/line-map.sqlite``
        (:mod:`trackcal.workflows.demo_map`) and report them.
    """

    run_folder: Path | None = None
    stretch_m: tuple[float, float] = (37800.0, 37956.5)
    window_m: tuple[float, float] = (38100.0, 39600.0)
    seed: int = 0
    trials: int | None = None
    identifiability: bool = True
    line_map: bool = True


def run_demo(
    out_dir: str | Path,
    settings: DemoSettings | None = None,
    *,
    echo: Callable[[str], None] = print,
    progress: bool = True,
) -> dict:
    """Calibrate, validate, assess and report; returns the headline and the paths.

    Writes into ``out_dir``: ``parameters-sensor.yaml`` and
    ``parameters-paper.yaml`` (calibrated, with provenance), ``process/``
    (profile.csv, defects.csv and the log of the whole run with the sensor
    set), ``line-map.sqlite`` (the line map, docs/line-map.md),
    ``validation/`` (metrics.json, figures, report.html, report.pdf).

    All or nothing: the folder is built beside ``out_dir`` and swapped in
    whole when everything is written (:func:`trackcal.io.atomic.atomic_output_dir`);
    a failure or a kill at any moment leaves ``out_dir`` as it was. An
    earlier demo's ``process/`` and ``validation/`` are replaced whole; other
    files in ``out_dir`` are kept. The outputs depend only on the inputs and
    the seed (the report's date on ``SOURCE_DATE_EPOCH`` where it is set;
    parameter files and logs carry their date and wall times in their
    provenance), so that two runs write the same report.
    """

    settings = settings or DemoSettings()
    out_dir = Path(out_dir)
    started = time.perf_counter()
    run_folder = settings.run_folder or LINES_DIR / DEFAULT_LINE / "run"
    steps = 6

    def step(number: int, text: str) -> None:
        echo(f"[{number}/{steps}] {text} ({time.perf_counter() - started:.1f} s)")

    step(1, f"reading {run_folder}")
    run = read_run(run_folder, require_trolley=True)
    stretch, window = settings.stretch_m, settings.window_m
    _check_settings(run, stretch, window)  # before anything is written
    # everything is built in a staging folder beside out_dir and swapped in by one exchange at the end:
    # a kill or an error at any moment leaves the old folder or the new one, never new parameters beside
    # an old report; process/ and validation/ are replaced whole (no figure of an earlier demo survives)
    with atomic_output_dir(out_dir, replaced=(PROCESS_FOLDER, VALIDATION_FOLDER)) as staging:
        outcome = _build(run, settings, staging, out_dir, step, echo, progress)
    step(6, f"done in {time.perf_counter() - started:.1f} s")
    outcome["paths"] = {key: out_dir / Path(path).relative_to(staging) for key, path in outcome["paths"].items()}
    outcome["wall_time_s"] = time.perf_counter() - started
    return outcome


def _build(
    run: Run,
    settings: DemoSettings,
    staging: Path,
    out_dir: Path,
    step: Callable[[int, str], None],
    echo: Callable[[str], None],
    progress: bool,
) -> dict:
    """Calibrate, validate and report into ``staging`` (the demo's output folder before it is swapped in)."""
    stretch, window = settings.stretch_m, settings.window_m
    simulated = simulate_line_runs(run) if settings.line_map else []
    step(
        2,
        f"calibrating the sensor model on the survey of "
        f"{stretch[0]:.1f}-{stretch[1]:.1f} m ({stretch[1] - stretch[0]:.1f} m) "
        f"and {len(simulated)} more runs of the line over their whole length, both rails",
    )
    sensor = _calibrate_sensor(run, settings, simulated, staging, echo, progress)

    step(3, "calibrating the paper's model (L(k), P(k), H1) on the same stretch, for comparison")
    paper = _calibrate_paper(run, settings, staging, progress)

    step(
        4,
        f"processing the whole run and validating over "
        f"{window[0]:.1f}-{window[1]:.1f} m ({window[1] - window[0]:.0f} m)",
    )
    outcomes = {}
    candidates = {
        "sensor model, calibrated": sensor.parameters,
        "paper model, calibrated": paper.parameters,
        "paper's Table 2 and 3": paper_parameters(),
    }
    processed = {}
    for label, parameters in candidates.items():
        options = ProcessingOptions(chain=ChainOptions(smoothing_width_rad_per_m=parameters.smoothing_width_rad_per_m))
        processed[label] = process_run(run, parameters, options)
        outcomes[label] = validate_run(run, parameters, window, processing=processed[label])
    headline_label = "sensor model, calibrated"
    write_outputs(processed[headline_label], run, staging / PROCESS_FOLDER)
    line_map = None
    if settings.line_map:
        line_map = _line_map(run, processed[headline_label], sensor, settings, staging, out_dir, simulated, echo)

    step(5, "writing the report")
    return _report(run, sensor, outcomes, headline_label, processed[headline_label], line_map, settings, staging)


def _calibrate_sensor(
    run: Run,
    settings: DemoSettings,
    simulated: list[tuple[DemoRun, Run]],
    staging: Path,
    echo: Callable[[str], None],
    progress: bool,
) -> RunCalibration:
    """Calibrate the sensor model on the stretch and the simulated runs, write its parameter file, echo its misfits."""
    stretch = settings.stretch_m
    # the survey cut to the stretch (the paper's situation): the rest of it judges the result on the window
    sensor = calibrate_runs(
        [cut_survey(run, stretch)] + [other for _, other in simulated],
        stretch,
        CalibrationOptions(
            variant="sensor",
            search=SearchOptions(seed=settings.seed, trials=settings.trials),
            identifiability=settings.identifiability,
            progress=progress,
            command="trackcal demo",
        ),
        echo=lambda line: None,
    )
    save_parameters(staging / "parameters-sensor.yaml", sensor.parameters)
    for rail, rail_result in sensor.result.rails.items():
        echo(
            f"      {rail}: misfit {rail_result.misfit_rms_mm:.3f} mm "
            f"RMS on the stretch, {rail_result.evaluations} evaluations"
        )
    return sensor


def _calibrate_paper(run: Run, settings: DemoSettings, staging: Path, progress: bool) -> RunCalibration:
    """Calibrate the paper's model on the stretch alone and write its parameter file."""
    stretch = settings.stretch_m
    paper = calibrate_run(
        cut_survey(run, stretch),
        stretch,
        variant="paper",
        chain_passes="first",
        search=SearchOptions(seed=settings.seed, trials=settings.trials),
        identifiability=False,
        progress=progress,
        command="trackcal demo",
        echo=lambda line: None,
    )
    save_parameters(staging / "parameters-paper.yaml", paper.parameters)
    return paper


def _line_map(
    run: Run,
    processed: ProcessingResult,
    sensor: RunCalibration,
    settings: DemoSettings,
    staging: Path,
    out_dir: Path,
    simulated: list[tuple[DemoRun, Run]],
    echo: Callable[[str], None],
) -> dict:
    """Register the run and the simulated runs into the demo's line map and echo what it holds."""
    stretch, window = settings.stretch_m, settings.window_m
    line_map = demo_line_map(
        run,
        processed,
        sensor.parameters,
        staging / "parameters-sensor.yaml",
        ProcessingOptions(chain=ChainOptions(smoothing_width_rad_per_m=sensor.parameters.smoothing_width_rad_per_m)),
        staging,
        stretch,
        window,
        simulated=simulated,
        echo=echo,
    )
    records = line_map["snapshot"].runs
    echo(
        f"      line map: {len(records)} runs "
        f"({sum(r.status == 'registered' for r in records)} registered by their profile), "
        f"fused r D1 on the window "
        + ", ".join(f"{rail} {v['fused_r_D1']:.3f}" for rail, v in line_map["agreement"].items())
        + f" -> {out_dir / Path(line_map['path']).name}"
    )
    return line_map


def _report(
    run: Run,
    sensor: RunCalibration,
    outcomes: dict[str, ValidationOutcome],
    headline_label: str,
    processed: ProcessingResult,
    line_map: dict | None,
    settings: DemoSettings,
    staging: Path,
) -> dict:
    """Write the validation report with the demo's sections and figures; the headline, the paths, the outcomes."""
    stretch, window = settings.stretch_m, settings.window_m
    main = outcomes[headline_label]
    sections = [
        # the calibrated values with what the stretch determines of them,
        # as one table (the verdicts in words: the notes at the end)
        ReportSection(
            "Calibration and identifiability",
            _calibration_text(sensor, stretch, window),
            figures=[],
            tables=[
                identifiability_rows(sensor.identifiability, _calibrated_values(sensor))
                if sensor.identifiability
                else _calibration_rows(sensor)
            ],
        ),
        ReportSection(
            "Three parameter sets on the validation window",
            "Same run, same window; only the parameters differ.",
            figures=[],
            tables=[_comparison_rows(outcomes)],
        ),
    ]
    if line_map is not None:
        sections.append(line_map["section"])
    extra_figures = _demo_figures(run, sensor, processed)
    headline = {
        "parameter set": headline_label,
        "calibration stretch [m]": f"{stretch[0]:.1f}-{stretch[1]:.1f}",
        "validation window [m]": f"{window[0]:.0f}-{window[1]:.0f}",
    }
    paths = write_validation(
        main,
        staging / VALIDATION_FOLDER,
        title="trackcal demo: Alicante tram line 1 (simulated default line)",
        extra_sections=sections,
        extra_figures=extra_figures,
        headline_extra=headline,
        trailing_sections=[ReportSection("Notes: identifiability", _identifiability_notes(sensor))],
    )
    return {"headline": main.result.headline(), "paths": paths, "outcomes": outcomes}


def _comparison_rows(outcomes: dict[str, ValidationOutcome]) -> list[list[str]]:
    """The table of the three parameter sets: r and RMSE per band, lag, defects, per rail."""
    rows = [
        [
            "parameter set",
            "rail",
            "r D1",
            "RMSE D1 [mm]",
            "r D2",
            "RMSE D2 [mm]",
            "r D1+D2",
            "RMSE D1+D2 [mm]",
            "lag [m]",
            "defects matched / missed / invented",
        ]
    ]
    for label, outcome in outcomes.items():
        matching = outcome.result.defects
        for rail, comparison in outcome.result.rails.items():
            agreement = comparison.agreement
            rows.append(
                [
                    label,
                    rail,
                    f"{agreement['D1'].pearson_r:.3f}",
                    f"{agreement['D1'].rmse_mm:.3f}",
                    f"{agreement['D2'].pearson_r:.3f}",
                    f"{agreement['D2'].rmse_mm:.3f}",
                    f"{agreement['D1+D2'].pearson_r:.3f}",
                    f"{agreement['D1+D2'].rmse_mm:.3f}",
                    f"{agreement['raw'].lag_m:+.2f}",
                    f"{len(matching.for_rail(rail).pairs)} / {len(matching.for_rail(rail).missed)} / "
                    f"{len(matching.for_rail(rail).invented)}",
                ]
            )
    return rows


def _calibration_rows(sensor: RunCalibration) -> list[list[str]]:
    """The calibrated sensor-model values with their standard errors and verdicts."""
    rows = [["rail", "variant", "parameter", "value", "standard error", "verdict"]]
    for rail, rail_result in sensor.result.rails.items():
        report = sensor.identifiability.get(rail)
        for name in rail_result.free:
            se = report.standard_errors.get(name, float("nan")) if report else float("nan")
            level = report.levels.get(name, "") if report else ""
            rows.append([rail, "sensor", name, f"{rail_result.values[name]:.5g}", f"{se:.3g}", level])
    return rows


def _calibrated_values(sensor: RunCalibration) -> dict[str, dict[str, float]]:
    """Per rail the calibrated value of every free parameter."""
    return {rail: {name: float(r.values[name]) for name in r.free} for rail, r in sensor.result.rails.items()}


def _identifiability_notes(sensor: RunCalibration) -> str:
    """The identifiability verdicts in words, one paragraph per rail and parameter (the table holds the figures)."""
    notes = []
    for rail, report in sensor.identifiability.items():
        notes += [f"{rail} rail: {report.verdicts[name]}" for name in report.names if name in report.verdicts]
    return "\n\n".join(notes) or "No identifiability analysis was run."


def _calibration_text(sensor: RunCalibration, stretch: tuple[float, float], window: tuple[float, float]) -> str:
    """Where and how the sensor model was calibrated and its hold-out errors
    (the identifiability is a table of its own)."""
    holdout = []
    for rail, extra in sensor.parameters.provenance.get("rails", {}).items():
        if "holdout" in extra:
            h = extra["holdout"]
            holdout.append(
                f"{rail} rail: misfit {h['calibration_rms_mm']:.3f} mm RMS on the calibrated part, "
                f"{h['holdout_rms_mm']:.3f} mm on the held-out last {100 * h['fraction']:.0f} %"
            )
    return (
        f"Calibrated on {stretch[0]:.1f}-{stretch[1]:.1f} m "
        f"({stretch[1] - stretch[0]:.1f} m, the paper's stretch length) by "
        f"{sensor.result.method} (seed {sensor.result.seed}). Validated on {window[0]:.0f}-{window[1]:.0f} m, "
        "which does not overlap the stretch.\n" + "\n".join(holdout) + "\n"
        "The agreement of means (the paper's t-test) says little about the agreement of profiles: read r, RMSE and the "
        "maximum error per band, the lag and the defect location beside it."
    )


def _demo_figures(run: Run, sensor: RunCalibration, processing: ProcessingResult) -> dict:
    """The demo's own figures: the baseline correction (paper Fig. 5) and the identifiability of each rail."""

    first_channel = run.metadata.accelerometers.channels[0]
    figures = {"baseline_correction": _baseline_figure(run, first_channel.name, processing)}
    for rail, report in sensor.identifiability.items():
        cost_profiles = {name: (profile.values, profile.cost_profile) for name, profile in report.profiles.items()}
        figures[f"identifiability_{rail}"] = plotting.plot_identifiability(
            cost_profiles,
            report.correlation,
            list(report.names),
            best=report.values,
            fig=plotting.new_figure(figsize=(12, 4.5)),
        )
    return figures


def _baseline_figure(run: Run, channel: str, processing: ProcessingResult):
    """Paper Fig. 5: the baseline correction of one channel over its first moving segment."""

    positions = processing.positions
    segments, _ = moving_segments(run.accel.time_s, positions.milepost_m, positions.speed_m_per_s)
    segment = max(segments, key=lambda s: s.stop - s.start) if segments else None
    selection = slice(segment.start, segment.stop) if segment is not None else slice(None)
    time_s = run.accel.time_s[selection]
    result = integrate_acceleration(time_s - time_s[0], run.accel.channels[channel][selection], 6)
    return plotting.plot_integration(
        result, title=f"baseline correction, {channel} (paper Fig. 5)", fig=plotting.new_figure(figsize=(10, 6))
    )


def _check_settings(run, stretch, window) -> None:
    """The stretch resolves the band and lies in the survey; the window lies in it and apart from the stretch."""

    check_stretch_resolves_band(stretch, (3.0, 70.0))
    survey = survey_extent_m(run)
    trolley = Path(run.path or "run") / "trolley.csv"
    check_range_in_survey(stretch, survey, path=trolley, option="--stretch", what="stretch")
    check_range_in_survey(window, survey, path=trolley, option="--window", what="window")
    if window[0] < stretch[1] and stretch[0] < window[1]:
        raise ConfigError(
            f"--window {window[0]:g}:{window[1]:g} overlaps the calibration stretch {stretch[0]:g}:{stretch[1]:g}: "
            "a validation window must lie apart from the stretch"
        )
