"""Defect location: the NRV defects found by the inertial method paired with the trolley's by optimal assignment."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Protocol

import numpy as np

from trackcal.validation.statistics import finite_or_none

__all__ = ["DefectLike", "DefectPair", "DefectMatching", "match_defects"]


class DefectLike(Protocol):
    """What :func:`match_defects` needs of a defect (e.g. ``trackcal.model.defects.Defect``)."""

    rail: str
    kind: str
    start_m: float
    end_m: float
    peak_milepost_m: float
    value_mm: float


def _defect_json(defect: Any) -> dict[str, Any]:
    out = {
        "rail": str(defect.rail),
        "kind": str(defect.kind),
        "start_m": finite_or_none(defect.start_m),
        "end_m": finite_or_none(defect.end_m),
        "peak_milepost_m": finite_or_none(defect.peak_milepost_m),
        "value_mm": finite_or_none(defect.value_mm),
    }
    limit = getattr(defect, "limit_mm", None)
    if limit is not None:
        out["limit_mm"] = finite_or_none(limit)
    return out


@dataclass(frozen=True)
class DefectPair:
    """A defect found by the inertial method matched to one in the trolley survey.

    Attributes
    ----------
    found
        The inertial defect.
    reference
        The trolley defect.
    distance_m
        ``found.peak_milepost_m - reference.peak_milepost_m`` [m] (signed).
    """

    found: Any
    reference: Any
    distance_m: float

    @property
    def rail(self) -> str:
        """The rail of the pair (the reference defect's)."""
        return str(self.reference.rail)

    @property
    def kind(self) -> str:
        """The kind of defect of the pair (the reference defect's)."""
        return str(self.reference.kind)

    def to_json_dict(self) -> dict[str, Any]:
        """The pair for JSON: rail, kind, signed peak distance [m] and both defects.

        Returns
        -------
        dict of str to object
            Plain numbers (non-finite as ``None``); each defect with its span [m], peak [m], value and limit [mm].
        """
        return {
            "rail": self.rail,
            "kind": self.kind,
            "distance_m": finite_or_none(self.distance_m),
            "found": _defect_json(self.found),
            "reference": _defect_json(self.reference),
        }


@dataclass(frozen=True)
class DefectMatching:
    """Outcome of :func:`match_defects`.

    Attributes
    ----------
    pairs
        Matched pairs, sorted by rail, kind and reference peak.
    missed
        Reference (trolley) defects with no inertial counterpart.
    invented
        Inertial defects with no trolley counterpart.
    found_count, reference_count
        Defects of each method considered.
    max_distance_m
        Largest peak distance that still counts as a match [m].
    window_length_m
        Length of the window the defects come from [m], or None.
    """

    pairs: list[DefectPair]
    missed: list[Any]
    invented: list[Any]
    found_count: int
    reference_count: int
    max_distance_m: float
    window_length_m: float | None = None

    @property
    def largest_distance_m(self) -> float:
        """Largest ``|distance|`` over the pairs [m]; NaN without pairs."""
        if not self.pairs:
            return float("nan")
        return float(max(abs(pair.distance_m) for pair in self.pairs))

    @property
    def largest_share_of_window(self) -> float:
        """``largest_distance_m / window_length_m`` [-] (paper: 6 / 1500 = 0.004)."""
        if self.window_length_m is None or not self.window_length_m > 0:
            return float("nan")
        return self.largest_distance_m / self.window_length_m

    def for_rail(self, rail: str) -> "DefectMatching":
        """The part of this matching that concerns one rail.

        Parameters
        ----------
        rail : str
            The rail's name.

        Returns
        -------
        DefectMatching
            Its pairs, missed and invented defects, with the counts recomputed from them.
        """
        pairs = [pair for pair in self.pairs if pair.rail == rail]
        missed = [d for d in self.missed if str(d.rail) == rail]
        invented = [d for d in self.invented if str(d.rail) == rail]
        return DefectMatching(
            pairs,
            missed,
            invented,
            len(pairs) + len(invented),
            len(pairs) + len(missed),
            self.max_distance_m,
            self.window_length_m,
        )

    def to_json_dict(self) -> dict[str, Any]:
        """The matching for JSON: counts, distances [m], the pairs and the unmatched defects.

        Returns
        -------
        dict of str to object
            Plain numbers (non-finite as ``None``) and lists of defect dictionaries.
        """
        return {
            "found_count": self.found_count,
            "reference_count": self.reference_count,
            "matched_count": len(self.pairs),
            "missed_count": len(self.missed),
            "invented_count": len(self.invented),
            "max_distance_m": float(self.max_distance_m),
            "window_length_m": finite_or_none(self.window_length_m),
            "largest_distance_m": finite_or_none(self.largest_distance_m),
            "largest_share_of_window": finite_or_none(self.largest_share_of_window),
            "pairs": [pair.to_json_dict() for pair in self.pairs],
            "missed": [_defect_json(d) for d in self.missed],
            "invented": [_defect_json(d) for d in self.invented],
        }


def match_defects(
    found: Iterable[Any],
    reference: Iterable[Any],
    max_distance_m: float = 10.0,
    window_length_m: float | None = None,
) -> DefectMatching:
    """Pair the defects found by the inertial method with the trolley's.

    Within each (rail, kind) group, the assignment that first maximises the
    number of pairs whose peaks lie within ``max_distance_m`` and then
    minimises the sum of their peak distances is found by
    ``scipy.optimize.linear_sum_assignment`` (pairs beyond the limit cost a
    penalty larger than any sum of admissible distances, and are dropped).

    Parameters
    ----------
    found
        Inertial defects: objects with ``rail``, ``kind``, ``start_m``,
        ``end_m``, ``peak_milepost_m`` [m], ``value_mm`` [mm] (e.g.
        ``trackcal.model.defects.Defect``).
    reference
        Trolley defects, same attributes.
    max_distance_m
        Largest peak distance of a match [m].
    window_length_m
        Window length [m], for the largest error as a share of it.

    Returns
    -------
    DefectMatching
        The pairs sorted by rail, kind and reference peak, the missed and invented defects and the counts.
    """
    from scipy.optimize import linear_sum_assignment

    if not max_distance_m > 0:
        raise ValueError(f"max_distance_m must be positive, got {max_distance_m}")
    found = list(found)
    reference = list(reference)
    for name, defects in (("found", found), ("reference", reference)):
        for index, defect in enumerate(defects):
            for attribute in ("rail", "kind", "start_m", "end_m", "peak_milepost_m", "value_mm"):
                if not hasattr(defect, attribute):
                    raise TypeError(f"{name}[{index}] has no attribute {attribute!r}: {defect!r}")
    groups = sorted({(str(d.rail), str(d.kind)) for d in found + reference})
    pairs: list[DefectPair] = []
    missed: list[Any] = []
    invented: list[Any] = []
    for rail, kind in groups:
        ours = [d for d in found if (str(d.rail), str(d.kind)) == (rail, kind)]
        theirs = [d for d in reference if (str(d.rail), str(d.kind)) == (rail, kind)]
        if not ours or not theirs:
            invented.extend(ours)
            missed.extend(theirs)
            continue
        distance = np.abs(
            np.array([float(d.peak_milepost_m) for d in ours])[:, None]
            - np.array([float(d.peak_milepost_m) for d in theirs])[None, :]
        )
        admissible = distance <= max_distance_m
        penalty = max_distance_m * (min(len(ours), len(theirs)) + 1) + 1.0
        rows, columns = linear_sum_assignment(np.where(admissible, distance, penalty))
        used_ours, used_theirs = set(), set()
        for row, column in zip(rows, columns):
            if admissible[row, column]:
                pairs.append(
                    DefectPair(
                        ours[row],
                        theirs[column],
                        float(ours[row].peak_milepost_m) - float(theirs[column].peak_milepost_m),
                    )
                )
                used_ours.add(row)
                used_theirs.add(column)
        invented.extend(d for i, d in enumerate(ours) if i not in used_ours)
        missed.extend(d for j, d in enumerate(theirs) if j not in used_theirs)
    pairs.sort(key=lambda pair: (pair.rail, pair.kind, float(pair.reference.peak_milepost_m)))
    return DefectMatching(pairs, missed, invented, len(found), len(reference), float(max_distance_m), window_length_m)
