"""Typed contents of a run folder (``../shared/run-format.md``, format ``run/1``).

Readers and writers live in :mod:`trackcal.io.run_reader` and :mod:`trackcal.io.run_writer`; these classes hold data
only. Accelerations are held in m/s^2 whatever the file's unit; the unit of
the file is kept in :attr:`AccelerometerSpec.units` so that a writer puts
back what it read.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from datetime import datetime
from functools import cached_property
from pathlib import Path
from typing import Literal

import numpy as np

from trackcal.io.atomic import run_sha256
from trackcal.model.parameters import VehicleParameters
from trackcal.model.positioning import survey_mileposts_from_reference
from trackcal.model.rails import Rail

__all__ = [
    "FORMAT_VERSION",
    "RUN_YAML",
    "ACCEL_CSV",
    "GPS_CSV",
    "TROLLEY_CSV",
    "UNITS",
    "TRAVELS",
    "GPS_COLUMNS",
    "TROLLEY_COLUMNS",
    "TROLLEY_OPTIONAL",
    "STANDARD_GRAVITY_M_PER_S2",
    "ChannelSpec",
    "AccelerometerSpec",
    "ReferencePoint",
    "RunMetadata",
    "AccelRecording",
    "GpsFixes",
    "TrolleySurvey",
    "Run",
]

FORMAT_VERSION = "run/1"
STANDARD_GRAVITY_M_PER_S2 = 9.80665

RUN_YAML = "run.yaml"
ACCEL_CSV = "accel.csv"
GPS_CSV = "gps.csv"
TROLLEY_CSV = "trolley.csv"
#: Units accepted for accel.csv.
UNITS = ("m/s^2", "g")
#: ``reference.travel`` of run.yaml: a direction, or ``both`` (a recording with reversals, a day of service).
TRAVELS = ("increasing", "decreasing", "both")
GPS_COLUMNS = ("t", "lat", "lon", "alt")
TROLLEY_COLUMNS = ("x", "y", "z_left_mm", "z_right_mm")
TROLLEY_OPTIONAL = ("milepost_m",)
Travel = Literal["increasing", "decreasing"]
#: ``reference.travel`` of run.yaml: a direction, or ``both`` for a recording with reversals (a day of service).
TravelOfRun = Literal["increasing", "decreasing", "both"]


@dataclass(frozen=True)
class ChannelSpec:
    """One column of accel.csv and where its sensor sits."""

    name: str
    # 1 = leading axle in the direction of travel (travel: both: physical numbering, 1 leads while mileposts grow)
    axle: int
    rail: Rail


@dataclass(frozen=True)
class AccelerometerSpec:
    sample_rate_hz: float
    units: Literal["m/s^2", "g"]
    channels: tuple[ChannelSpec, ...]

    def channels_of(self, rail: Rail) -> tuple[ChannelSpec, ...]:
        """Channels on ``rail``, leading axle first."""
        return tuple(sorted((c for c in self.channels if c.rail == rail), key=lambda c: c.axle))


@dataclass(frozen=True)
class ReferencePoint:
    """One point of known milepost, in the survey CRS."""

    milepost_m: float
    x: float
    y: float
    travel: TravelOfRun = "increasing"
    travel_given: bool = False  # False when run.yaml left it out (default applied)


@dataclass(frozen=True)
class RunMetadata:
    """run.yaml.

    ``vehicle`` is complete: entries missing from run.yaml take the toolkit's
    defaults (paper's Table 3), and their names are listed in
    ``vehicle_defaulted`` so that the processing log can say so.

    ``antenna_from_axle1_m`` is ``vehicle.antenna_from_axle1_m``: the GPS
    antenna's place along the vehicle, measured from axle 1 towards axle 2
    [m] (axle 1 leads in the direction of travel, so a positive value puts
    the antenna behind the leading axle whichever way the mileposts run);
    None where run.yaml leaves it out (the toolkit then takes 0, the antenna
    above axle 1). ``started_utc`` is when the recording started (UTC,
    timezone-aware), None where not stated.
    """

    name: str
    vehicle: VehicleParameters
    vehicle_defaulted: tuple[str, ...]
    accelerometers: AccelerometerSpec
    survey_crs: str
    reference: ReferencePoint
    format: str = FORMAT_VERSION
    antenna_from_axle1_m: float | None = None
    started_utc: datetime | None = None


@dataclass
class AccelRecording:
    """accel.csv: uniform time [s] and one vertical acceleration per channel [m/s^2], positive up."""

    time_s: np.ndarray
    channels: dict[str, np.ndarray]


@dataclass
class GpsFixes:
    """gps.csv: fixes on the accelerometer clock; WGS84 (EPSG:4326)."""

    time_s: np.ndarray
    latitude_deg: np.ndarray
    longitude_deg: np.ndarray
    altitude_m: np.ndarray


@dataclass
class TrolleySurvey:
    """trolley.csv: centreline [m] in the survey CRS and rail levels [mm], positive up.

    ``milepost_m`` is None where the file has no such column; it is then
    computed from the reference point along the rows.
    """

    x_m: np.ndarray
    y_m: np.ndarray
    z_left_mm: np.ndarray
    z_right_mm: np.ndarray
    milepost_m: np.ndarray | None = None


@dataclass
class Run:
    """A whole run folder.

    Attributes
    ----------
    metadata, accel, gps, trolley
        run.yaml, accel.csv, gps.csv and trolley.csv (None: no survey).
    path : pathlib.Path or None
        The folder read (None for a run built in memory).
    extra_columns : dict of str to list of str
        Per file: the columns read but not used.
    known_sha256 : str or None
        An identity known beforehand (hex sha256), returned by :attr:`sha256` instead of hashing the folder: a
        pass cut from a day recording carries the day's hash, or its own entry's in a line map. None (the
        default): :attr:`sha256` hashes the files. :func:`dataclasses.replace` copies it along; see
        :meth:`with_sha256`.
    """

    metadata: RunMetadata
    accel: AccelRecording
    gps: GpsFixes
    trolley: TrolleySurvey | None = None
    path: Path | None = None
    extra_columns: dict[str, list[str]] = field(default_factory=dict)  # per file: columns read but not used
    known_sha256: str | None = None

    @property
    def sha256(self) -> str | None:
        """The run's identity: :attr:`known_sha256` when set, else :attr:`files_sha256`.

        Returns
        -------
        str or None
            Hex sha256; None for a run not read from disk and given no identity.
        """
        return self.known_sha256 if self.known_sha256 is not None else self.files_sha256

    @cached_property
    def files_sha256(self) -> str | None:
        """:func:`trackcal.io.atomic.run_sha256` of the folder read (None for a run not read from disk).

        Hashed once, on first use: the files are not expected to change under a run being processed.
        """
        return None if self.path is None else run_sha256(self.path)

    def with_sha256(self, sha256: str | None) -> Run:
        """A copy of the run (the same arrays, not copied) whose :attr:`sha256` is ``sha256``.

        Parameters
        ----------
        sha256 : str or None
            The identity to carry (hex sha256); None: the copy hashes its files again.

        Returns
        -------
        Run
            The copy; the run itself is not altered.
        """
        return replace(self, known_sha256=sha256)

    @cached_property
    def survey_mileposts(self) -> tuple[np.ndarray, tuple[str, ...]]:
        """Milepost of each trolley row [m] and remarks: trolley.csv's own, else from the reference point.

        Computed once (:func:`trackcal.model.positioning.survey_mileposts_from_reference`
        when trolley.csv has no milepost column); the survey itself is not altered.

        Raises
        ------
        ValueError
            When the run has no trolley survey.
        """
        if self.trolley is None:
            raise ValueError("the run has no trolley survey")
        if self.trolley.milepost_m is not None:
            return np.asarray(self.trolley.milepost_m, dtype=float), ()
        reference = self.metadata.reference
        milepost, notes = survey_mileposts_from_reference(
            self.trolley.x_m, self.trolley.y_m, reference.x, reference.y, reference.milepost_m
        )
        return np.asarray(milepost, dtype=float), tuple(notes)
