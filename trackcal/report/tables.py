"""The validation's tables for the report: agreement per band, track quality per segment, defects (km+m mileposts)."""

from __future__ import annotations

from typing import Any

from trackcal.model.milepost import format_milepost
from trackcal.validation.result import ValidationResult

__all__ = ["agreement_rows", "track_quality_rows", "defect_rows"]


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
    for status, defects, column in (("missed", result.defects.missed, trolley), ("invented", result.defects.invented, inertial)):
        for d in defects:
            row = {"rail": str(d.rail), "kind": str(d.kind), "status": status, trolley: None, inertial: None, "distance [m]": None}
            row[column] = format_milepost(float(d.peak_milepost_m), 1)
            rows.append(row)
    return rows
