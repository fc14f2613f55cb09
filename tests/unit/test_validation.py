"""Validation metrics against values computed by hand or known analytically."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import stats

from trackcal.model.bands import EN13848_BANDS
from trackcal.errors import TrackcalError
from trackcal.validation.comparison import compare_profiles, track_quality_sd
from trackcal.validation.defects import match_defects
from trackcal.report.tables import agreement_rows, defect_rows, track_quality_rows
from trackcal.validation.overlap import OverlapError, check_overlap
from trackcal.validation.result import JSON_FORMAT, ValidationResult
from trackcal.validation.statistics import (
    bland_altman,
    cross_correlation_lag,
    effective_sample_size,
    max_abs_error,
    mean_test,
    pearson_r,
    rmse,
)

DOCS = Path(__file__).resolve().parents[2] / "docs" / "metrics.md"


def band_limited_profile(milepost_m: np.ndarray, shift_m: float = 0.0, seed: int = 7) -> np.ndarray:
    """Sum of sinusoids of 5-60 m wavelength, evaluated at ``milepost - shift``: a shifted copy is exact."""
    rng = np.random.default_rng(seed)
    wavelengths = np.geomspace(5.0, 60.0, 40)
    amplitudes = rng.normal(size=wavelengths.size) * (wavelengths / 30.0)
    phases = rng.uniform(0, 2 * np.pi, wavelengths.size)
    s = milepost_m[:, None] - shift_m
    return np.sum(amplitudes * np.cos(2 * np.pi * s / wavelengths + phases), axis=1)


# ------------------------------------------------------------------ by hand


def test_r_rmse_max_and_bland_altman_by_hand():
    a = [1.0, 2.0, 3.0, 4.0]
    b = [1.0, 3.0, 2.0, 5.0]
    # deviations a: -1.5 -0.5 0.5 1.5 (sum sq 5); b: -1.75 0.25 -0.75 2.25 (sum sq 8.75); cross 5.5
    assert pearson_r(a, b) == pytest.approx(5.5 / math.sqrt(5.0 * 8.75), rel=1e-12)
    assert pearson_r(a, b) == pytest.approx(0.8315218, abs=1e-7)
    # d = a - b = 0, -1, 1, -1
    assert rmse(a, b) == pytest.approx(math.sqrt(0.75), rel=1e-12)
    # exact: |a - b| of small integers, exact in binary
    assert max_abs_error(a, b) == 1.0
    limits = bland_altman(a, b)
    assert limits.bias == pytest.approx(-0.25, rel=1e-12)
    # deviations from the bias 0.25 -0.75 1.25 -0.75, sum sq 2.75, / (n - 1) = 0.916667
    assert limits.sd == pytest.approx(math.sqrt(2.75 / 3.0), rel=1e-12)
    assert limits.lower == pytest.approx(-0.25 - 1.96 * 0.9574271, abs=1e-6)
    assert limits.upper == pytest.approx(-0.25 + 1.96 * 0.9574271, abs=1e-6)


def test_constant_series_give_nan_correlation_without_warning():
    assert math.isnan(pearson_r([1.0, 1.0, 1.0], [1.0, 2.0, 3.0]))


@pytest.mark.parametrize("bad", [[1.0, float("nan"), 2.0], [1.0, float("inf"), 2.0]])
def test_non_finite_input_is_rejected(bad):
    with pytest.raises(ValueError, match="NaN or infinite"):
        rmse(bad, [1.0, 2.0, 3.0])


def test_length_mismatch_is_rejected():
    with pytest.raises(ValueError, match="differ in length"):
        pearson_r([1.0, 2.0, 3.0], [1.0, 2.0])


# ------------------------------------------------------------------ lag


@pytest.mark.parametrize("shift_m", [2.75, -1.3, 0.0])
def test_lag_of_a_shifted_copy_is_recovered(shift_m):
    spacing = 0.5
    s = np.arange(0.0, 1500.0, spacing)
    trolley = band_limited_profile(s)
    inertial = band_limited_profile(s, shift_m)  # inertial(s) = trolley(s - shift): ahead by shift
    lag = cross_correlation_lag(inertial, trolley, spacing)
    assert lag.lag_m == pytest.approx(shift_m, abs=0.05)
    assert not lag.at_search_limit
    assert lag.correlation > 0.95


def test_lag_beyond_the_search_range_is_flagged():
    spacing = 0.5
    s = np.arange(0.0, 600.0, spacing)
    # a 200 m wave shifted by 20 m: the correlation rises monotonically over +-5 m
    lag = cross_correlation_lag(
        np.cos(2 * np.pi * (s - 20.0) / 200.0), np.cos(2 * np.pi * s / 200.0), spacing, max_lag_m=5.0
    )
    assert lag.at_search_limit
    assert lag.lag_m == pytest.approx(5.0)


def test_compare_profiles_reports_the_lag_per_band():
    spacing = 0.25
    s = 38000.0 + np.arange(0.0, 1500.0, spacing)
    trolley = band_limited_profile(s)
    comparison = compare_profiles(s, band_limited_profile(s, 2.75), trolley, rail="right", spacing_m=spacing)
    assert comparison.agreement["D1+D2"].lag_m == pytest.approx(2.75, abs=0.05)
    assert comparison.agreement["D2"].lag_m == pytest.approx(2.75, abs=0.05)


# ------------------------------------------------------------------ bands


def test_identical_and_scaled_profiles_in_every_band():
    spacing = 0.5
    s = np.arange(0.0, 1000.0, spacing)
    rng = np.random.default_rng(3)
    trolley = np.cumsum(rng.normal(size=s.size))  # broadband: content in every band
    same = compare_profiles(s, trolley, trolley, rail="left", spacing_m=spacing)
    half = compare_profiles(s, 0.5 * trolley, trolley, rail="left", spacing_m=spacing)
    assert set(same.agreement) == {"raw", "D1", "D2", "D3", "D1+D2"}
    for name in same.agreement:
        assert same.agreement[name].pearson_r == pytest.approx(1.0, abs=1e-12)
        assert same.agreement[name].rmse_mm == pytest.approx(0.0, abs=1e-12)
        assert same.agreement[name].lag_m == pytest.approx(0.0, abs=1e-9)
        # the band-pass is linear, so halving the input halves every band
        assert half.agreement[name].sd_ratio == pytest.approx(0.5, rel=1e-12)
        assert half.agreement[name].pearson_r == pytest.approx(1.0, abs=1e-12)


def test_a_sinusoid_counts_only_in_its_band():
    spacing = 0.5
    s = np.arange(0.0, 1200.0, spacing)
    trolley = np.zeros_like(s)
    inertial = 2.0 * np.cos(2 * np.pi * s / 40.0)  # 40 m: D2, 30 whole periods
    comparison = compare_profiles(s, inertial, trolley, rail="left", spacing_m=spacing)
    # RMSE of a cosine of amplitude 2 over whole periods: 2 / sqrt(2)
    assert comparison.agreement["D2"].rmse_mm == pytest.approx(math.sqrt(2.0), rel=1e-3)
    assert comparison.agreement["D1+D2"].rmse_mm == pytest.approx(math.sqrt(2.0), rel=1e-3)
    assert comparison.agreement["D1"].rmse_mm < 0.02
    assert comparison.agreement["D3"].rmse_mm < 0.02


# ------------------------------------------------------------------ track quality


def test_sd_per_200_m_by_hand_without_filter():
    spacing = 0.5
    s = 1000.0 + np.arange(0.0, 600.0, spacing)  # three full segments of 400 samples
    sign = np.where(np.arange(s.size) % 2 == 0, 1.0, -1.0)
    amplitude = np.repeat([1.0, 2.0, 3.0], 400)
    inertial = 5.0 + amplitude * sign  # SD (ddof 0) of +-A about any offset is A
    trolley = -1.0 + 0.5 * sign
    segments = track_quality_sd(s, inertial, trolley, spacing, wavelength_band=None)
    assert [(q.start_m, q.end_m, q.sample_count) for q in segments] == [
        (1000.0, 1200.0, 400),
        (1200.0, 1400.0, 400),
        (1400.0, 1600.0, 400),
    ]
    assert [q.sd_inertial_mm for q in segments] == pytest.approx([1.0, 2.0, 3.0], rel=1e-12)
    assert [q.sd_trolley_mm for q in segments] == pytest.approx([0.5, 0.5, 0.5], rel=1e-12)
    assert [q.difference_mm for q in segments] == pytest.approx([0.5, 1.5, 2.5], rel=1e-12)


def test_sd_per_200_m_partial_last_segment():
    spacing = 0.5
    s = np.arange(0.0, 500.0, spacing)  # 200 + 200 + 100 m
    profile = np.where(np.arange(s.size) % 2 == 0, 1.0, -1.0)
    kept = track_quality_sd(s, profile, profile, spacing, wavelength_band=None)
    assert [(q.start_m, q.sample_count) for q in kept] == [(0.0, 400), (200.0, 400), (400.0, 200)]
    dropped = track_quality_sd(s, profile, profile, spacing, wavelength_band=None, min_segment_fraction=0.6)
    assert len(dropped) == 2


def test_sd_per_200_m_of_d1_ignores_long_waves():
    spacing = 0.25
    s = np.arange(0.0, 1000.0, spacing)
    short = 3.0 * np.cos(2 * np.pi * s / 10.0)  # D1
    long = 8.0 * np.cos(2 * np.pi * s / 100.0)  # D3: not in D1
    segments = track_quality_sd(s, short + long, short, spacing)
    assert len(segments) == 5
    for q in segments:
        # SD of a cosine of amplitude 3 over whole periods: 3 / sqrt(2)
        assert q.sd_inertial_mm == pytest.approx(3.0 / math.sqrt(2.0), rel=0.01)
        assert q.difference_mm == pytest.approx(0.0, abs=0.01)


# ------------------------------------------------------------------ t-test


def test_t_test_matches_the_textbook_formula_for_iid_data():
    rng = np.random.default_rng(11)
    x = rng.normal(0.3, 1.0, 400)
    y = rng.normal(0.0, 1.0, 400)
    result = mean_test(x, y)
    pooled = (399 * x.var(ddof=1) + 399 * y.var(ddof=1)) / 798
    t = (x.mean() - y.mean()) / math.sqrt(pooled * (2 / 400))
    assert result.t_statistic == pytest.approx(t, rel=1e-10)
    assert result.p_value == pytest.approx(2 * stats.t.sf(abs(t), 798), rel=1e-8)
    # independent samples: the effective sample size is (close to) n, and so is the p-value
    assert result.effective_sample_size_inertial > 0.85 * 400
    assert result.effective_sample_size_trolley > 0.85 * 400
    assert result.p_value_effective == pytest.approx(result.p_value, rel=0.5, abs=1e-4)
    assert result.normality_subsample_stride == 1
    assert result.shapiro_p_inertial > 0.01 and result.levene_p > 0.01


def ar1(coefficient: float, n: int, rng: np.random.Generator) -> np.ndarray:
    noise = rng.normal(size=n)
    out = np.empty(n)
    out[0] = noise[0] / math.sqrt(1 - coefficient**2)
    for i in range(1, n):
        out[i] = coefficient * out[i - 1] + noise[i]
    return out


def test_effective_sample_size_of_ar1_matches_bretherton():
    rng = np.random.default_rng(5)
    n, phi = 20000, 0.9
    series = ar1(phi, n, rng)
    expected = n * (1 - phi) / (1 + phi)  # Bretherton et al. 1999, eq. 30
    assert effective_sample_size(series) == pytest.approx(expected, rel=0.2)


def test_effective_t_test_is_more_cautious_for_autocorrelated_data():
    rng = np.random.default_rng(8)
    n = 3000
    x = ar1(0.95, n, rng) + 0.5
    y = ar1(0.95, n, rng)
    result = mean_test(x, y)
    assert result.effective_sample_size_inertial < n / 10
    assert result.effective_sample_size_trolley < n / 10
    assert result.p_value_effective > result.p_value
    assert result.normality_subsample_stride > 10
    assert any("autocorrelated" in note for note in result.assumption_warnings())


def test_shapiro_rejects_a_clearly_non_normal_profile():
    rng = np.random.default_rng(2)
    x = rng.uniform(-1, 1, 2000) ** 3  # iid, heavy-centred, far from normal
    result = mean_test(x, rng.normal(size=2000))
    assert result.shapiro_p_inertial < 1e-3
    assert any("normality of the inertial" in note for note in result.assumption_warnings())


# ------------------------------------------------------------------ defects


def defect(rail: str, kind: str, peak: float, half_width: float = 2.0, value: float = 8.0):
    return SimpleNamespace(
        rail=rail, kind=kind, start_m=peak - half_width, end_m=peak + half_width, peak_milepost_m=peak, value_mm=value
    )


def test_defect_matching_exact():
    reference = [defect("left", "variation", 100.0), defect("right", "difference", 500.0)]
    found = [defect("right", "difference", 500.0), defect("left", "variation", 100.0)]
    result = match_defects(found, reference, window_length_m=1500.0)
    assert len(result.pairs) == 2 and not result.missed and not result.invented
    # exact: zero by construction (no defect lies outside the window)
    assert result.largest_distance_m == 0.0
    # exact: zero by construction (no defect lies outside the window)
    assert result.largest_share_of_window == 0.0


def test_defect_matching_shifted_gives_distance_and_share():
    reference = [defect("left", "variation", 100.0), defect("left", "variation", 700.0)]
    found = [defect("left", "variation", 104.0), defect("left", "variation", 694.0)]
    result = match_defects(found, reference, max_distance_m=10.0, window_length_m=1500.0)
    assert sorted(pair.distance_m for pair in result.pairs) == pytest.approx([-6.0, 4.0])
    assert result.largest_distance_m == pytest.approx(6.0)
    assert result.largest_share_of_window == pytest.approx(0.004)  # the paper's 6 m in 1500 m


def test_defect_matching_missed_and_invented():
    reference = [defect("left", "variation", 100.0), defect("left", "variation", 400.0)]
    found = [
        defect("left", "variation", 101.0),
        defect("left", "variation", 900.0),
        defect("right", "variation", 400.0),
    ]
    result = match_defects(found, reference, max_distance_m=10.0)
    assert [(p.found.peak_milepost_m, p.reference.peak_milepost_m) for p in result.pairs] == [(101.0, 100.0)]
    assert [d.peak_milepost_m for d in result.missed] == [400.0]  # the right-rail one is another rail
    assert sorted((d.rail, d.peak_milepost_m) for d in result.invented) == [("left", 900.0), ("right", 400.0)]
    assert (result.found_count, result.reference_count) == (3, 2)
    left = result.for_rail("left")
    assert (len(left.pairs), len(left.missed), len(left.invented)) == (1, 1, 1)


def test_defect_matching_needs_the_same_kind():
    result = match_defects([defect("left", "difference", 100.0)], [defect("left", "variation", 100.0)])
    assert not result.pairs and len(result.missed) == 1 and len(result.invented) == 1


def test_defect_matching_is_optimal_not_greedy():
    # greedy nearest-first pairs 103 with 104 and leaves 107.5 without a partner within 5 m;
    # the optimal assignment pairs 103-100 and 107.5-104
    reference = [defect("left", "variation", 100.0), defect("left", "variation", 104.0)]
    found = [defect("left", "variation", 103.0), defect("left", "variation", 107.5)]
    result = match_defects(found, reference, max_distance_m=5.0)
    assert sorted((p.found.peak_milepost_m, p.reference.peak_milepost_m) for p in result.pairs) == [
        (103.0, 100.0),
        (107.5, 104.0),
    ]
    assert result.largest_distance_m == pytest.approx(3.5)


def test_defect_matching_rejects_objects_without_the_fields():
    with pytest.raises(TypeError, match="no attribute 'start_m'"):
        match_defects([SimpleNamespace(rail="left", kind="variation")], [])


# ------------------------------------------------------------------ overlap


def test_overlap_is_an_error_unless_allowed():
    with pytest.raises(OverlapError, match="overlaps the calibration stretch") as raised:
        check_overlap((38000.0, 39500.0), (39400.0, 39556.5))
    assert isinstance(raised.value, TrackcalError)
    allowed = check_overlap((38000.0, 39500.0), (39400.0, 39556.5), allow=True)
    assert allowed.overlaps and allowed.allowed and allowed.overlap_m == pytest.approx(100.0)
    assert "WARNING" in allowed.message()
    touching = check_overlap((38000.0, 39500.0), (39500.0, 39656.5))
    # exact: touching intervals overlap by end - start of equal numbers, exactly zero
    assert not touching.overlaps and touching.overlap_m == 0.0
    assert not check_overlap((0.0, 10.0), None).overlaps


def test_bad_interval_is_rejected():
    with pytest.raises(ValueError, match="start < end"):
        check_overlap((10.0, 5.0), None)


# ------------------------------------------------------------------ the whole result


def json_keys(value, prefix=""):
    if isinstance(value, dict):
        for key, item in value.items():
            yield key
            yield from json_keys(item)
    elif isinstance(value, list):
        for item in value:
            yield from json_keys(item)


def small_result(allow_overlap: bool = False) -> ValidationResult:
    spacing = 0.5
    s = 38000.0 + np.arange(0.0, 800.0, spacing)
    rails = {}
    for rail, seed in (("left", 1), ("right", 2)):
        trolley = band_limited_profile(s, seed=seed)
        inertial = band_limited_profile(s, 1.0, seed=seed) + np.random.default_rng(seed).normal(0, 0.1, s.size)
        rails[rail] = compare_profiles(s, inertial, trolley, rail=rail, spacing_m=spacing)
    reference = [defect("left", "variation", 38100.0), defect("right", "difference", 38500.0)]
    found = [defect("left", "variation", 38103.0)]
    stretch = (38700.0, 38856.5) if allow_overlap else (39000.0, 39156.5)
    return ValidationResult(
        rails,
        match_defects(found, reference, window_length_m=800.0),
        check_overlap((38000.0, 38800.0), stretch, allow=allow_overlap),
        {"run": "synthetic", "seed": 1},
    )


def test_result_serialises_to_strict_json_with_documented_fields():
    result = small_result()
    document = result.to_json_dict()
    text = json.dumps(document, allow_nan=False)
    assert json.loads(text)["format"] == JSON_FORMAT
    documented = DOCS.read_text(encoding="utf-8")
    undocumented = sorted(
        {
            key
            for key in json_keys(document)
            if f"`{key}`" not in documented
            and key not in document["headline"]
            and key not in document["rails"]
            and key not in document["rails"]["left"]["agreement"]
            and key not in document["provenance"]
        }
    )
    assert undocumented == []
    for field_name in ("mean_test", "agreement", "track_quality", "warnings"):
        assert field_name in document["rails"]["left"]


def test_headline_holds_the_quoted_figures():
    result = small_result()
    headline = result.headline()
    for rail in ("left", "right"):
        assert headline[f"{rail}: t-test p (paper)"] == result.rails[rail].mean_test.p_value
        for band in ("D1", "D2", "D3", "D1+D2"):
            assert headline[f"{rail}: r {band}"] == result.rails[rail].agreement[band].pearson_r
            assert headline[f"{rail}: RMSE {band} [mm]"] == result.rails[rail].agreement[band].rmse_mm
    assert headline["largest defect location error [m]"] == pytest.approx(3.0)
    assert headline["largest defect location error [% of window]"] == pytest.approx(100 * 3.0 / 800.0)
    assert (headline["defects found (inertial)"], headline["defects in trolley survey"]) == (1, 2)
    assert (headline["defects matched"], headline["defects missed"], headline["defects invented"]) == (1, 1, 0)
    assert headline["window overlaps calibration stretch"] == "no"
    assert all(
        re.search(r"\[(mm|m|% of window)\]$", label) for label in headline if "RMSE" in label or "error" in label
    )


def test_an_allowed_overlap_is_stated():
    result = small_result(allow_overlap=True)
    assert result.headline()["window overlaps calibration stretch"].startswith("yes, 100.0 m")
    assert result.warnings()[0].startswith("WARNING")
    assert result.to_json_dict()["overlap"]["allowed"] is True


def test_tables_for_the_report():
    result = small_result()
    assert len(agreement_rows(result)) == 2 * 5
    assert len(track_quality_rows(result)) == 2 * 4
    statuses = sorted(row["status"] for row in defect_rows(result))
    assert statuses == ["matched", "missed"]


def test_compare_profiles_rejects_a_non_uniform_grid():
    s = np.arange(0.0, 100.0, 0.5)
    s[50] += 0.1
    with pytest.raises(ValueError, match="uniform"):
        compare_profiles(s, np.sin(s), np.sin(s), rail="left", spacing_m=0.5)


def test_compare_profiles_takes_other_bands():
    s = np.arange(0.0, 400.0, 0.5)
    comparison = compare_profiles(
        s, np.sin(s), np.sin(s), rail="left", spacing_m=0.5, bands={"D1": EN13848_BANDS["D1"]}
    )
    assert set(comparison.agreement) == {"raw", "D1"}
