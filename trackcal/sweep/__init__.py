"""Sweeps: experiment files expanded into calibration cases, run resumably, locally or on a cluster.

Modules
-------
:mod:`~trackcal.sweep.experiments`
    Experiment files (``experiments/*.yaml``) read and validated, every
    problem reported at once.
:mod:`~trackcal.sweep.schema`
    The schema of a case and of an experiment (pydantic).
:mod:`~trackcal.sweep.names`
    The names the schema checks: parameters, model variants, lines, runs.
:mod:`~trackcal.sweep.schema_errors`
    A pydantic error as one line per problem, with a suggestion.
:mod:`~trackcal.sweep.dotted_keys`
    Dotted keys of a case (``calibration.length_m``): checked, read, set.
:mod:`~trackcal.sweep.expand`
    An experiment expanded into cases, each with its id.
:mod:`~trackcal.sweep.storage`
    The Optuna storage a URL names.
:mod:`~trackcal.sweep.runners`
    What runs for each case: :func:`run_calibration_case` (calibrate, then
    validate, with the workflows of ``trackcal calibrate`` and ``trackcal
    validate``) and the data-free :func:`synthetic_case_runner`.
:mod:`~trackcal.sweep.table`
    The results table, rebuilt from the case folders.
:mod:`~trackcal.sweep.driver`
    :func:`run_sweep`: crash-safe case folders, process pool or Dask.

The figures of a sweep are :mod:`trackcal.report.sweep_figures`.
The runner names a sweep stores in ``sweep.json`` (``trackcal.sweep:run_calibration_case``,
``trackcal.sweep:synthetic_case_runner``) import from here, so old sweep folders resume.
"""

from trackcal.sweep.runners import DEFAULT_RUNNER, SYNTHETIC_RUNNER, run_calibration_case, synthetic_case_runner

__all__ = ["DEFAULT_RUNNER", "SYNTHETIC_RUNNER", "run_calibration_case", "synthetic_case_runner"]
