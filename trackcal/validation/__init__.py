"""Comparison of an inertial profile with the trolley survey: the figures that
say whether the profile can be trusted and where the track must be repaired.

Everything here is a pure function of arrays (no file I/O, no plotting, no
formatting: the report's tables are :mod:`trackcal.report.tables`); the
result dataclasses serialise to the documented JSON of ``metrics.json``
(:meth:`trackcal.validation.result.ValidationResult.to_json_dict`, fields
described in ``docs/metrics.md``).

Modules
-------
:mod:`~trackcal.validation.statistics`
    r, RMSE, maximum error, Bland-Altman, lag, effective n, the t-test.
:mod:`~trackcal.validation.comparison`
    One rail over a window: agreement per band, track quality per segment.
:mod:`~trackcal.validation.defects`
    Defect location: found against surveyed defects.
:mod:`~trackcal.validation.overlap`
    Window against calibration stretch.
:mod:`~trackcal.validation.result`
    Everything for a run and its JSON.

What is computed, per rail, over a validation window:

- the paper's Student t-test on the means (``scipy.stats.ttest_ind``, equal
  variances) with its assumptions checked: normality (Shapiro-Wilk on a
  decorrelated subsample), equal variances (Levene, median-centred), and
  independence, which track profiles violate: neighbouring samples of a
  profile dominated by 30-50 m wavelengths are nearly equal. The effective
  sample size from the autocorrelation is reported and the t-test repeated
  with it, beside the naive p-value, plus a paired test of the mean
  difference (the bias), which is what the question "are the means equal"
  really asks of two measurements of the same rail;
- agreement figures for the unfiltered profiles and in each EN 13848 band
  (D1 3-25 m, D2 25-70 m, D3 70-150 m, D1+D2; both signals through
  :func:`trackcal.model.bands.bandpass`): Pearson r, RMSE, maximum absolute error,
  standard deviations and their ratio, Bland-Altman bias and 95 % limits of
  agreement, and the lag of maximum cross-correlation;
- track quality: the standard deviation of the D1 longitudinal level per
  200 m segment (EN 13848-6 style), inertial against trolley.

Defect location (:func:`~trackcal.validation.defects.match_defects`) pairs the NRV defects found by each
method by optimal assignment, and :func:`~trackcal.validation.overlap.check_overlap` guards against
judging on the stretch that was used to calibrate.

Conventions
-----------
- Differences are always ``inertial - trolley`` [mm].
- Lag: ``lag_m > 0`` means the inertial profile lies *ahead* of the trolley
  profile in the direction of increasing milepost: a feature at milepost s
  in the trolley profile appears at s + lag_m in the inertial profile,
  ``inertial(s) ~ trolley(s - lag_m)``. Shifting the inertial profile by
  ``-lag_m`` (evaluating it at ``s + lag_m``) aligns the two.

References
----------
.. [1] Real et al., Journal of Vibroengineering, section 6 (t-test p =
   0.9992; defects located within 6 m over 1500 m, 0.4 %).
.. [2] EN 13848-1:2019 (wavelength ranges D1, D2, D3); EN 13848-6:2014
   (standard deviation of longitudinal level per 200 m).
.. [3] Bland, J. M., Altman, D. G. (1986), Statistical methods for assessing
   agreement between two methods of clinical measurement, Lancet 327,
   307-310.
.. [4] Bretherton, C. S., Widmann, M., Dymnikov, V. P., Wallace, J. M.,
   Blade, I. (1999), The effective number of spatial degrees of freedom of a
   time-varying field, J. Climate 12, 1990-2009; Zwiers, F. W., von Storch,
   H. (1995), Taking serial correlation into account in tests of the mean,
   J. Climate 8, 336-351 (``n_eff = n / (1 + 2 sum_k (1 - k/n) rho_k)``).
"""
