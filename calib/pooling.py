"""Several passes' problems as one: pooled over the stretch
(:func:`pooled`), or joint with the passes' consistency (:func:`joint`).

A pooled problem shares the chain's parameters between passes of one rail
and gives each pass its own position offset (``position_offset_m``,
``position_offset_m_pass2``, ...): passes at other speeds see the sensor's
corners (in Hz) at other wavelengths and the track's features at the same
ones, which one pass cannot tell apart. A joint problem adds the passes'
consistency on blocks of common track (:mod:`trackcal.calib.consistency`),
whose residuals the error measure appends
(:class:`trackcal.calib.error_measure.ErrorMeasure`). Both are
:class:`~trackcal.calib.problem.CalibrationProblem` in the spatial form
without data to re-cut.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Sequence

import numpy as np

from trackcal.calib.consistency import LineConsistency
from trackcal.calib.parameterisation import Parameterisation
from trackcal.calib.problem import OFFSET_NAME, CalibrationProblem
from trackcal.model.names import unknown_name_message

__all__ = ["pooled", "joint"]


def pooled(
    problems: Sequence[CalibrationProblem],
    *,
    pass_of_problem: Sequence[int] | None = None,
    weighting: str = "pass",
) -> CalibrationProblem:
    """One problem over several passes of one rail over the stretch: shared chain, an offset per pass.

    Passes at other speeds see the sensor's corners (in Hz) at other
    wavelengths and the track's features at the same ones, which one
    pass cannot tell apart. The cost is the mean over the passes of
    each pass's mean square misfit (each pass counts the same, whatever
    its window); the chain's parameters are shared and each pass has
    its own position offset (its GPS bias and the delay at its speed):
    ``position_offset_m`` for the first, ``position_offset_m_pass2``,
    ... for the others.

    Parameters
    ----------
    problems : sequence of CalibrationProblem
        The passes' problems, built alike (variant, rail, band, free
        parameters, smoothing); the first one's parameterisation and
        vehicle are kept.
    pass_of_problem : sequence of int, optional
        The pass of each problem (0, 1, ...; default one pass each):
        problems of one pass (windows along its survey) share its offset.
    weighting : {'pass', 'sample'}
        ``pass``: each problem's mean square counts the same; ``sample``:
        each misfit sample counts the same (windows of unequal length).

    Returns
    -------
    CalibrationProblem
        In the spatial form, without data to re-cut (validation windows
        and hold-out splits stay on the passes' own problems); its cost [mm^2] is the pooled mean square.
    """
    if not problems:
        raise ValueError("pooled: give at least one problem")
    first = problems[0]
    for number, problem in enumerate(problems[1:], start=2):
        for name in ("rail", "band_m", "smoothing_width_rad_per_m"):
            if getattr(problem, name) != getattr(first, name):
                raise ValueError(
                    f"pooled: pass {number} differs from the first in {name} "
                    f"({getattr(problem, name)} against {getattr(first, name)})"
                )
        if problem.variant.name != first.variant.name or problem.free != first.free:
            raise ValueError(f"pooled: pass {number} has another variant or other free parameters than the first")
        if problem.bin_pass is not None:
            raise ValueError("pooled: the passes must be single problems")
    pass_of_problem = list(range(len(problems))) if pass_of_problem is None else [int(v) for v in pass_of_problem]
    if len(pass_of_problem) != len(problems) or sorted(set(pass_of_problem)) != list(range(max(pass_of_problem) + 1)):
        raise ValueError("pooled: pass_of_problem must give each problem a pass 0, 1, ... with none left out")
    if weighting not in ("pass", "sample"):
        raise ValueError(unknown_name_message(weighting, ("pass", "sample"), "weighting"))
    pass_count = max(pass_of_problem) + 1
    names = (OFFSET_NAME,) + tuple(f"{OFFSET_NAME}_pass{number}" for number in range(2, pass_count + 1))
    total_samples = sum(p.misfit_sample_count for p in problems)
    sizes = [p.wavenumber_rad_per_m.size for p in problems]
    offset = first.parameterisation.specs[OFFSET_NAME]
    specs = list(first.parameterisation.specs.values()) + [replace(offset, name=name) for name in names[1:]]
    free = first.free + (names[1:] if OFFSET_NAME in first.free else ())
    parameterisation = Parameterisation(specs, free, first.parameterisation.ordered, first.parameterisation.priors)
    return CalibrationProblem(
        rail=first.rail,
        variant=first.variant,
        parameterisation=parameterisation,
        vehicle=first.vehicle,
        spacing_m=first.spacing_m,
        window_m=first.window_m,
        stretch_m=first.stretch_m,
        band_m=first.band_m,
        wavenumber_rad_per_m=np.concatenate([p.wavenumber_rad_per_m for p in problems]),
        bin_weight=np.concatenate([p.bin_weight for p in problems]),
        displacement_spectrum=np.concatenate([p.displacement_spectrum for p in problems]),
        trolley_spectrum=np.concatenate([p.trolley_spectrum for p in problems]),
        speed_m_per_s=np.concatenate([np.full(p.wavenumber_rad_per_m.size, p.speed_m_per_s) for p in problems]),
        window_size=first.window_size,
        mask=first.mask,
        form="spatial",
        # block-diagonal (each pass's own R factor): already at most 2 rows per bin, and sparse
        synthesis=_pooled_synthesis(problems, total_samples, weighting),
        smoothing_width_rad_per_m=first.smoothing_width_rad_per_m,
        prior_noise_mm=first.prior_noise_mm,
        detrend=first.detrend,
        taper=first.taper,
        window_margin_m=first.window_margin_m,
        options={**first.options, "passes": pass_count},
        data=None,
        bin_pass=np.repeat(np.asarray(pass_of_problem), sizes),
        pass_offset_names=names,
        pooled_residual_count=sum(p.effective_residual_count for p in problems),
        pooled_sample_count=total_samples,
    )


def joint(
    survey_problems: Sequence[CalibrationProblem],
    pass_of_problem: Sequence[int],
    consistency: LineConsistency,
) -> CalibrationProblem:
    """The survey windows of one or more passes, pooled, and the passes' consistency over the line.

    The chain's parameters are shared; each pass has its position offset
    (fixed by its survey windows; the consistency term registers the
    passes by itself, block by block, see :mod:`trackcal.calib.consistency`).
    Every survey sample counts the same (``weighting="sample"``); the
    consistency term's blocks count per pass and metre like survey
    samples, times its weight.

    Parameters
    ----------
    survey_problems : sequence of CalibrationProblem
        Windows along the survey, per pass (built alike, as for :func:`pooled`).
    pass_of_problem : sequence of int
        The pass of each survey problem (0, 1, ...).
    consistency : LineConsistency
        The :class:`trackcal.calib.consistency.LineConsistency` of the passes (its
        survey sample count should be these problems' total).

    Returns
    -------
    CalibrationProblem
        In the spatial form, without data to re-cut; its residuals [mm] are the survey's then the consistency's.
    """
    pooled_problem = pooled(survey_problems, pass_of_problem=pass_of_problem, weighting="sample")
    start = pooled_problem.parameterisation.initial_values()
    consistency = consistency.with_reference(
        start, pooled_problem.variant, pooled_problem.vehicle, pooled_problem.smoothing_width_rad_per_m
    )
    return replace(
        pooled_problem,
        consistency=consistency,
        pooled_residual_count=float(pooled_problem.effective_residual_count + consistency.residual_count),
        options={
            **pooled_problem.options,
            "consistency_blocks": len(consistency.blocks),
            "consistency_m": consistency.length_m,
        },
    )


def _pooled_synthesis(
    problems: Sequence[CalibrationProblem], total_samples: int, weighting: str = "pass"
) -> np.ndarray:
    """Block-diagonal residual matrix of pooled passes, scaled so that each pass's mean square counts the same.

    Columns: the real parts of every pass's bins, then the imaginary parts
    (the pooled error vector's order). A Parseval-form pass enters with the
    diagonal that gives its residuals in the spatial form's scaling
    (``1000 / sqrt(M) * R E`` with ``M`` its window).

    Parameters
    ----------
    problems : sequence of CalibrationProblem
        The pooled problems, in order.
    total_samples : int
        Misfit samples of all of them.
    weighting : {'pass', 'sample'}
        As in :func:`pooled`.

    Returns
    -------
    numpy.ndarray
        (rows, 2 bins) block-diagonal matrix [dimensionless]; the residual is ``1000 / sqrt(total_samples)`` times it
        times the error vector [m * samples].
    """
    sizes = [p.wavenumber_rad_per_m.size for p in problems]
    starts = np.cumsum([0] + sizes)
    bins = int(starts[-1])
    blocks = []
    for problem in problems:
        scale = (
            1.0 if weighting == "sample" else math.sqrt(total_samples / (len(problems) * problem.misfit_sample_count))
        )
        if problem.form == "parseval":
            block = np.diag(np.concatenate([np.sqrt(problem.bin_weight)] * 2) / math.sqrt(problem.window_size))
        else:
            block = problem.synthesis
        blocks.append(scale * block)
    synthesis = np.zeros((sum(block.shape[0] for block in blocks), 2 * bins))
    row = 0
    for block, size, start in zip(blocks, sizes, starts[:-1]):
        height = block.shape[0]
        synthesis[row : row + height, start : start + size] = block[:, :size]
        synthesis[row : row + height, bins + start : bins + start + size] = block[:, size:]
        row += height
    return synthesis
