"""Identifiability at the optimum: standard errors, correlations, cost profiles, verdicts.

Gauss-Newton covariance
-----------------------
With misfit residuals ``r`` (their squares sum to the mean square misfit
``MS`` [mm^2]) and their Jacobian ``J`` with respect to the *physical* free
parameters, ``cov = s^2 (J^T J)^-1`` with ``s^2 = MS / (n_eff - p)``,
``n_eff`` the number of independent real residuals (2 per band bin, times the
share of the window in the misfit) and ``p`` the number of free parameters.
This is the usual least-squares covariance; for the spatial form it treats
the band-limited misfit as band-limited white noise (the Jacobian's columns
are band-limited too, so ``J^T P J = J^T J`` for the band projection ``P``).
Priors are left out: the verdicts are about what the *data* determine.

Profiles
--------
For each profiled parameter (default k1 and c2) the cost is evaluated with
that parameter fixed at ``factor x optimum`` for factors 1/4 ... 4, the
other free parameters re-optimised by IPOPT (the parameter is fixed through
its bounds, so one solver serves all points), and also as a plain slice.
``delta_chi2 = (MS(f) - MS_opt) (n_eff - p) / MS_opt`` measures the change
against the noise: below 3.84 (chi-square, 1 degree of freedom, 95 %) the
data do not reject that factor.

Verdicts
--------
Profiled: *not identifiable* when neither end of the range is rejected,
*weakly identifiable* when one end is, *identifiable* when both are.
Others: from the standard error, relative to the value (log and ordered
parameters) or to the width of the bounds (identity parameters): below 10 %
(5 % of the bounds) *identifiable*, below 50 % (25 %) *weakly*, else *not*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from trackcal.calib.error_measure import ErrorMeasure
from trackcal.calib.objective import CasadiObjective, build_objective
from trackcal.calib.problem import CalibrationProblem
from trackcal.calib.result import RailResult
from trackcal.calib.objective import IPOPT_OPTIONS
from trackcal.model.ops import casadi_ops

__all__ = ["Profile", "IdentifiabilityReport", "analyse", "band_resolution", "CHI2_95_1DOF"]

CHI2_95_1DOF = 3.841
DEFAULT_FACTORS = tuple(float(f) for f in np.geomspace(0.25, 4.0, 9))


@dataclass
class Profile:
    """Cost along one parameter, relative to the optimum.

    Attributes
    ----------
    name : str
        Name of the profiled parameter (with its unit).
    factors : numpy.ndarray
        Multiples of its optimum that were evaluated [-].
    values : numpy.ndarray
        The parameter's values there, in the unit of its name (clipped to its bounds when evaluated).
    cost_profile : numpy.ndarray
        Misfit with the other free parameters re-optimised [mm^2].
    cost_slice : numpy.ndarray
        Misfit with the others held at the optimum [mm^2].
    delta_chi2 : numpy.ndarray
        ``(cost_profile - cost_optimum) * dof / cost_optimum`` [-], against :data:`CHI2_95_1DOF`.
    cost_optimum : float
        Misfit at the optimum [mm^2].
    """

    name: str
    factors: np.ndarray
    values: np.ndarray
    cost_profile: np.ndarray  # others re-optimised [mm^2]
    cost_slice: np.ndarray  # others held [mm^2]
    delta_chi2: np.ndarray  # of the profile
    cost_optimum: float

    @property
    def relative_change_percent(self) -> float:
        """Largest relative rise of the (re-optimised) cost over the range [%]."""
        return float(100.0 * np.max(self.cost_profile - self.cost_optimum) / self.cost_optimum)

    @property
    def relative_change_slice_percent(self) -> float:
        """Largest relative rise of the cost with the others held over the range [%]."""
        return float(100.0 * np.max(self.cost_slice - self.cost_optimum) / self.cost_optimum)


@dataclass
class IdentifiabilityReport:
    """What the stretch determines, for one rail.

    Attributes
    ----------
    rail : str
        The rail analysed (``left`` or ``right``).
    names : tuple of str
        The free parameters, in the order of ``correlation``.
    values : dict of str to float
        Their values at the optimum, in the units of their names.
    standard_errors : dict of str to float
        Their standard errors from the Jacobian, same units.
    correlation : numpy.ndarray
        (len(names), len(names)) correlation matrix [-].
    sensitivities_mm : dict of str to float
        RMS misfit change for a 1 % change (1 % of the bounds for identity parameters) [mm].
    residual_sigma_mm : float
        Misfit per independent residual [mm].
    effective_residuals : float
        Independent real residuals.
    condition_number : float
        Of ``J^T J`` in 1 % units [-].
    profiles : dict of str to Profile
        Cost profiles of the profiled parameters.
    verdicts : dict of str to str
        Per parameter, the verdict in plain words.
    levels : dict of str to str
        Per parameter, ``identifiable``, ``weakly identifiable`` or ``not identifiable``.
    """

    rail: str
    names: tuple[str, ...]
    values: dict[str, float]
    standard_errors: dict[str, float]
    correlation: np.ndarray
    sensitivities_mm: dict[str, float]
    residual_sigma_mm: float
    effective_residuals: float
    condition_number: float
    profiles: dict[str, Profile] = field(default_factory=dict)
    verdicts: dict[str, str] = field(default_factory=dict)
    levels: dict[str, str] = field(default_factory=dict)

    def strongly_correlated(self, threshold: float = 0.9) -> list[tuple[str, str, float]]:
        """The pairs of free parameters whose correlation reaches ``threshold`` in magnitude.

        Parameters
        ----------
        threshold : float
            Least ``|correlation|`` [-].

        Returns
        -------
        list of tuple
            ``(name, other name, correlation)``, in the order of ``names``.
        """
        pairs = []
        for i in range(len(self.names)):
            for j in range(i + 1, len(self.names)):
                c = float(self.correlation[i, j])
                if abs(c) >= threshold:
                    pairs.append((self.names[i], self.names[j], c))
        return pairs

    def text(self) -> str:
        """The report in plain words: one line per parameter, the strong correlations and the verdicts.

        Returns
        -------
        str
            The lines joined by newlines.
        """
        lines = [
            f"identifiability, {self.rail} rail: misfit sigma {self.residual_sigma_mm:.4f} mm per residual, "
            f"{self.effective_residuals:.0f} independent residuals, condition number of J^T J "
            f"(in 1 % units) {self.condition_number:.3g}"
        ]
        for name in self.names:
            se = self.standard_errors[name]
            lines.append(
                f"  {name:26s} {self.values[name]:12.6g}  SE {se:10.3g}  (1 % change moves the misfit by "
                f"{self.sensitivities_mm[name]:.3g} mm RMS)  {self.levels[name]}"
            )
        for a, b, c in self.strongly_correlated():
            lines.append(f"  correlation {a} ~ {b}: {c:+.3f}")
        lines += [f"  {self.verdicts[name]}" for name in self.names]
        return "\n".join(lines)


def analyse(
    problem: CalibrationProblem,
    result: RailResult,
    *,
    profile: Sequence[str] = ("k1_N_per_m", "c2_N_s_per_m"),
    factors: Sequence[float] = DEFAULT_FACTORS,
    reoptimise: bool = True,
    objective: CasadiObjective | None = None,
) -> IdentifiabilityReport:
    """Standard errors, correlations, profiles and plain-words verdicts at ``result``.

    Parameters
    ----------
    problem
        The problem that was calibrated.
    result
        Its result (the optimum).
    profile
        Parameters to profile (those not free are skipped).
    factors
        Multiples of the optimum at which to evaluate the profile.
    reoptimise
        Re-optimise the other free parameters at each profile point.
    objective
        Built objective of ``problem`` (built if omitted).

    Returns
    -------
    IdentifiabilityReport
        Standard errors, correlations, sensitivities [mm], the profiles and a verdict per free parameter.
    """
    objective = objective or build_objective(problem)
    report, misfit_ms, dof = _local_report(problem, result, objective)
    p = problem.parameterisation
    # the profile solver (an IPOPT build) only where a profiled parameter is free
    solver = _profile_solver(objective) if reoptimise and any(name in report.names for name in profile) else None
    for name in profile:
        if name not in report.names:
            continue
        report.profiles[name] = _cost_profile(problem, objective.measure, result, name, factors, solver, misfit_ms, dof)
        value, spec = report.values[name], p.specs[name]
        level, verdict = _profile_verdict(report.profiles[name], report.standard_errors[name], value)
        if _at_bound(spec, value):
            verdict += f" The optimum lies at a bound ({value:.4g}): the data push it there."
        report.levels[name], report.verdicts[name] = level, verdict
    return report


def _local_report(
    problem: CalibrationProblem, result: RailResult, objective: CasadiObjective
) -> tuple[IdentifiabilityReport, float, float]:
    """Standard errors, correlations, sensitivities and their verdicts from the Jacobian at the optimum.

    Returns the report (without profiles), the misfit at the optimum [mm^2]
    and the degrees of freedom of the residuals.
    """
    p = problem.parameterisation
    names = p.free
    u = problem.encode({name: result.values[name] for name in p.specs})
    residual, jacobian_u = objective.residual_and_jacobian(u)
    residual = np.asarray(residual, dtype=float).ravel()
    jacobian_u = np.asarray(jacobian_u, dtype=float)
    jacobian = jacobian_u @ np.linalg.inv(_values_jacobian(problem, u))
    misfit_ms = float(residual @ residual)
    n_eff = problem.effective_residual_count
    dof = max(n_eff - len(names), 1.0)
    sigma2 = misfit_ms / dof
    values = {name: float(result.values[name]) for name in names}
    # Work in units of 1 % (log, ordered) or 1 % of the bounds (identity): the raw
    # columns differ by 1e10 (k1 in N/m against gains), which ruins conditioning.
    steps = np.array([_one_percent(p.specs[name], values[name]) for name in names])
    scaled = jacobian * steps
    information = scaled.T @ scaled
    eigenvalues = np.linalg.eigvalsh(information)
    condition = float(eigenvalues[-1] / eigenvalues[0]) if eigenvalues[0] > 0 else math.inf
    ridge = 1e-14 * max(float(np.trace(information)), 1e-300)
    scaled_covariance = sigma2 * np.linalg.inv(information + ridge * np.eye(len(names)))
    covariance = scaled_covariance * np.outer(steps, steps)
    standard_errors = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        correlation = covariance / np.outer(standard_errors, standard_errors)
    correlation = np.nan_to_num(correlation)
    # RMS misfit change for a 1 % change of each parameter
    sensitivities = np.linalg.norm(scaled, axis=0)
    report = IdentifiabilityReport(
        rail=problem.rail,
        names=names,
        values=values,
        standard_errors=dict(zip(names, standard_errors.tolist())),
        correlation=correlation,
        sensitivities_mm=dict(zip(names, sensitivities.tolist())),
        residual_sigma_mm=math.sqrt(sigma2),
        effective_residuals=n_eff,
        condition_number=condition,
    )
    for name in names:
        report.levels[name], report.verdicts[name] = _se_verdict(
            p.specs[name], values[name], report.standard_errors[name]
        )
    return report, misfit_ms, dof


def _profile_solver(objective: CasadiObjective) -> Any:
    """IPOPT on the objective, for re-optimising the other parameters along a profile."""

    return objective.nlp_solver(dict(IPOPT_OPTIONS))


def _cost_profile(
    problem: CalibrationProblem,
    measure: ErrorMeasure,
    result: RailResult,
    name: str,
    factors: Sequence[float],
    solver: Any,
    misfit_ms: float,
    dof: float,
) -> Profile:
    """The misfit along ``name`` at multiples of its optimum: the others fixed (slice) and re-optimised (profile)."""
    p = problem.parameterisation
    index = p.free.index(name)
    spec = p.specs[name]
    lbx, ubx = problem.vector_bounds()
    lbg, ubg = problem.constraint_bounds()
    grid = np.asarray(factors, dtype=float)
    profile_values = float(result.values[name]) * grid
    cost_profile, cost_slice = [], []
    for value in profile_values:
        trial = dict(result.values)
        trial[name] = float(min(max(value, spec.lower), spec.upper))
        u_fixed = problem.encode({n: trial[n] for n in p.specs})
        r = measure.residuals(u_fixed)
        cost_slice.append(float(r @ r))
        if solver is None:
            cost_profile.append(cost_slice[-1])
            continue
        low, high = lbx.copy(), ubx.copy()
        low[index] = high[index] = u_fixed[index]
        solution = solver(x0=np.clip(u_fixed, low, high), lbx=low, ubx=high, lbg=lbg, ubg=ubg)
        u_opt = np.asarray(solution["x"], dtype=float).ravel()
        r = measure.residuals(u_opt)
        cost_profile.append(min(float(r @ r), cost_slice[-1]))
    cost_profile_array = np.array(cost_profile)
    return Profile(
        name=name,
        factors=grid,
        values=profile_values,
        cost_profile=cost_profile_array,
        cost_slice=np.array(cost_slice),
        delta_chi2=(cost_profile_array - misfit_ms) * dof / misfit_ms,
        cost_optimum=misfit_ms,
    )


def band_resolution(
    window_length_m: float, band_m: tuple[float, float], breakpoints_rad_per_m: Mapping[str, float]
) -> dict:
    """Which breakpoints a window and band can see at all.

    Parameters
    ----------
    window_length_m : float
        Length of the FFT window [m].
    band_m : tuple of float
        ``(shortest, longest)`` wavelength of the misfit [m].
    breakpoints_rad_per_m : mapping of str to float
        Breakpoint name -> wavenumber [rad/m].

    Returns
    -------
    dict
        ``dk_rad_per_m`` (bin spacing), ``band_rad_per_m`` (k range of the
        band), ``bins_in_band``, and per breakpoint its wavelength [m], the
        bin index it falls at and whether it lies inside the band.
    """
    dk = 2 * math.pi / window_length_m
    k_low, k_high = 2 * math.pi / band_m[1], 2 * math.pi / band_m[0]
    out = {
        "dk_rad_per_m": dk,
        "band_rad_per_m": (k_low, k_high),
        "bins_in_band": int(math.floor(k_high / dk) - math.ceil(k_low / dk) + 1),
        "breakpoints": {},
    }
    for name, k in breakpoints_rad_per_m.items():
        out["breakpoints"][name] = {
            "value_rad_per_m": float(k),
            "wavelength_m": 2 * math.pi / k,
            "bin": k / dk,
            "in_band": bool(k_low <= k <= k_high),
        }
    return out


# ---------------------------------------------------------------- helpers
def _values_jacobian(problem: CalibrationProblem, u: np.ndarray) -> np.ndarray:
    """d(physical free values) / du at ``u`` (square, invertible)."""
    import casadi as ca

    p = problem.parameterisation
    x = ca.SX.sym("u", p.size)
    values = problem.decode(x, casadi_ops())
    theta = ca.vertcat(*[values[name] for name in p.free])
    return np.asarray(ca.Function("dtheta", [x], [ca.jacobian(theta, x)])(u), dtype=float)


def _at_bound(spec, value: float) -> bool:
    span = spec.upper - spec.lower
    return min(value - spec.lower, spec.upper - value) <= 1e-6 * span


def _one_percent(spec, value: float) -> float:
    if spec.transform == "identity":
        return 0.01 * (spec.upper - spec.lower)
    return 0.01 * abs(value)


def _se_verdict(spec, value: float, se: float) -> tuple[str, str]:
    if spec.transform == "identity":
        share = se / (spec.upper - spec.lower)
        measure = f"SE {se:.3g} = {100 * share:.3g} % of its bounds"
        good, weak = 0.05, 0.25
    else:
        share = se / abs(value) if value else math.inf
        measure = f"SE {100 * share:.3g} % of its value"
        good, weak = 0.10, 0.50
    if share < good:
        return "identifiable", f"{spec.name} is identifiable from this stretch: {measure}."
    if share < weak:
        return "weakly identifiable", f"{spec.name} is weakly identifiable from this stretch: {measure}."
    return "not identifiable", f"{spec.name} is not identifiable from this stretch: {measure}."


def _profile_verdict(profile: Profile, se: float, value: float) -> tuple[str, str]:
    low_rejected = profile.delta_chi2[0] > CHI2_95_1DOF
    high_rejected = profile.delta_chi2[-1] > CHI2_95_1DOF
    span = f"a factor of {1 / profile.factors[0]:.3g} down to {profile.factors[-1]:.3g} up"
    change = (
        f"the cost changes by {profile.relative_change_percent:.3g} % over {span} with the others re-fitted "
        f"({profile.relative_change_slice_percent:.3g} % with them held), delta chi2 "
        f"{profile.delta_chi2[0]:.3g} / {profile.delta_chi2[-1]:.3g} at the ends (95 % limit {CHI2_95_1DOF}); "
        f"SE {100 * se / abs(value):.3g} %"
    )
    if low_rejected and high_rejected:
        return "identifiable", f"{profile.name} is identifiable from this stretch: {change}."
    if low_rejected or high_rejected:
        return "weakly identifiable", f"{profile.name} is only weakly identifiable from this stretch: {change}."
    return "not identifiable", f"{profile.name} is not identifiable from this stretch: {change}."
