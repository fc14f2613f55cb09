"""Calibration of the processing chain against a trolley survey.

Modules
-------
:mod:`trackcal.calib.variants`
    The model variants: ``paper`` (Z = H1 L P X1 by :func:`trackcal.model.spectral.forward_parts`)
    and ``sensor`` (inverse of the sensor's high-pass corners, gain, H1; the default).
:mod:`trackcal.calib.parameterisation`
    Free/frozen parameters, bounds (checked), kA < ... < kE by construction, priors.
:mod:`trackcal.calib.problem`
    :class:`~trackcal.calib.problem.CalibrationProblem`: a variant bound to one rail's stretch
    (``from_arrays``, ``from_gridded``): its window, band bins, encoded vector u and model spectrum.
:mod:`trackcal.calib.error_measure`
    :class:`~trackcal.calib.error_measure.ErrorMeasure`: the band-limited misfit of a problem in the
    Parseval or spatial (QR-reduced partial inverse DFT) form, priors, consistency; residuals, cost, RMS.
:mod:`trackcal.calib.pooling`
    Several passes as one problem: ``pooled`` (an offset per pass) and ``joint`` (with the passes' consistency).
:mod:`trackcal.calib.splits`
    Hold-out and k-fold splits of a problem's stretch.
:mod:`trackcal.calib.objective`
    The misfit as CasADi functions (gradient, exact Hessian, residual Jacobian).
:mod:`trackcal.calib.optimise`
    ``calibrate(problems, method='hybrid'|'optuna'|'casadi'|'scipy')``: Optuna then IPOPT.
:mod:`trackcal.calib.studies`
    Optuna studies that continue after a kill (trial-seeded sampler) and that
    several workers can share (``calibrate(..., resume=True, shared=...)``).
:mod:`trackcal.calib.baseline`
    The plain scipy baseline (differential evolution, then Nelder-Mead).
:mod:`trackcal.calib.result`
    :class:`~trackcal.calib.result.CalibrationResult` / :class:`~trackcal.calib.result.RailResult`,
    returned by every method.
:mod:`trackcal.calib.identifiability`
    Standard errors, correlations, cost profiles and plain-words verdicts.
:mod:`trackcal.calib.generalisation`
    Calibration error beside hold-out, k-fold and validation errors.
:mod:`trackcal.calib.synthetic`
    Simulated stretches for tests and benchmarks.

No file I/O here: parameter files are :mod:`trackcal.io.paramfile`, the command
``trackcal calibrate`` is :mod:`trackcal.commands.calibrate`.
"""
