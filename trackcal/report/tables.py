"""The validation's tables for the report: agreement per band, track quality per segment, defects (km+m mileposts)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from trackcal.model.milepost import format_milepost
from trackcal.validation.result import ValidationResult

__all__ = [
    "agreement_rows",
    "track_quality_rows",
    "defect_rows",
    "headline_values",
    "headline_table",
    "verdict",
    "Criterion",
    "VERDICT_CRITERIA",
    "identifiability_rows",
]


def agreement_rows(result: ValidationResult) -> list[dict[str, Any]]:
    """One row per rail and band (for report tables)."""
    rows = []
    for rail, comparison in result.rails.items():
        for stats in comparison.agreement.values():
            rows.append(
                {
                    "rail": rail,
                    "band": stats.band,
                    "r": stats.pearson_r,
                    "RMSE [mm]": stats.rmse_mm,
                    "max |error| [mm]": stats.max_abs_error_mm,
                    "SD ratio": stats.sd_ratio,
                    "bias [mm]": stats.bias_mm,
                    "LoA [mm]": f"{stats.loa_lower_mm:.2f} / {stats.loa_upper_mm:.2f}",
                    "lag [m]": stats.lag_m,
                }
            )
    return rows


def track_quality_rows(result: ValidationResult) -> list[dict[str, Any]]:
    """One row per rail and segment (for report tables)."""
    return [
        {
            "rail": rail,
            "segment [km+m]": f"{format_milepost(s.start_m)} - {format_milepost(s.end_m)}",
            "SD inertial [mm]": s.sd_inertial_mm,
            "SD trolley [mm]": s.sd_trolley_mm,
            "difference [mm]": s.difference_mm,
        }
        for rail, comparison in result.rails.items()
        for s in comparison.track_quality
    ]


def defect_rows(result: ValidationResult) -> list[dict[str, Any]]:
    """One row per matched pair, missed and invented defect (for report tables)."""
    if result.defects is None:
        return []
    trolley, inertial = "trolley peak [km+m]", "inertial peak [km+m]"
    rows = [
        {
            "rail": p.rail,
            "kind": p.kind,
            "status": "matched",
            trolley: format_milepost(float(p.reference.peak_milepost_m), 1),
            inertial: format_milepost(float(p.found.peak_milepost_m), 1),
            "distance [m]": p.distance_m,
        }
        for p in result.defects.pairs
    ]
    for status, defects, column in (
        ("missed", result.defects.missed, trolley),
        ("invented", result.defects.invented, inertial),
    ):
        for d in defects:
            row = {
                "rail": str(d.rail),
                "kind": str(d.kind),
                "status": status,
                trolley: None,
                inertial: None,
                "distance [m]": None,
            }
            row[column] = format_milepost(float(d.peak_milepost_m), 1)
            rows.append(row)
    return rows


@dataclass(frozen=True)
class Criterion:
    """One stated criterion of the verdict:
    ``measure`` (a row of :func:`headline_table`) compared with ``threshold``."""

    measure: str
    at_least: bool
    threshold: float
    source: str


# The service targets of trackcal's line-map work (docs/line-map.md, "Measured": issue 9) per rail, and the paper's
# defect location (6 m in a 1500 m window, Real et al. section 6) for the largest location error.
VERDICT_CRITERIA = (
    Criterion("r D1+D2", True, 0.97, "trackcal service target (docs/line-map.md)"),
    Criterion("RMSE D1+D2 [mm]", False, 0.8, "trackcal service target (docs/line-map.md)"),
    Criterion("r D1", True, 0.93, "trackcal service target (docs/line-map.md)"),
    Criterion("largest defect location error [m]", False, 6.0, "the paper: 6 m in 1500 m"),
)


def _p_text(value: float) -> str:
    if not math.isfinite(value):
        return "-"
    return "< 0.001" if value < 0.001 else f"{value:.3f}"


def headline_values(result: ValidationResult) -> dict[str, dict[str, float]]:
    """``measure -> rail -> value``: r and RMSE per band, the t-tests,
    the defects per rail and their largest location error."""
    out: dict[str, dict[str, float]] = {}
    for band in result.HEADLINE_BANDS:
        out[f"r {band}"] = {
            rail: c.agreement[band].pearson_r for rail, c in result.rails.items() if band in c.agreement
        }
    for band in result.HEADLINE_BANDS:
        out[f"RMSE {band} [mm]"] = {
            rail: c.agreement[band].rmse_mm for rail, c in result.rails.items() if band in c.agreement
        }
    out["t-test p (paper)"] = {rail: c.mean_test.p_value for rail, c in result.rails.items()}
    out["t-test p (effective n)"] = {rail: c.mean_test.p_value_effective for rail, c in result.rails.items()}
    if result.defects is not None:
        per_rail = {rail: result.defects.for_rail(rail) for rail in result.rails}
        out["defects found (inertial)"] = {rail: m.found_count for rail, m in per_rail.items()}
        out["defects in trolley survey"] = {rail: m.reference_count for rail, m in per_rail.items()}
        out["defects matched"] = {rail: len(m.pairs) for rail, m in per_rail.items()}
        out["defects missed"] = {rail: len(m.missed) for rail, m in per_rail.items()}
        out["defects invented"] = {rail: len(m.invented) for rail, m in per_rail.items()}
        out["largest defect location error [m]"] = {rail: m.largest_distance_m for rail, m in per_rail.items()}
    return out


def headline_table(result: ValidationResult) -> list[list[str]]:
    """The report's first table: one row per measure, the rails as columns, numbers rounded to what they mean."""
    rails = list(result.rails)
    rows = [["measure", *rails]]
    for measure, values in headline_values(result).items():
        cells = []
        for rail in rails:
            value = values.get(rail)
            if value is None:
                cells.append("-")
            elif measure.startswith("t-test"):
                cells.append(_p_text(float(value)))
            elif isinstance(value, (int, np.integer)):
                cells.append(str(int(value)))
            elif not math.isfinite(float(value)):
                cells.append("-")
            elif measure.startswith("r "):
                cells.append(f"{value:.3f}")
            else:
                cells.append(f"{value:.2f}")
        rows.append([measure, *cells])
    return rows


def verdict(
    result: ValidationResult, criteria: tuple[Criterion, ...] = VERDICT_CRITERIA
) -> tuple[str, list[list[str]]]:
    """The verdict sentence and its table (criterion, target, each rail: value and met or not, source)."""
    values = headline_values(result)
    rails = list(result.rails)
    rows = [["criterion", "target", *rails, "source"]]
    failed, total = [], 0
    for criterion in criteria:
        measured = values.get(criterion.measure)
        if measured is None:
            continue
        cells = []
        for rail in rails:
            value = measured.get(rail)
            if value is None or not math.isfinite(float(value)):
                cells.append("-")
                continue
            total += 1
            met = value >= criterion.threshold if criterion.at_least else value <= criterion.threshold
            decimals = 3 if criterion.measure.startswith("r ") else 2
            cells.append(f"{value:.{decimals}f} {'met' if met else 'NOT met'}")
            if not met:
                failed.append(f"{rail} {criterion.measure} {value:.{decimals}f}")
        rows.append(
            [
                criterion.measure,
                f"{'>=' if criterion.at_least else '<='} {criterion.threshold:g}",
                *cells,
                criterion.source,
            ]
        )
    if not total:
        return "no criterion could be assessed", rows
    if not failed:
        return f"PASS: all {total} criteria met on {' and '.join(rails)} rail", rows
    return f"FAIL: {len(failed)} of {total} criteria not met ({'; '.join(failed)})", rows


def identifiability_rows(reports: dict[str, Any], values: dict[str, dict[str, float]] | None = None) -> list[list[str]]:
    """Identifiability as a table: per rail and parameter its value,
    standard error (absolute and in %), the misfit a 1 %
    change costs, and the verdict.

    ``reports`` is ``rail -> trackcal.calib.identifiability.IdentifiabilityReport`` (read by attribute: ``names``,
    ``values``, ``standard_errors``, ``sensitivities_mm``, ``levels``); ``values`` optionally overrides the values.
    """
    rows = [["rail", "parameter", "value", "standard error", "standard error [%]", "misfit per 1 % [mm]", "verdict"]]
    for rail, report in reports.items():
        for name in report.names:
            value = float((values or {}).get(rail, {}).get(name, report.values.get(name, float("nan"))))
            se = float(report.standard_errors.get(name, float("nan")))
            share = 100.0 * se / abs(value) if value and math.isfinite(se) else float("nan")
            sensitivity = float(report.sensitivities_mm.get(name, float("nan")))
            rows.append(
                [
                    rail,
                    name,
                    f"{value:.4g}",
                    f"{se:.2g}" if math.isfinite(se) else "-",
                    f"{share:.1f}" if math.isfinite(share) else "-",
                    f"{sensitivity:.2g}" if math.isfinite(sensitivity) else "-",
                    report.levels.get(name, ""),
                ]
            )
    return rows
