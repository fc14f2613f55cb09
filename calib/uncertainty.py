"""What a calibration knows: the prior's share per parameter and the chain's gain uncertainty per EN band.

Both from the Gauss-Newton picture at the optimum, as in
:mod:`trackcal.calib.identifiability`: the misfit residuals ``r(u)`` (their
squares sum to the misfit) and the prior residuals ``p(u)`` (the prior
term), with Jacobians ``J`` and ``J_p`` in the search vector ``u``:

- the **prior's share** of a parameter is ``(J_p^T J_p)_ii / (J^T J + J_p^T J_p)_ii``:
  near 0 where the data decide it, near 1 where only the prior does;
- the **covariance** of ``u`` is ``sigma^2 (J^T J + J_p^T J_p)^-1`` with
  ``sigma^2`` the misfit over its degrees of freedom (the residuals are
  scaled to a mean square, :attr:`CalibrationProblem.effective_residual_count`
  independent ones);
- the **gain** of the chain in a band at a speed is the RMS of
  ``|F(v k)|`` over the band's wavenumbers (``F`` the variant's forward
  operator on a unit spectrum); its standard error is propagated from the
  covariance (delta method), as a share of the gain.

Jacobians by central finite differences in ``u`` (numpy): the residuals
are smooth in ``u`` and a calibration has at most a dozen free parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Mapping, Sequence

import numpy as np

from trackcal.calib.error_measure import ErrorMeasure
from trackcal.calib.objective import build_objective
from trackcal.calib.optimise import gauss_newton_search
from trackcal.calib.problem import CalibrationProblem
from trackcal.model.bands import EN13848_BANDS
from trackcal.model.ops import NUMPY

__all__ = [
    "ChainUncertainty",
    "chain_uncertainty",
    "band_gain",
    "amplitude_factor",
    "refit_with_misfit_noise",
    "DEFAULT_SPEEDS_KM_PER_H",
]

#: Speeds at which the gain's standard error is given [km/h].
DEFAULT_SPEEDS_KM_PER_H = (30.0, 50.0, 70.0)
_STEP = 1e-5


@dataclass
class ChainUncertainty:
    """The prior's share per free parameter and the gain's standard error per band and speed.

    Attributes
    ----------
    prior_share
        Free parameter -> share of the prior in its information (0-1);
        only parameters with a prior.
    gain_standard_error
        Band name (D1, D2, D3) -> speed [km/h] -> standard error of the
        chain's gain there, as a share of the gain (0.02 is 2 %).
    standard_errors
        Free parameter -> standard error (physical units).
    residual_sigma_mm
        ``sigma`` above [mm].
    """

    prior_share: dict[str, float] = field(default_factory=dict)
    gain_standard_error: dict[str, dict[str, float]] = field(default_factory=dict)
    standard_errors: dict[str, float] = field(default_factory=dict)
    residual_sigma_mm: float = 0.0

    def as_dict(self) -> dict:
        """The figures as plain numbers for a parameter file, with a line on how they were found.

        Returns
        -------
        dict
            ``prior_share`` (rounded to 4 decimals), ``gain_standard_error`` (5 decimals), ``standard_errors``,
            ``residual_sigma_mm`` and ``method`` (text).
        """
        return {
            "prior_share": {k: round(float(v), 4) for k, v in self.prior_share.items()},
            "gain_standard_error": {
                b: {s: round(float(v), 5) for s, v in row.items()} for b, row in self.gain_standard_error.items()
            },
            "standard_errors": {k: float(v) for k, v in self.standard_errors.items()},
            "residual_sigma_mm": float(self.residual_sigma_mm),
            "method": "Gauss-Newton covariance sigma^2 (J^T J + J_p^T J_p)^-1 at the optimum; "
            "gain = RMS |F(v k)| over the band (trackcal.calib.uncertainty)",
        }


def _jacobian(function, u: np.ndarray) -> np.ndarray:
    columns = []
    for i in range(u.size):
        step = _STEP * max(1.0, abs(u[i]))
        up, down = u.copy(), u.copy()
        up[i] += step
        down[i] -= step
        columns.append((np.asarray(function(up), dtype=float) - np.asarray(function(down), dtype=float)) / (2 * step))
    return np.column_stack(columns) if columns else np.zeros((0, 0))


def band_gain(
    problem: CalibrationProblem, values: Mapping[str, float], band: tuple[float, float], speed_m_per_s: float
) -> float:
    """RMS of ``|F(v k)|`` over 64 wavenumbers spread evenly in ``band`` [m] (unit spectrum, no offset).

    Parameters
    ----------
    problem : CalibrationProblem
        The problem, for its variant, vehicle and smoothing width.
    values : mapping of str to float
        Physical parameter values of the variant.
    band : tuple of float
        ``(shortest, longest)`` wavelength [m]; the 64 wavelengths are spaced geometrically.
    speed_m_per_s : float
        Speed of ``omega = v k`` [m/s].

    Returns
    -------
    float
        The chain's RMS gain over the band [-].
    """
    k = 2.0 * np.pi / np.geomspace(band[1], band[0], 64)
    ones = np.ones_like(k)
    re, im = problem.variant.forward(
        ones, 0.0 * ones, k, speed_m_per_s, dict(values), problem.vehicle, problem.smoothing_width_rad_per_m, NUMPY
    )
    return float(np.sqrt(np.mean(np.asarray(re) ** 2 + np.asarray(im) ** 2)))


def chain_uncertainty(
    problem: CalibrationProblem,
    values: Mapping[str, float],
    *,
    speeds_km_per_h: Sequence[float] = DEFAULT_SPEEDS_KM_PER_H,
    bands: Sequence | None = None,
) -> ChainUncertainty:
    """The prior's share and the gain's standard error per band and speed at ``values`` (the optimum).

    Parameters
    ----------
    problem : CalibrationProblem
        The problem that was calibrated (its residuals, priors and variant).
    values : mapping of str to float
        The optimum's physical values (names the problem does not have are ignored).
    speeds_km_per_h : sequence of float
        Speeds at which the gain's standard error is given [km/h].
    bands : sequence of WavelengthBand, optional
        Bands of the gain; default EN 13848 D1, D2, D3.

    Returns
    -------
    ChainUncertainty
        Prior shares [-], the gain's relative standard errors per band and speed [-], the parameters' standard
        errors (physical units) and the misfit sigma [mm].
    """
    p = problem.parameterisation
    u = problem.encode({name: values[name] for name in p.specs if name in values})
    names = p.free
    measure = ErrorMeasure(problem)
    residual = measure.residuals(u)
    jacobian = _jacobian(measure.residuals, u)
    prior_jacobian = (
        _jacobian(lambda x: np.array([float(t) for t in measure.prior_residuals(x)]), u) if p.priors else None
    )
    data_information = jacobian.T @ jacobian
    prior_information = (
        prior_jacobian.T @ prior_jacobian
        if prior_jacobian is not None and prior_jacobian.size
        else 0 * data_information
    )
    information = data_information + prior_information
    dof = max(problem.effective_residual_count - len(names), 1.0)
    sigma2 = float(residual @ residual) / dof
    ridge = 1e-12 * max(float(np.trace(information)), 1e-300)
    covariance = sigma2 * np.linalg.inv(information + ridge * np.eye(len(names)))
    out = ChainUncertainty(residual_sigma_mm=math.sqrt(sigma2))
    for i, name in enumerate(names):
        if name in p.priors:
            total = information[i, i]
            out.prior_share[name] = float(prior_information[i, i] / total) if total > 0 else 1.0
    physical = _jacobian(lambda x: np.array([float(problem.decode(x)[n]) for n in names]), u)
    se = np.sqrt(np.maximum(np.diag(physical @ covariance @ physical.T), 0.0))
    out.standard_errors = dict(zip(names, se.tolist()))
    for band in bands if bands is not None else [EN13848_BANDS[name] for name in ("D1", "D2", "D3")]:
        row = {}
        for speed in speeds_km_per_h:

            def log_gain(x, band=band, speed=speed):
                return np.array(
                    [math.log(band_gain(problem, problem.decode(x), (band.shortest_m, band.longest_m), speed / 3.6))]
                )

            gradient = _jacobian(log_gain, u)
            row[f"{speed:g}_km_per_h"] = float(math.sqrt(max(float((gradient @ covariance @ gradient.T).item()), 0.0)))
        out.gain_standard_error[band.name] = row
    return out


def amplitude_factor(
    problems: Sequence[tuple[CalibrationProblem, str]],
    values: Mapping[str, float],
) -> tuple[float, float]:
    """The factor that matches the model's band-limited amplitude to the survey's, and their correlation.

    A least-squares fit of a gain to data that do not match perfectly (GPS
    jitter along the stretch, the trolley's noise, what the model leaves out)
    shrinks it by their correlation: the optimal scale of ``m`` against
    ``t`` is ``r std(t) / std(m)``. The amplitude itself is what the EN
    bands and the NRV limits judge, so the gain is set to match
    ``std(t) = std(m)`` on the survey instead (an errors-in-variables view).

    Parameters
    ----------
    problems
        Survey problems (single windows) and the name of the offset that
        places each (``position_offset_m`` or ``position_offset_m_passN``).
    values
        The calibrated values (all passes' offsets among them).

    Returns
    -------
    factor, correlation
        ``sqrt(sum t^2 / sum m^2)`` over every misfit sample, and the
        correlation of model and survey there.
    """
    model_power = trolley_power = cross = 0.0
    for problem, offset_name in problems:
        own = {name: float(v) for name, v in values.items() if name in problem.parameterisation.specs}
        own["position_offset_m"] = float(values.get(offset_name, values.get("position_offset_m", 0.0)))
        _, model, trolley = problem.profiles(own)
        model_power += float(model @ model)
        trolley_power += float(trolley @ trolley)
        cross += float(model @ trolley)
    if model_power <= 0 or trolley_power <= 0:
        return 1.0, 0.0
    return math.sqrt(trolley_power / model_power), cross / math.sqrt(model_power * trolley_power)


def refit_with_misfit_noise(
    problem: CalibrationProblem, values: Mapping[str, float]
) -> tuple[CalibrationProblem, dict[str, float], float]:
    """The maximum a posteriori fit again, with the priors scaled by the misfit actually reached.

    The prior term is ``(sigma^2 / n_eff) sum z^2`` with ``sigma`` the
    misfit's RMS (:attr:`CalibrationProblem.prior_noise_mm`, assumed before
    the fit). A misfit ten times the assumed one makes the prior a hundred
    times too weak against the data, and the other way round. So ``sigma``
    is set to the RMS misfit at ``values`` and the fit is repeated from
    there (an empirical-Bayes step; one is enough, the misfit hardly moves),
    by Gauss-Newton on the misfit and prior residuals
    (:func:`trackcal.calib.optimise.gauss_newton_search`; the start is already near the optimum).
    A problem with ordering constraints (the paper variant's breakpoints)
    keeps its values (only the scale is updated).

    Parameters
    ----------
    problem : CalibrationProblem
        The problem that was calibrated; its ``prior_noise_mm`` is replaced.
    values : mapping of str to float
        Its optimum's physical values.

    Returns
    -------
    problem, values, sigma_mm
        The problem with the new ``prior_noise_mm``, its optimum (all
        values), and ``sigma`` [mm].
    """
    u = problem.encode({name: values[name] for name in problem.parameterisation.specs if name in values})
    residual = ErrorMeasure(problem).residuals(u)
    sigma = math.sqrt(max(float(residual @ residual), 1e-12))
    scaled = replace(problem, prior_noise_mm=sigma)
    if problem.constraint_bounds()[0].size:
        return scaled, {name: float(v) for name, v in scaled.decode(u).items()}, sigma
    outcome = gauss_newton_search(build_objective(scaled), [u])
    best = outcome.u if outcome.cost <= ErrorMeasure(scaled).cost(u) else u
    return scaled, {name: float(v) for name, v in scaled.decode(best).items()}, sigma
