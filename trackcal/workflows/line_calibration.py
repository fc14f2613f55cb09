"""The chain calibrated on every pass given, over its whole length: the survey where it lies, and the line.

What ``trackcal calibrate SURVEYED_RUN RUN [RUN ...]`` does by default
(``chain_passes="line"``):

- **The survey, all of it.** Every surveyed sample of every pass's rail
  (the surveyed run's own survey; the others borrow it, as they pass over
  the same track) enters the misfit: the survey's extent, where the pass
  has X1, is cut into windows of at most ``survey_window_m`` (each with its
  own mean speed, ``context_m`` of X1 on either side), every sample once.
  The stretch is the part the user vouches for; it lies inside.
- **The line.** Every pass's X1 over its whole length, compared with the
  other passes' on blocks of common track
  (:mod:`trackcal.calib.consistency`): what calibrates the sensor's
  frequency response at kilometres of track, where the survey covers
  156.5 m.
- One chain for all passes, an offset per pass
  (:func:`trackcal.calib.pooling.joint`).

The paper's single-stretch fit stays available (``chain_passes="first"``),
as does the pooled fit on the stretch alone (``"all"``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from trackcal.calib.consistency import LineConsistency, PassDisplacement, consistency_blocks
from trackcal.calib.pooling import joint, pooled
from trackcal.calib.problem import CalibrationProblem
from trackcal.calib.windows import DEFECT_MARGIN_M, stack_gridded, survey_defects
from trackcal.errors import ConfigError, InputError
from trackcal.io.run import Run
from trackcal.model.rails import RAILS
from trackcal.workflows.calibration_options import CalibrationOptions
from trackcal.workflows.checks import with_borrowed_survey
from trackcal.workflows.rail_data import problem_start, rail_displacements, survey_of

__all__ = ["LinePasses", "survey_windows", "line_problems"]


@dataclass
class LinePasses:
    """What a line calibration used, per rail: the joint problems and the record for the parameter file.

    Attributes
    ----------
    problems
        Per rail the joint :class:`trackcal.calib.problem.CalibrationProblem`.
    record
        Per rail: the surveyed metres used per pass, the blocks of common
        track, their metres and passes, the consistency weight.
    notes
        Windows or passes left out, and why.
    """

    problems: dict[str, CalibrationProblem]
    record: dict[str, dict[str, Any]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    #: Per rail the survey windows, each with the name of its pass's offset.
    survey_problems: dict[str, list[tuple[CalibrationProblem, str]]] = field(default_factory=dict)


#: A piece of survey between two left-out defects shorter than this is not used [m] (it holds no D2 wave).
MIN_SURVEY_PIECE_M = 50.0


def survey_windows(
    survey_m: tuple[float, float],
    data_m: tuple[float, float],
    window_m: float,
    stretch_m: tuple[float, float] | None = None,
    excluded_m: Sequence[tuple[float, float]] = (),
    left_out_m: Sequence[tuple[float, float]] = (),
) -> list[tuple[float, float]]:
    """The survey's extent where the pass has data, less ``left_out_m``,
    cut into equal windows of at most ``window_m`` [m].

    Parameters
    ----------
    survey_m : tuple of float
        The survey's extent [m].
    data_m : tuple of float
        Where the pass has X1 [m].
    window_m : float
        Longest window [m].
    stretch_m : tuple of float, optional
        The stretch [m]: where validation windows leave the survey in two, the part around it is kept.
    excluded_m : sequence of tuple of float
        Ranges the survey must not be used on (validation windows: never fit on the window you then score); the
        extent is then the surveyed part around ``stretch_m`` that reaches none of them.
    left_out_m : sequence of tuple of float
        Ranges left out of the misfit inside the extent (the survey's clear defects,
        :func:`trackcal.calib.windows.survey_defects`); the pieces between them, where at least
        :data:`MIN_SURVEY_PIECE_M` long, are used.

    Returns
    -------
    list of tuple of float
        ``(start, end)`` [m] of each window, in order.
    """
    start, end = max(survey_m[0], data_m[0]), min(survey_m[1], data_m[1])
    centre = 0.5 * (stretch_m[0] + stretch_m[1]) if stretch_m is not None else 0.5 * (start + end)
    for low, high in excluded_m:
        if high <= centre:
            start = max(start, high)
        elif low >= centre:
            end = min(end, low)
    pieces, piece_start = [], start
    for low, high in sorted(left_out_m):
        if high <= piece_start or low >= end:
            continue
        pieces.append((piece_start, max(piece_start, low)))
        piece_start = max(piece_start, high)
    pieces.append((piece_start, end))
    windows = []
    for low, high in pieces:
        if high - low <= 0 or (left_out_m and high - low < MIN_SURVEY_PIECE_M):
            continue
        count = max(1, int(np.ceil((high - low) / window_m - 1e-9)))
        edges = np.linspace(low, high, count + 1)
        windows += [(float(a), float(b)) for a, b in zip(edges[:-1], edges[1:])]
    return windows


def _survey_defects(run: Run, options: CalibrationOptions) -> list[tuple[float, float]]:
    """The clear defects of the surveyed run's survey, on either rail
    (:func:`trackcal.calib.windows.survey_defects`)."""
    surveys = [survey_of(run, rail) for rail in RAILS]
    milepost = surveys[0][0]
    order = np.argsort(milepost)
    return survey_defects(
        milepost[order],
        [z[order] for _, z in surveys],
        options.grid_spacing_m,
        tuple(options.band_m),
        threshold_sd=options.defect_threshold_sd,
    )


def _finite_extent(milepost: np.ndarray, values: np.ndarray) -> tuple[float, float] | None:
    finite = np.flatnonzero(np.isfinite(values))
    if finite.size == 0:
        return None
    return float(milepost[finite[0]]), float(milepost[finite[-1]])


def _window_problems(
    windows,
    gridded,
    survey_m,
    survey_z,
    direction: int,
    rail: str,
    vehicle,
    problem_options: dict[str, Any],
    notes: list[str],
    *,
    run_name: str,
) -> list[tuple[tuple[float, float], CalibrationProblem]]:
    """One pass's problem on each of its survey windows; a window that cannot be built is left out, with a note why."""
    made = []
    for window in windows:
        try:
            problem = CalibrationProblem.from_gridded(
                gridded,
                survey_m,
                survey_z,
                stretch_m=window,
                direction=direction,
                rail=rail,
                vehicle=vehicle,
                **problem_start(problem_options, rail),
            )
        except ValueError as error:
            notes.append(f"{rail} rail, {run_name}: survey window {window[0]:.1f}-{window[1]:.1f} m left out ({error})")
            continue
        made.append((window, problem))
    return made


def _joint_problem(
    survey_problems: list[CalibrationProblem],
    pass_of_problem: list[int],
    blocks,
    weight: float,
    rail: str,
    notes: list[str],
) -> CalibrationProblem:
    """The survey windows of every pass and the passes' consistency on the blocks of common track, as one problem.

    Without a block, the survey windows pooled (and a note saying so).
    """
    survey_samples = sum(p.misfit_sample_count for p in survey_problems)
    if blocks:
        consistency = LineConsistency.from_blocks(blocks, survey_samples=survey_samples, weight=weight)
        start = survey_problems[0].parameterisation.initial_values()
        consistency = consistency.reregistered(
            start,
            survey_problems[0].variant,
            survey_problems[0].vehicle,
            survey_problems[0].smoothing_width_rad_per_m,
        )
        return joint(survey_problems, pass_of_problem, consistency)
    notes.append(
        f"{rail} rail: no block of common track at a near-constant speed: the survey alone calibrates the chain"
    )
    return pooled(survey_problems, pass_of_problem=pass_of_problem, weighting="sample")


def _line_record(
    run_names: list[str],
    used: dict[str, list[list[float]]],
    stretch_m: tuple[float, float],
    blocks,
    defects: Sequence[tuple[float, float]],
    options: CalibrationOptions,
) -> dict[str, Any]:
    """What the parameter file records of a rail's line calibration:
    the runs, the survey used and left out, the blocks."""
    return {
        "mode": "line",
        "runs": run_names,
        "survey_used_m": used,
        "surveyed_metres_used": {name: round(sum(w[1] - w[0] for w in windows), 2) for name, windows in used.items()},
        "survey_left_out_m": [[round(a, 3), round(b, 3)] for a, b in defects],
        "survey_left_out_because": (
            f"clear defects of the survey: band-passed {options.band_m[0]:g}-{options.band_m[1]:g} m "
            f"beyond {options.defect_threshold_sd:g} robust sd on either rail, +-{DEFECT_MARGIN_M:g} m"
        ),
        "stretch_m": [float(stretch_m[0]), float(stretch_m[1])],
        "consistency": {
            "weight": float(options.consistency_weight),
            "blocks": len(blocks),
            "common_track_m": round(float(sum(b.length_m for b in blocks)), 1),
            "passes_per_block": [len(b.passes) for b in blocks],
            "block_length_m": float(options.block_length_m),
        },
    }


def line_problems(
    runs: Sequence[Run],
    stretch_m: tuple[float, float],
    options: CalibrationOptions,
    *,
    problem_options: dict[str, Any],
    say: Callable[[str], None] = print,
) -> LinePasses:
    """Per rail the joint problem of every run given (see the module docstring).

    Parameters
    ----------
    runs
        The runs; the first has trolley.csv, the others borrow it.
    stretch_m
        The stretch [m of milepost]: it must be surveyed (checked before).
    options
        :class:`CalibrationOptions` (``survey_window_m``, ``context_m``,
        ``consistency_weight``, ``block_length_m``, the band, the delay prior).
    problem_options
        The keywords of the problems (variant, free, priors, ...), as for
        :func:`trackcal.workflows.calibrate.build_problems`.
    say
        Where report lines go.
    """
    first = runs[0]
    delay = options.delay_s if options.delay_s is not None else options.delay_prior_s
    rails = tuple(options.rails)
    passes: list[tuple[Run, dict[str, Any], int]] = []
    notes: list[str] = []
    for number, run in enumerate(runs):
        run = run if number == 0 else with_borrowed_survey(run, first)
        try:
            gridded, direction, _ = rail_displacements(
                run,
                rails,
                delay_s=delay,
                antenna_from_axle1_m=options.antenna_from_axle1_m,
                grid_spacing_m=options.grid_spacing_m,
            )
        except (ConfigError, InputError) as error:
            raise ConfigError(f"{run.metadata.name}: cannot join the chain calibration: {error}") from None
        passes.append((run, gridded, direction))
    result = LinePasses(problems={})
    defects = _survey_defects(first, options)
    if defects:
        notes.append(
            "survey left out of the misfit around its clear defects (band-passed beyond "
            f"{options.defect_threshold_sd:g} robust sd on either rail, +-{DEFECT_MARGIN_M:g} m): "
            + ", ".join(f"{a:.1f}-{b:.1f} m" for a, b in defects)
        )
    for rail in rails:
        survey_problems, pass_of_problem, used = [], [], {}
        line: list[PassDisplacement] = []
        for number, (run, gridded, direction) in enumerate(passes):
            milepost, x1, speed, segment = stack_gridded(gridded[rail])
            line.append(PassDisplacement(run.metadata.name, milepost, x1, speed, segment, direction))
            survey_m, survey_z = survey_of(run, rail)
            surveyed = _finite_extent(survey_m, survey_z)
            data = _finite_extent(milepost, x1)
            if surveyed is None or data is None:
                continue
            windows = survey_windows(
                surveyed, data, options.survey_window_m, stretch_m, options.validation_windows_m, defects
            )
            made = _window_problems(
                windows,
                gridded[rail],
                survey_m,
                survey_z,
                direction,
                rail,
                first.metadata.vehicle,
                problem_options,
                notes,
                run_name=run.metadata.name,
            )
            if not made:
                continue
            pass_number = max(pass_of_problem) + 1 if pass_of_problem else 0
            for window, problem in made:
                survey_problems.append(problem)
                pass_of_problem.append(pass_number)
            used[run.metadata.name] = [[round(w[0], 3), round(w[1], 3)] for w, _ in made]
        if not survey_problems:
            raise ConfigError(
                f"{rail} rail: no survey window could be built on any pass (see the notes: {'; '.join(notes)})"
            )
        blocks = consistency_blocks(line, band_m=tuple(options.band_m), block_length_m=options.block_length_m)
        problem = _joint_problem(survey_problems, pass_of_problem, blocks, options.consistency_weight, rail, notes)
        result.problems[rail] = problem
        offset_names = problem.pass_offset_names
        result.survey_problems[rail] = [(p, offset_names[n]) for p, n in zip(survey_problems, pass_of_problem)]
        result.record[rail] = _line_record(
            [run.metadata.name for run, _, _ in passes], used, stretch_m, blocks, defects, options
        )
        metres = result.record[rail]["surveyed_metres_used"]
        say(problem.describe())
        say(
            f"  {rail} rail: survey used "
            + "; ".join(f"{name} {m:.1f} m" for name, m in metres.items())
            + f"; {len(blocks)} blocks of common track ({sum(b.length_m for b in blocks):.0f} m)"
        )
    result.notes = notes
    for note in notes:
        say("  " + note)
    return result
