"""The plain baseline: scipy's differential evolution, then Nelder-Mead.

Both work on the unit encoding of the free parameters (bounds and breakpoint
order hold everywhere) with the numpy objective (the same forward model as
CasADi's, :meth:`trackcal.calib.error_measure.ErrorMeasure.cost`), without
derivatives. It exists to measure what the hybrid buys; it returns the same
:class:`trackcal.calib.result.RailResult`.
"""

from __future__ import annotations

import time
from typing import Any, Callable

import numpy as np

from trackcal.calib.error_measure import ErrorMeasure
from trackcal.calib.problem import CalibrationProblem
from trackcal.calib.result import RailResult

__all__ = ["scipy_baseline", "projected_gradient_norm"]

#: Differential evolution population per free parameter (scipy's default 15).
POPULATION_PER_PARAMETER = 15


def scipy_baseline(
    problem: CalibrationProblem,
    *,
    budget: int = 2000,
    seed: int = 0,
    nelder_mead_budget: int | None = None,
    progress: Callable[[int], Any] | None = None,
) -> RailResult:
    """Differential evolution with about ``budget`` evaluations, then Nelder-Mead.

    Parameters
    ----------
    problem
        The rail's calibration problem (its numpy objective
        :meth:`~trackcal.calib.error_measure.ErrorMeasure.cost` is minimised).
    budget
        Objective evaluations of the differential-evolution stage (rounded
        to whole generations).
    seed
        Seed of differential evolution.
    nelder_mead_budget
        Evaluations of the Nelder-Mead stage (default ``budget``).
    progress
        Called with 1 per evaluation.

    Returns
    -------
    RailResult
        The better of the two stages' optima, with its misfit [mm RMS], a central-difference gradient norm and
        both stages' figures.
    """
    from scipy.optimize import differential_evolution, minimize

    p = problem.parameterisation
    measure = ErrorMeasure(problem)
    n = p.size
    count = 0
    history: list[tuple[float, float]] = []
    start = time.perf_counter()

    def cost_of_unit(unit: np.ndarray) -> float:
        nonlocal count
        values = p.unit_to_values(dict(zip(p.free, np.clip(unit, 0.0, 1.0))))
        value = measure.cost(problem.encode(values))
        count += 1
        history.append((float(count), value))
        if progress is not None:
            progress(1)
        return value

    population = POPULATION_PER_PARAMETER * n
    generations = max(1, budget // population - 1)
    unit0 = np.array([p.values_to_unit(p.initial_values())[name] for name in p.free])
    de = differential_evolution(
        cost_of_unit,
        bounds=[(0.0, 1.0)] * n,
        seed=seed,
        maxiter=generations,
        popsize=POPULATION_PER_PARAMETER,
        polish=False,
        tol=0.0,
        init="latinhypercube",
        x0=unit0,
    )
    de_evaluations = count
    de_time = time.perf_counter() - start
    nm = minimize(
        cost_of_unit,
        de.x,
        method="Nelder-Mead",
        bounds=[(0.0, 1.0)] * n,
        options={"maxfev": int(nelder_mead_budget or budget), "xatol": 1e-8, "fatol": 1e-12},
    )
    unit = nm.x if nm.fun <= de.fun else de.x
    values = p.unit_to_values(dict(zip(p.free, np.clip(unit, 0.0, 1.0))))
    u = problem.encode(values)
    cost = measure.cost(u)
    gradient = _central_gradient(measure, u)

    return RailResult(
        rail=problem.rail,
        variant=problem.variant.name,
        values={name: float(v) for name, v in values.items()},
        free=problem.free,
        cost=cost,
        misfit_rms_mm=measure.misfit_rms_mm(u),
        gradient_norm=projected_gradient_norm(problem, gradient, u),
        evaluations=count,
        wall_time_s=time.perf_counter() - start,
        history=np.array(history, dtype=float).reshape(-1, 2),
        method="scipy",
        seed=seed,
        vehicle=problem.vehicle.replace(k1_N_per_m=values["k1_N_per_m"], c2_N_s_per_m=values["c2_N_s_per_m"]),
        smoothing_width_rad_per_m=problem.smoothing_width_rad_per_m,
        u=u,
        status=f"differential evolution {de_evaluations} evaluations, Nelder-Mead: {nm.message}",
        stages={
            "global": {"evaluations": de_evaluations, "wall_time_s": de_time, "best_cost": float(de.fun)},
            "local": {"evaluations": count - de_evaluations, "best_cost": float(nm.fun)},
        },
    )


def _central_gradient(measure: ErrorMeasure, u: np.ndarray, step: float = 1e-6) -> np.ndarray:
    gradient = np.zeros_like(u)
    for i in range(u.size):
        e = np.zeros_like(u)
        e[i] = step
        gradient[i] = (measure.cost(u + e) - measure.cost(u - e)) / (2 * step)
    return gradient


def projected_gradient_norm(problem: CalibrationProblem, gradient: np.ndarray, u: np.ndarray) -> float:
    """Norm of the gradient without the components that push out of active box bounds.

    Parameters
    ----------
    problem : CalibrationProblem
        The problem (for the bounds of u).
    gradient : numpy.ndarray
        (vector_size,) gradient of the objective in u [mm^2 per unit of u].
    u : numpy.ndarray
        (vector_size,) the point.

    Returns
    -------
    float
        Euclidean norm of the gradient less the components at a bound (within 1e-6 of its span) that point out
        of the box [mm^2 per unit of u].
    """
    lower, upper = problem.vector_bounds()
    span = np.maximum(upper - lower, 1e-12)
    g = np.array(gradient, dtype=float)
    at_lower = (u - lower) <= 1e-6 * span
    at_upper = (upper - u) <= 1e-6 * span
    g[at_lower & (g > 0)] = 0.0
    g[at_upper & (g < 0)] = 0.0
    return float(np.linalg.norm(g))
