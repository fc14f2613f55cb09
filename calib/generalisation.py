"""Calibration error beside hold-out and validation errors.

Eleven parameters fitted on 156.5 m can fit the stretch and fail elsewhere.
These helpers put numbers on it, with the same misfit as the calibration
(band-limited RMS [mm], :meth:`trackcal.calib.error_measure.ErrorMeasure.values_misfit_rms_mm`):

* :func:`holdout_errors`: calibrate on part of the stretch, measure on the rest;
* :func:`kfold_errors`: the same over K contiguous folds;
* :func:`validation_errors`: the calibrated values on other stretches of the
  same data (non-overlapping windows, other speeds).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from trackcal.calib.error_measure import ErrorMeasure
from trackcal.calib.optimise import calibrate_rail
from trackcal.calib.problem import CalibrationProblem
from trackcal.calib.splits import holdout_split, kfold

__all__ = ["HoldoutErrors", "holdout_errors", "kfold_errors", "validation_errors"]


@dataclass
class HoldoutErrors:
    """Calibration and hold-out RMS misfit [mm] of one split (or the means over folds).

    Attributes
    ----------
    calibration_rms_mm : float
        Misfit on the calibration part [mm RMS] (RMS over the folds for k-fold).
    holdout_rms_mm : float
        Misfit of the calibrated values on the held-out part [mm RMS] (RMS over the folds).
    folds : list of tuple of float
        Per split or fold, (calibration, hold-out) misfit [mm RMS].
    values : list of dict of str to float
        Per split or fold, the calibrated physical values.
    """

    calibration_rms_mm: float
    holdout_rms_mm: float
    folds: list[tuple[float, float]]
    values: list[dict[str, float]]

    @property
    def ratio(self) -> float:
        """Hold-out over calibration error: well above 1 means over-fitting."""
        return self.holdout_rms_mm / self.calibration_rms_mm


def holdout_errors(
    problem: CalibrationProblem,
    *,
    fraction: float = 0.2,
    where: str = "end",
    method: str = "casadi",
    seed: int = 0,
    **options: Any,
) -> HoldoutErrors:
    """Calibrate on the stretch without its last (first) ``fraction``, measure on that part.

    Parameters
    ----------
    problem : CalibrationProblem
        The rail's problem (with data to re-cut).
    fraction : float
        Share of the stretch held out, in (0, 1).
    where : {'end', 'start'}
        Which end of the stretch is held out.
    method : str
        Search method of :func:`trackcal.calib.optimise.calibrate_rail`.
    seed : int
        Seed of the search.
    **options
        Further :class:`trackcal.calib.optimise.SearchOptions` fields (``trials``, ``local_starts``, ...).

    Returns
    -------
    HoldoutErrors
        Calibration and hold-out misfit [mm RMS] of the one split, and its calibrated values.
    """
    calibration, holdout = holdout_split(problem, fraction, where)
    result = calibrate_rail(calibration, method=method, seed=seed, **options)
    test = ErrorMeasure(holdout).values_misfit_rms_mm(result.values)
    return HoldoutErrors(result.misfit_rms_mm, test, [(result.misfit_rms_mm, test)], [result.values])


def kfold_errors(
    problem: CalibrationProblem, *, folds: int = 5, method: str = "casadi", seed: int = 0, **options: Any
) -> HoldoutErrors:
    """K-fold: calibrate on K-1 contiguous folds, measure on the one left out; RMS over folds.

    Parameters
    ----------
    problem : CalibrationProblem
        The rail's problem (with data to re-cut).
    folds : int
        Number of contiguous folds K (>= 2).
    method : str
        Search method of :func:`trackcal.calib.optimise.calibrate_rail`.
    seed : int
        Seed of each search.
    **options
        Further :class:`trackcal.calib.optimise.SearchOptions` fields.

    Returns
    -------
    HoldoutErrors
        RMS over the folds of the calibration and test misfits [mm], each fold's pair and values.
    """
    pairs, values = [], []
    for calibration, test in kfold(problem, folds):
        result = calibrate_rail(calibration, method=method, seed=seed, **options)
        pairs.append((result.misfit_rms_mm, ErrorMeasure(test).values_misfit_rms_mm(result.values)))
        values.append(result.values)
    array = np.array(pairs)
    rms = np.sqrt(np.mean(array**2, axis=0))
    return HoldoutErrors(float(rms[0]), float(rms[1]), pairs, values)


def validation_errors(
    problem: CalibrationProblem, values: Mapping[str, float], stretches: Sequence[tuple[float, float]]
) -> dict[tuple[float, float], float]:
    """RMS misfit [mm] of ``values`` on other stretches of the problem's data (same settings).

    Parameters
    ----------
    problem : CalibrationProblem
        The problem whose data and settings are re-cut.
    values : mapping of str to float
        Physical parameter values (names not given: the problem's start values).
    stretches : sequence of tuple of float
        ``(start, end)`` mileposts of each validation stretch [m].

    Returns
    -------
    dict of tuple to float
        Stretch -> band-limited misfit [mm RMS].
    """
    return {
        tuple(stretch): ErrorMeasure(problem.with_stretch(stretch)).values_misfit_rms_mm(values)
        for stretch in stretches
    }
