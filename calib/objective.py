"""The objective of a calibration problem as CasADi functions (exact derivatives).

CasADi has no FFT, so the objective is written without one (see
:mod:`trackcal.calib.problem`): in the Parseval form the residuals are the scaled
spectrum errors of the band bins, built as an SX graph of the shared forward
model (:func:`trackcal.model.spectral.forward_parts` through the variant) with
``trackcal.model.ops.casadi_ops()``; in the spatial form that SX function is called
from an MX graph and multiplied by the constant partial inverse DFT.

Measured on this machine (benchmarks/bench_calibration.py), 156.5 m stretch
on a 0.25 m grid, 9 free parameters: Parseval form (50 bins) 0.04 ms per
objective plus gradient; spatial form with 100 m of context (113 bins, R
factor 226 x 226) 0.15-0.22 ms; the dense partial inverse DFT without the QR
reduction (626 x 226, MX) about 1 ms. IPOPT with the exact Hessian: 25-41
iterations, 0.03-0.09 s per solve after a 0.1-0.3 s set-up. No JIT
(compiling SX graphs took minutes here).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from trackcal.calib.error_measure import ErrorMeasure
from trackcal.calib.problem import CalibrationProblem
from trackcal.model.ops import casadi_ops

__all__ = ["CasadiObjective", "build_objective", "sparse_dm", "IPOPT_OPTIONS"]

#: Quiet IPOPT with the exact Hessian (CasADi's default) and MUMPS.
IPOPT_OPTIONS: dict[str, Any] = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "ipopt.max_iter": 300,
    "ipopt.tol": 1e-10,
    "ipopt.acceptable_tol": 1e-7,
    # return a point inside the bounds the caller gave (IPOPT relaxes them by 1e-8)
    "ipopt.honor_original_bounds": "yes",
}


class CasadiObjective:
    """CasADi functions of one problem; derivative functions are built on first use.

    Attributes
    ----------
    problem
        The problem they were built from.
    measure
        Its :class:`~trackcal.calib.error_measure.ErrorMeasure` (the numpy residuals, cost and misfit).
    x
        The decision variable ``u`` (SX or MX).
    f
        Objective expression [mm^2].
    g
        Constraint expression (physical values of free breakpoints).
    residual
        Misfit residual expression [mm] (priors excluded).
    cost
        ``Function(u) -> f``.

    Parameters
    ----------
    problem : CalibrationProblem
        The problem the expressions were built from.
    x : casadi.SX or casadi.MX
        The decision variable ``u``, (vector_size, 1).
    f : casadi.SX or casadi.MX
        Objective expression in ``x`` [mm^2].
    g : casadi.SX or casadi.MX
        Constraint expression in ``x``: physical values of the free breakpoints [rad/m] (empty when none).
    residual : casadi.SX or casadi.MX
        Misfit residual expression in ``x`` [mm] (priors excluded).
    prior : casadi.SX or casadi.MX, optional
        Prior residual expression [mm], stacked after ``residual`` by :attr:`stacked_residual_and_jacobian`.
    """

    def __init__(self, problem: CalibrationProblem, x: Any, f: Any, g: Any, residual: Any, prior: Any = None) -> None:
        import casadi as ca

        self.problem = problem
        self.measure = ErrorMeasure(problem)
        self.x, self.f, self.g, self.residual = x, f, g, residual
        self.prior = prior
        self.cost = ca.Function("cost", [x], [f])
        self._cache: dict[str, Any] = {}

    @property
    def cost_and_gradient(self) -> Any:
        """``Function(u) -> (f, grad f)``."""
        import casadi as ca

        if "cost_and_gradient" not in self._cache:
            self._cache["cost_and_gradient"] = ca.Function(
                "cost_and_gradient", [self.x], [self.f, ca.gradient(self.f, self.x)]
            )
        return self._cache["cost_and_gradient"]

    @property
    def residual_and_jacobian(self) -> Any:
        """``Function(u) -> (r, dr/du)``: misfit residuals [mm], priors excluded."""
        import casadi as ca

        if "residual_and_jacobian" not in self._cache:
            self._cache["residual_and_jacobian"] = ca.Function(
                "residual_and_jacobian", [self.x], [self.residual, ca.jacobian(self.residual, self.x)]
            )
        return self._cache["residual_and_jacobian"]

    @property
    def stacked_residual_and_jacobian(self) -> Any:
        """``Function(u) -> (r, dr/du)`` of the misfit and prior residuals together: ``f = ||r||^2``."""
        import casadi as ca

        if "stacked" not in self._cache:
            stacked = self.residual if self.prior is None else ca.vertcat(self.residual, self.prior)
            self._cache["stacked"] = ca.Function("stacked", [self.x], [stacked, ca.jacobian(stacked, self.x)])
        return self._cache["stacked"]

    @property
    def hessian(self) -> Any:
        """``Function(u) -> d^2 f / du^2``."""
        import casadi as ca

        if "hessian" not in self._cache:
            self._cache["hessian"] = ca.Function("hessian", [self.x], [ca.hessian(self.f, self.x)[0]])
        return self._cache["hessian"]

    def nlp_solver(self, options: dict[str, Any] | None = None) -> Any:
        """An IPOPT ``nlpsol`` over ``u`` with the constraints ``g`` (cached per options).

        Parameters
        ----------
        options : dict of str to object, optional
            CasADi/IPOPT options added to (and overriding) :data:`IPOPT_OPTIONS`.

        Returns
        -------
        casadi.Function
            The solver: call with ``x0``, ``lbx``, ``ubx``, ``lbg``, ``ubg``.
        """
        import casadi as ca

        merged = dict(IPOPT_OPTIONS)
        merged.update(options or {})
        key = "nlp:" + repr(sorted(merged.items()))
        if key not in self._cache:
            self._cache[key] = ca.nlpsol("calibration", "ipopt", {"x": self.x, "f": self.f, "g": self.g}, merged)
        return self._cache[key]

    def evaluate(self, u: np.ndarray) -> float:
        """The objective at one point.

        Parameters
        ----------
        u : numpy.ndarray
            (vector_size,) search vector.

        Returns
        -------
        float
            Mean square misfit plus the prior term [mm^2].
        """
        return float(self.cost(np.asarray(u, dtype=float)))


def sparse_dm(matrix: Any) -> Any:
    """A scipy CSC matrix as a CasADi DM with the same sparsity and values.

    ``casadi.DM(csc_matrix)`` took 0.09-0.10 s for the 436 x 436 triangular R of a 156.5 m stretch (eight of them
    per two-rail calibration); building the sparsity from the index arrays takes 0.017 s.

    Parameters
    ----------
    matrix : scipy.sparse.csc_matrix
        (rows, columns) matrix.

    Returns
    -------
    casadi.DM
        The same matrix, stored sparse.
    """
    import casadi as ca

    sparsity = ca.Sparsity(matrix.shape[0], matrix.shape[1], matrix.indptr.tolist(), matrix.indices.tolist())
    return ca.DM(sparsity, np.asarray(matrix.data, dtype=float))


def build_objective(problem: CalibrationProblem, symbolic: str | None = None) -> CasadiObjective:
    """CasADi objective, gradient, Hessian and residual Jacobian of ``problem``.

    ``symbolic``: ``SX`` or ``MX``; default SX for the Parseval form and MX
    for the spatial form (the SX spectrum function called from MX, then the
    matrix product): measured here (113 bins, 226 x 226 triangular R), SX made
    IPOPT's set-up 7x slower (1.0 s against 0.14 s) and each solve 2x slower.

    Parameters
    ----------
    problem : CalibrationProblem
        The problem (at least one free parameter).
    symbolic : {'SX', 'MX'}, optional
        CasADi's expression type for the objective; default by the problem's form.

    Returns
    -------
    CasadiObjective
        Objective [mm^2], constraints and residuals [mm] of the problem as CasADi expressions and functions.
    """
    symbolic = symbolic or ("SX" if problem.form == "parseval" else "MX")
    if symbolic not in ("SX", "MX"):
        raise ValueError(f"symbolic must be 'SX' or 'MX', got {symbolic!r}")
    import casadi as ca

    ops = casadi_ops()
    n = problem.vector_size
    if n == 0:
        raise ValueError("no free parameters: nothing to calibrate")
    measure = ErrorMeasure(problem)
    u = ca.SX.sym("u", n)
    e_re, e_im = measure.spectrum_error_parts(u, ops)
    error = ca.vertcat(e_re, e_im)
    priors = measure.prior_residuals(u, ops)
    prior = ca.vertcat(*priors) if priors else ca.SX(0, 1)
    constraints = problem.constraints(u, ops)
    g_sx = ca.vertcat(*constraints) if constraints else ca.SX(0, 1)
    x, g = u, g_sx
    consistency = measure.consistency_residuals(u, ops) if problem.consistency is not None else None
    if problem.form == "parseval":
        scale = np.concatenate([measure.parseval_scale()] * 2)
        residual = ca.DM(scale) * error
        if consistency is not None:
            residual = ca.vertcat(residual, consistency)
    else:
        # R factor of the partial inverse DFT (see trackcal.calib.problem): at most 2 n_bins
        # rows, upper triangular (block-diagonal for pooled passes), so stored sparse.
        from scipy.sparse import csc_matrix

        synthesis = sparse_dm(csc_matrix(problem.synthesis * (1000.0 / np.sqrt(problem.misfit_sample_count))))
        if symbolic == "SX":
            residual = ca.mtimes(synthesis, error)
            if consistency is not None:
                residual = ca.vertcat(residual, consistency)
        else:
            extra = [consistency] if consistency is not None else []
            parts = ca.Function("parts", [u], [error, prior, g_sx, *extra])
            x = ca.MX.sym("u", n)
            error_mx, prior, g, *extra_mx = parts(x)
            residual = ca.mtimes(synthesis, error_mx)
            if extra_mx:
                residual = ca.vertcat(residual, extra_mx[0])
    f = ca.sumsqr(residual) + ca.sumsqr(prior)
    return CasadiObjective(problem, x, f, g, residual, prior)
