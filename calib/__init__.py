"""Calibration of the processing chain against a trolley survey.

Modules
-------
:mod:`calib.variants`
    The model variants: ``paper`` (Z = H1 L P X1 by :func:`model.spectral.forward_parts`)
    and ``sensor`` (inverse of the sensor's high-pass corners, gain, H1; the default).
:mod:`calib.parameterisation`
    Free/frozen parameters, bounds (checked), kA < ... < kE by construction, priors.
:mod:`calib.problem`
    :class:`~calib.problem.CalibrationProblem`: a variant bound to one rail's stretch
    (``from_arrays``, ``from_gridded``); the band-limited misfit in the Parseval or
    spatial (QR-reduced partial inverse DFT) form; hold-out and k-fold splits.
:mod:`calib.objective`
    The misfit as CasADi functions (gradient, exact Hessian, residual Jacobian).
:mod:`calib.optimise`
    ``calibrate(problems, method='hybrid'|'optuna'|'casadi'|'scipy')``: Optuna then IPOPT.
:mod:`calib.studies`
    Optuna studies that continue after a kill (trial-seeded sampler) and that
    several workers can share (``calibrate(..., resume=True, shared=...)``).
:mod:`calib.baseline`
    The plain scipy baseline (differential evolution, then Nelder-Mead).
:mod:`calib.result`
    :class:`~calib.result.CalibrationResult` / :class:`~calib.result.RailResult`,
    returned by every method.
:mod:`calib.identifiability`
    Standard errors, correlations, cost profiles and plain-words verdicts.
:mod:`calib.generalisation`
    Calibration error beside hold-out, k-fold and validation errors.
:mod:`calib.synthetic`
    Simulated stretches for tests and benchmarks.

No file I/O here: parameter files are :mod:`trackcal.paramfile`, the command
``trackcal calibrate`` is :mod:`trackcal.commands.calibrate`.
"""
