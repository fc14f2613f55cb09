"""The options of a calibration (:mod:`trackcal.workflows.calibrate`),
and of the timing it measures (:mod:`trackcal.workflows.timing`)."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Mapping

from trackcal.calib.optimise import SearchOptions
from trackcal.errors import ConfigError
from trackcal.model.names import unknown_name_message
from trackcal.model.rails import RAILS

__all__ = ["CalibrationOptions"]


@dataclass(frozen=True)
class CalibrationOptions:
    """Options of :func:`calibrate_runs` and :func:`calibrate_run`.

    Parameters
    ----------
    rails, variant, free, fit_offset, band_m, context_m, smoothing_width_rad_per_m
        The problem: rails, model variant (default :data:`trackcal.calib.variants.DEFAULT_VARIANT`),
        free parameters (None: the variant's), GPS position offset, band of
        wavelengths [m], context around the stretch [m], smoothing width of
        L and P [rad/m].
    initial, bounds, priors
        Starting values by name (frozen parameters keep them), bounds by name
        ``(lower, upper)`` and :class:`trackcal.calib.parameterisation.Prior`
        by name; None: the variant's.
    search
        The search (:class:`trackcal.calib.optimise.SearchOptions`: method,
        trials, seed, sampler, local starts, Optuna storage, study name,
        resume, shared, ...), the same for every rail. Where a storage is
        given and no ``study_name``, the studies are named
        ``calibrate-<run name>-<rail>``; without a storage the study name is
        not used. The progress is the bar's (``progress``).
    holdout_fraction
        Share of the stretch held out for the hold-out error (0: none).
    validation_windows_m
        Windows [m] on which to report the misfit of the calibrated parameters.
    identifiability
        Run the identifiability analysis (standard errors, correlations, cost profiles along k1, c2).
    delay_s
        A known system delay [s]: applied, recorded as ``given``, not estimated.
        None (default): estimated from the runs (:mod:`trackcal.workflows.timing`).
    delay_prior_s
        The delay recorded where the runs cannot separate it from their GPS biases [s].
    bias_prior_m
        Standard deviation of a pass's along-track GPS bias [m]; None: the
        GPS bias per axis that each pass's survey tie estimated (rms over
        the passes, at least 0.2 m; 1 m for a pass not tied).
    timing_window_m, timing_band_m, max_delay_standard_error_s
        Lag windows along the stretch [m], the wavelengths compared [m], and
        the largest standard error at which the delay counts as separated [s].
    antenna_from_axle1_m
        GPS antenna from axle 1 towards axle 2 [m]; None: run.yaml's.
    grid_spacing_m
        Chain grid [m].
    chain_passes
        ``line`` (default): every run given, over its whole length: the
        survey wherever it lies (windows of at most ``survey_window_m``)
        and the passes' consistency on blocks of common track
        (:mod:`trackcal.workflows.line_calibration`); ``all``: every run on
        the stretch alone, shared, with a position offset per pass
        (:func:`trackcal.calib.pooling.pooled`);
        ``first``: the first run on the stretch (the paper's way). Passes
        at other speeds separate the sensor's corners in Hz from the
        track's wavelengths. Later runs without trolley.csv are compared
        with the first run's survey.
    priors_file
        Priors where ``priors`` gives none (sensor variant): ``datasheet``
        (the paper's accelerometer, ``data/sensors/pcb_354c02_datasheet.yaml``),
        a file of that form, or ``none``.
    gain_by
        ``misfit`` (default): the least-squares gain as fitted;
        ``amplitude``: the sensor variant's gain is set, after the fit, so
        that the model's band amplitude on the survey is the survey's (a
        least-squares gain shrinks by the fit's correlation; on the
        independent line this widened the spread of the D2 amplitude over
        stretches, so it is not the default).
    survey_window_m
        ``line``: longest window of survey with one mean speed [m].
    consistency_weight
        ``line``: a pass's metre of common track against a metre of survey.
    block_length_m
        ``line``: length of a block of common track [m].
    defect_threshold_sd
        ``line``: the survey's clear defects (band-passed beyond this many robust standard deviations on either rail)
        and 15 m on each side are left out of the misfit (:func:`trackcal.calib.windows.survey_defects`); 0 keeps them.
    check_band_resolved
        The stretch must be at least as long as the band's longest
        wavelength (:func:`trackcal.workflows.checks.check_stretch_resolves_band`);
        a sweep that studies short stretches turns it off.
    progress
        Show a progress bar on stderr.
    command
        Command line, for the provenance.
    provenance
        More provenance entries of the parameter set (e.g. a sweep's case id).
    """

    rails: tuple[str, ...] = RAILS
    variant: str | None = None
    free: tuple[str, ...] | None = None
    fit_offset: bool | None = None
    band_m: tuple[float, float] = (3.0, 70.0)
    context_m: float = 100.0
    smoothing_width_rad_per_m: float | None = 0.02
    initial: Mapping[str, float] | None = None
    bounds: Mapping[str, tuple[float, float]] | None = None
    priors: Mapping[str, Any] | None = None
    search: SearchOptions = field(default_factory=SearchOptions)
    holdout_fraction: float = 0.2
    validation_windows_m: tuple[tuple[float, float], ...] = ()
    identifiability: bool = True
    delay_s: float | None = None
    delay_prior_s: float = 0.0
    bias_prior_m: float | None = None
    timing_window_m: float = 50.0
    timing_band_m: tuple[float, float] = (3.0, 25.0)
    max_delay_standard_error_s: float = 0.05
    antenna_from_axle1_m: float | None = None
    grid_spacing_m: float = 0.25
    chain_passes: str = "line"
    priors_file: str | None = "datasheet"
    gain_by: str = "misfit"
    survey_window_m: float = 400.0
    consistency_weight: float = 1.0
    block_length_m: float = 300.0
    defect_threshold_sd: float = 5.0
    check_band_resolved: bool = True
    progress: bool = True
    command: str | None = None
    provenance: Mapping[str, Any] | None = None

    @classmethod
    def from_keywords(cls, **keywords: Any) -> "CalibrationOptions":
        """Options from keywords; an unknown one is an error that suggests the right name.

        Parameters
        ----------
        **keywords
            Fields of :class:`CalibrationOptions` by name (the search's as ``search=SearchOptions(...)``).

        Returns
        -------
        CalibrationOptions
            The options; :class:`trackcal.errors.ConfigError` for an unknown keyword, naming the closest field, or,
            for a field of :class:`~trackcal.calib.optimise.SearchOptions` (``seed``, ``trials``, ...), saying to give
            it inside ``search``.
        """
        known = tuple(f.name for f in fields(cls))
        search_fields = tuple(f.name for f in fields(SearchOptions))
        for name in keywords:
            if name in known:
                continue
            if name in search_fields:
                raise ConfigError(f"{name!r} is a search option: give it as search=SearchOptions({name}=...)")
            raise ConfigError(unknown_name_message(name, known, "calibration option"))
        for name in ("rails", "free", "validation_windows_m"):
            if keywords.get(name) is not None:
                keywords[name] = tuple(
                    tuple(item) if name == "validation_windows_m" else item for item in keywords[name]
                )
        return cls(**keywords)
