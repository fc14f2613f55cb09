"""The error measure of a calibration problem: how far the model is from the survey at a search vector u.

PINTS' split: the problem (:class:`trackcal.calib.problem.CalibrationProblem`)
holds the data, the window, the parameters and the model spectrum; the
error measure (:class:`ErrorMeasure`) turns them into the misfit residuals,
the prior and consistency residuals, the objective and the RMS misfit. The
optimisers (:mod:`trackcal.calib.optimise`, :mod:`trackcal.calib.baseline`),
the CasADi objective (:mod:`trackcal.calib.objective`) and the analyses
(identifiability, uncertainty, generalisation) take an error measure of the
problem where they evaluate the misfit.

The misfit is the mean square difference, on the misfit samples, between
the band-limited model profile ``z = IDFT[F(X1)]`` and the band-limited
trolley profile, in mm^2 (see :mod:`trackcal.calib.problem` for the band).

Two forms of the same misfit
----------------------------
``parseval``
    The misfit samples are the whole FFT window (the default: window =
    stretch). By Parseval,
    ``sum_s e_s^2 = (1/N) sum_k w_k |E_k|^2`` over the band bins, with
    ``w_k = 2`` for the one-sided bins of ``rfft`` (1 for DC and Nyquist), so
    the residual is ``1000 sqrt(w_k / N^2) (Re E_k, Im E_k)``: no transform in
    the objective at all.
``spatial``
    The misfit samples are a part of the window (hold-out folds, or a
    window longer than the stretch for context). The band-limited error on
    those samples is a fixed linear map (a partial inverse DFT restricted to
    the band bins, ``A``, of shape n_samples x 2 n_bins) of the spectrum
    error, so the residual is ``1000 A E / sqrt(n)``; the problem keeps the
    R factor of ``A`` (the same cost and ``J^T J`` in at most 2 n_bins rows).
    Both forms give the same value when the mask covers the window (tested).

Priors
------
With Gaussian priors (in each parameter's prior coordinate), the objective is
the negative log-posterior scaled to the misfit:
``J = MS + (sigma^2 / n_eff) sum_i ((c_i - mu_i) / sd_i)^2`` where ``sigma``
[mm] is the assumed band-limited misfit noise (``prior_noise_mm``) and
``n_eff`` the number of independent real residuals (2 per band bin, times
the share of the window in the misfit).

Consistency
-----------
A joint problem (:func:`trackcal.calib.pooling.joint`) appends its passes'
consistency residuals (:class:`trackcal.calib.consistency.LineConsistency`)
to the survey's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from trackcal.calib.problem import CalibrationProblem
from trackcal.model.ops import NUMPY, Ops

__all__ = ["ErrorMeasure"]


@dataclass(frozen=True)
class ErrorMeasure:
    """The misfit of one :class:`~trackcal.calib.problem.CalibrationProblem` (single, pooled or joint).

    Build it as ``ErrorMeasure(problem)``: it holds nothing but the problem, so it is as cheap as the problem is.

    Attributes
    ----------
    problem : CalibrationProblem
        The problem whose model is compared with its survey (and, for a joint problem, its passes with each other).
    """

    problem: CalibrationProblem

    def spectrum_error_parts(self, u: Any, ops: Ops = NUMPY, bins: Any = None) -> tuple[Any, Any]:
        """``E = Z_model(u) - Z_trolley`` on the band bins [m * samples]; ``bins`` selects some (numpy).

        Parameters
        ----------
        u : array_like or CasADi expression
            (vector_size,) search vector.
        ops : Ops
            Array backend.
        bins : array_like of int, optional
            Positions among the band bins to evaluate (numpy only); default all.

        Returns
        -------
        (real, imaginary)
            Parts of the spectrum error [m * samples], one per band bin.
        """
        problem = self.problem
        values = problem.decode(u, ops)
        re, im = problem.model_spectrum_parts(values, ops, bins)
        trolley = problem.trolley_spectrum if bins is None else problem.trolley_spectrum[bins]
        return re - trolley.real, im - trolley.imag

    def parseval_scale(self) -> np.ndarray:
        """Scale of the Parseval residuals, so that their squares sum to the mean square misfit [mm^2].

        Returns
        -------
        numpy.ndarray
            Per band bin ``1000 sqrt(w_k) / N`` [mm per (m * samples)].
        """
        return 1000.0 * np.sqrt(self.problem.bin_weight) / self.problem.window_size

    def prior_scale_mm(self) -> float:
        """Factor of the standardised prior terms: the assumed misfit noise over sqrt(independent residuals).

        Returns
        -------
        float
            ``prior_noise_mm / sqrt(effective_residual_count)`` [mm].
        """
        return self.problem.prior_noise_mm / math.sqrt(self.problem.effective_residual_count)

    def residuals(self, u: np.ndarray) -> np.ndarray:
        """Misfit residuals [mm] (numpy) whose squares sum to the mean square misfit; priors excluded.

        A joint problem (:func:`trackcal.calib.pooling.joint`) appends the
        consistency residuals of its passes (:meth:`consistency_residuals`).

        Parameters
        ----------
        u : numpy.ndarray
            (vector_size,) search vector.

        Returns
        -------
        numpy.ndarray
            Residuals [mm]: 2 per band bin in the Parseval form, the R factor's rows in the spatial form, then
            the consistency residuals of a joint problem.
        """
        problem = self.problem
        u = np.asarray(u, dtype=float)
        e_re, e_im = self.spectrum_error_parts(u, NUMPY)
        if problem.form == "parseval":
            scale = self.parseval_scale()
            survey = np.concatenate([scale * e_re, scale * e_im])
        else:
            survey = (
                1000.0 / math.sqrt(problem.misfit_sample_count) * (problem.synthesis @ np.concatenate([e_re, e_im]))
            )
        if problem.consistency is None:
            return survey
        return np.concatenate([survey, self.consistency_residuals(u, NUMPY)])

    def consistency_residuals(self, u: Any, ops: Ops = NUMPY) -> Any:
        """The passes' consistency residuals [mm] of a joint problem
        (see :class:`~trackcal.calib.consistency.LineConsistency`).

        Parameters
        ----------
        u : array_like or CasADi expression
            (vector_size,) search vector.
        ops : Ops
            Array backend.

        Returns
        -------
        numpy.ndarray or CasADi expression
            The residuals [mm]; ``ValueError`` for a problem without a consistency term.
        """
        problem = self.problem
        if problem.consistency is None:
            raise ValueError("this problem has no consistency term (see trackcal.calib.pooling.joint)")
        return problem.consistency.residuals(
            problem.decode(u, ops), problem.variant, problem.vehicle, problem.smoothing_width_rad_per_m, ops
        )

    def prior_residuals(self, u: Any, ops: Ops = NUMPY) -> list[Any]:
        """The prior residuals, whose squares sum to the prior term of the objective [mm^2].

        Parameters
        ----------
        u : array_like or CasADi expression
            (vector_size,) search vector.
        ops : Ops
            Array backend.

        Returns
        -------
        list of float or CasADi expression
            One per prior: :meth:`prior_scale_mm` times the standardised term [mm]; empty without priors.
        """
        scale = self.prior_scale_mm()
        return [scale * term for term in self.problem.parameterisation.prior_terms(u, ops)]

    def cost(self, u: np.ndarray) -> float:
        """Objective (numpy): mean square misfit [mm^2] plus the prior term.

        Parameters
        ----------
        u : numpy.ndarray
            (vector_size,) search vector.

        Returns
        -------
        float
            The objective [mm^2].
        """
        r = self.residuals(u)
        priors = np.array([float(t) for t in self.prior_residuals(np.asarray(u, dtype=float))])
        return float(r @ r + priors @ priors)

    def misfit_rms_mm(self, values: Mapping[str, float] | np.ndarray | None = None) -> float:
        """RMS of the band-limited misfit on the misfit samples [mm] (no prior term).

        Parameters
        ----------
        values : mapping of str to float, numpy.ndarray or None
            Physical values by name (names not given: start values), a search vector u, or None for the start.

        Returns
        -------
        float
            The RMS misfit [mm] (with a joint problem's consistency residuals included).
        """
        u = self.problem.as_vector(values)
        r = self.residuals(u)
        return float(math.sqrt(r @ r))

    def values_misfit_rms_mm(self, values: Mapping[str, float]) -> float:
        """RMS misfit [mm] for *any* complete set of physical values (free ones need not match).

        Parameters
        ----------
        values : mapping of str to float
            Physical values by name; names not given take the start values, an unknown name is an error.

        Returns
        -------
        float
            The band-limited RMS misfit on the misfit samples [mm] (survey only, no consistency or prior term).
        """
        problem = self.problem
        re, im = problem.model_spectrum_parts(problem.complete_values(values), NUMPY)
        e = np.concatenate([re - problem.trolley_spectrum.real, im - problem.trolley_spectrum.imag])
        if problem.form == "parseval":
            scale = np.concatenate([self.parseval_scale()] * 2)
            return float(np.sqrt(np.sum((scale * e) ** 2)))
        r = 1000.0 / math.sqrt(problem.misfit_sample_count) * (problem.synthesis @ e)
        return float(np.sqrt(r @ r))
