"""Splits of a problem's stretch into calibration and test parts:
a hold-out (:func:`holdout_split`) and K folds (:func:`kfold`).

Each part is the same problem on the same FFT window with another set of
misfit samples (:meth:`trackcal.calib.problem.CalibrationProblem.with_mask`),
so in the spatial form. The errors on them are computed by
:mod:`trackcal.calib.generalisation`. A pooled or joint problem keeps no data
to re-cut: split the passes' own problems.
"""

from __future__ import annotations

import numpy as np

from trackcal.calib.problem import CalibrationProblem

__all__ = ["stretch_mask", "holdout_split", "kfold"]


def stretch_mask(problem: CalibrationProblem) -> np.ndarray:
    """The samples of the problem's FFT window that lie on its stretch.

    Parameters
    ----------
    problem : CalibrationProblem
        A problem with a window and a stretch (any form).

    Returns
    -------
    numpy.ndarray of bool
        (window_size,) True where the window's milepost [m] is in ``[start, end)`` of the stretch.
    """
    milepost = problem.window_milepost_m()
    return (milepost >= problem.stretch_m[0] - 1e-9) & (milepost < problem.stretch_m[1] - 1e-9)


def holdout_split(
    problem: CalibrationProblem, fraction: float = 0.2, where: str = "end"
) -> tuple[CalibrationProblem, CalibrationProblem]:
    """(calibration, hold-out) problems: the stretch split into two contiguous parts.

    Parameters
    ----------
    problem : CalibrationProblem
        The problem to split (it must keep its data: not a pooled problem).
    fraction : float
        Share of the stretch's samples held out (0 < fraction < 1) [dimensionless].
    where : {'end', 'start'}
        ``end`` or ``start`` of the stretch.

    Returns
    -------
    (CalibrationProblem, CalibrationProblem)
        The calibration part and the held-out part of the stretch, on the same window.
    """
    if not 0 < fraction < 1:
        raise ValueError(f"hold-out fraction must be in (0, 1), got {fraction}")
    if where not in ("end", "start"):
        raise ValueError(f"where must be 'end' or 'start', got {where!r}")
    stretch = np.flatnonzero(stretch_mask(problem))
    count = max(1, int(round(fraction * stretch.size)))
    held = stretch[-count:] if where == "end" else stretch[:count]
    holdout = np.zeros(problem.window_size, dtype=bool)
    holdout[held] = True
    return problem.with_mask(stretch_mask(problem) & ~holdout), problem.with_mask(holdout)


def kfold(problem: CalibrationProblem, folds: int = 5) -> list[tuple[CalibrationProblem, CalibrationProblem]]:
    """K contiguous folds of the stretch: ``[(calibration, test), ...]``.

    Parameters
    ----------
    problem : CalibrationProblem
        The problem to split (it must keep its data: not a pooled problem).
    folds : int
        Number of folds K (>= 2).

    Returns
    -------
    list of tuple
        Per fold, the problem on the other K-1 folds and the problem on this one, on the same window.
    """
    if folds < 2:
        raise ValueError(f"folds must be >= 2, got {folds}")
    stretch = np.flatnonzero(stretch_mask(problem))
    pairs = []
    for part in np.array_split(stretch, folds):
        test = np.zeros(problem.window_size, dtype=bool)
        test[part] = True
        pairs.append((problem.with_mask(stretch_mask(problem) & ~test), problem.with_mask(test)))
    return pairs
