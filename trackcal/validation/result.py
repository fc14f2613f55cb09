"""All validation figures of a run and their documented JSON (``metrics.json``, ``docs/metrics.md``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from trackcal.validation.comparison import ProfileComparison
from trackcal.validation.defects import DefectMatching
from trackcal.validation.overlap import OverlapCheck
from trackcal.validation.statistics import finite_or_none

__all__ = ["JSON_FORMAT", "ValidationResult"]


JSON_FORMAT = "trackcal-metrics/1"
"""Value of the ``format`` field of :meth:`ValidationResult.to_json_dict`."""


@dataclass
class ValidationResult:
    """All validation figures of a run, per rail, and their JSON form.

    Attributes
    ----------
    rails
        :class:`ProfileComparison` per rail name.
    defects
        :class:`DefectMatching` over both rails, or None if not assessed.
    overlap
        :class:`OverlapCheck` of window against calibration stretch, or None.
    provenance
        Free JSON-serialisable facts: run name, parameter file, seed,
        versions, command line.

    Notes
    -----
    The JSON of :meth:`to_json_dict`, written as ``metrics.json``:

    format
        ``"trackcal-metrics/1"``.
    headline
        :meth:`headline`: flat ``{label: value}`` of the figures quoted first.
    window_m
        ``[start, end]`` of the validation window [m].
    overlap
        :meth:`OverlapCheck.to_json_dict`: window_m, calibration_stretch_m,
        overlap_m, overlaps, allowed.
    rails
        Per rail: rail, start_m, end_m, spacing_m, sample_count;
        ``mean_test`` (fields of :class:`MeanTest`); ``agreement`` keyed by
        band (raw, D1, D2, D3, D1+D2; fields of :class:`AgreementStatistics`);
        ``track_quality`` (list of :class:`SegmentQuality`); ``warnings``.
    defects
        found_count, reference_count, matched_count, missed_count,
        invented_count, max_distance_m, window_length_m, largest_distance_m,
        largest_share_of_window, pairs (rail, kind, distance_m, found,
        reference), missed, invented (defects as rail, kind, start_m, end_m,
        peak_milepost_m, value_mm and limit_mm where known); or null.
    warnings
        All warnings, each prefixed by its rail.
    provenance
        As given.

    Non-finite numbers are written as ``null``. Full description:
    ``docs/metrics.md``.
    """

    rails: dict[str, ProfileComparison]
    defects: DefectMatching | None = None
    overlap: OverlapCheck | None = None
    provenance: dict[str, Any] = field(default_factory=dict)

    HEADLINE_BANDS = ("D1", "D2", "D3", "D1+D2")

    @property
    def window_m(self) -> tuple[float, float]:
        """Common extent of the rails' windows [m]."""
        if self.overlap is not None:
            return self.overlap.window_m
        starts = [c.start_m for c in self.rails.values()]
        ends = [c.end_m for c in self.rails.values()]
        return (min(starts), max(ends))

    def warnings(self) -> list[str]:
        """Every warning, each prefixed by its rail; the overlap first if allowed.

        Returns
        -------
        list of str
            The overlap's warning (if the window overlaps the stretch), then each rail's warnings in rail order.
        """
        notes = []
        if self.overlap is not None and self.overlap.overlaps:
            notes.append(self.overlap.message())
        for rail, comparison in self.rails.items():
            notes.extend(f"{rail} rail: {note}" for note in comparison.warnings)
        return notes

    def headline(self) -> dict[str, Any]:
        """The figures to quote first, as a flat ``{label: value}`` (units in labels).

        Per rail: the paper's t-test p, the same with n_eff, and Pearson r
        and RMSE [mm] in D1, D2, D3 and D1+D2; then the defect figures:
        largest location error [m] and as % of the window, defects found by
        the inertial method, in the trolley survey, matched, missed and
        invented; and whether the window overlaps the calibration stretch.

        Returns
        -------
        dict of str to object
            Label (with its unit) -> number, or text for the overlap; in the order above.
        """
        out: dict[str, Any] = {}
        for rail, comparison in self.rails.items():
            out[f"{rail}: t-test p (paper)"] = comparison.mean_test.p_value
            out[f"{rail}: t-test p (effective n)"] = comparison.mean_test.p_value_effective
            for name in self.HEADLINE_BANDS:
                if name in comparison.agreement:
                    stats = comparison.agreement[name]
                    out[f"{rail}: r {name}"] = stats.pearson_r
                    out[f"{rail}: RMSE {name} [mm]"] = stats.rmse_mm
        if self.defects is not None:
            d = self.defects
            out["largest defect location error [m]"] = d.largest_distance_m
            out["largest defect location error [% of window]"] = 100.0 * d.largest_share_of_window
            out["defects found (inertial)"] = d.found_count
            out["defects in trolley survey"] = d.reference_count
            out["defects matched"] = len(d.pairs)
            out["defects missed"] = len(d.missed)
            out["defects invented"] = len(d.invented)
        if self.overlap is not None and self.overlap.calibration_stretch_m is not None:
            out["window overlaps calibration stretch"] = (
                f"yes, {self.overlap.overlap_m:.1f} m (allowed by the user)" if self.overlap.overlaps else "no"
            )
        return out

    def to_json_dict(self) -> dict[str, Any]:
        """The documented JSON of ``metrics.json`` (see the class docstring).

        Returns
        -------
        dict of str to object
            ``format``, ``headline``, ``window_m``, ``overlap``, ``rails``, ``defects``, ``warnings`` and
            ``provenance``; non-finite numbers as ``None``.
        """
        return {
            "format": JSON_FORMAT,
            "headline": {
                label: (value if isinstance(value, str) else finite_or_none(value))
                for label, value in self.headline().items()
            },
            "window_m": [float(v) for v in self.window_m],
            "overlap": None if self.overlap is None else self.overlap.to_json_dict(),
            "rails": {rail: comparison.to_json_dict() for rail, comparison in self.rails.items()},
            "defects": None if self.defects is None else self.defects.to_json_dict(),
            "warnings": self.warnings(),
            "provenance": dict(self.provenance),
        }
