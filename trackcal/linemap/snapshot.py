"""A line map as read at one moment: the typed contents every consumer works from.

The store (:mod:`trackcal.linemap.store`) returns a :class:`MapSnapshot`; the
commands ``trackcal map show|export|trend|view``, the validation report and the
interactive line view read nothing else. All profiles share one uniform
milepost grid (``MapSnapshot.milepost_m``); values outside a run's coverage are
NaN.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "FusedRail",
    "MapSnapshot",
    "RunRecord",
    "TrendRow",
    "MapDefect",
    "DefectTrack",
    "Growth",
    "LimitForecast",
    "OutlierStretch",
]


@dataclass(frozen=True)
class RunRecord:
    """One registered run as the map holds it.

    Attributes
    ----------
    run_id
        Identifier in the map (stable, unique).
    name
        ``run.yaml`` name.
    started_utc
        ISO 8601 start of the recording, or None where run.yaml has none.
    vehicle
        Free-text vehicle identity (run.yaml name of the vehicle or its hash).
    parameter_file_sha256
        sha256 of the parameter file the run was processed with.
    direction
        ``"increasing"`` or ``"decreasing"``: mileposts along the travel.
    speed_min_km_per_h, speed_max_km_per_h
        Speed range while moving [km/h].
    milepost_start_m, milepost_end_m
        Extent covered on the map grid [m], start < end.
    status
        ``"registered"`` (aligned by its profile), ``"gps"`` (entered on its
        GPS positions: no map or no overlap yet) or ``"anchored"`` (placed by
        its trolley survey).
    correlation
        Registration quality: correlation of the band-passed run with the
        map after alignment (NaN for ``"gps"``).
    correction_rms_m
        RMS of the position correction applied along the run [m].
    run_sha256
        :func:`trackcal.io.atomic.run_sha256` of the run folder it was added from (None where the map has none): how
        a recording is found again (``trackcal calibrate --map``); the map keeps profiles, not recordings.
    """

    run_id: str
    name: str
    started_utc: str | None
    vehicle: str
    parameter_file_sha256: str
    direction: str
    speed_min_km_per_h: float
    speed_max_km_per_h: float
    milepost_start_m: float
    milepost_end_m: float
    status: str
    correlation: float
    correction_rms_m: float
    run_sha256: str | None = None


@dataclass(frozen=True)
class FusedRail:
    """The fused profile of one rail on the map grid.

    Attributes
    ----------
    z_mm
        Weighted mean of the registered runs [mm], NaN where no run covers.
    sd_mm
        Per-point standard uncertainty of ``z_mm`` [mm].
    n_runs
        Number of runs behind each point (outliers excluded).
    absolute_error_m
        Per-point estimate of the absolute position error of the map [m].
    """

    z_mm: np.ndarray
    sd_mm: np.ndarray
    n_runs: np.ndarray
    absolute_error_m: np.ndarray


@dataclass(frozen=True)
class MapDefect:
    """An NRV defect on the fused profile or on one run (``run_id`` None: fused).

    Attributes
    ----------
    rail : str
        ``left`` or ``right``.
    kind : str
        ``difference`` or ``variation`` (NRV 7-3-5.5).
    start_m, end_m : float
        First and last exceeding grid point [m], absolute frame.
    peak_milepost_m : float
        Where ``|value|`` is largest [m].
    value_mm : float
        Signed value at the peak [mm].
    limit_mm : float
        The limit exceeded [mm].
    run_id : str or None
        The run it was found on; None on the fused profile.
    """

    rail: str
    kind: str
    start_m: float
    end_m: float
    peak_milepost_m: float
    value_mm: float
    limit_mm: float
    run_id: str | None = None


@dataclass(frozen=True)
class TrendRow:
    """EN 13848-6 standard deviation of one rail over one 200 m segment for one run.

    Attributes
    ----------
    run_id : str
        Identifier of the run in the map.
    started_utc : str or None
        Its ISO 8601 start, or None.
    rail : str
        ``left`` or ``right``.
    segment_start_m, segment_end_m : float
        The segment ``[start, end)`` of absolute milepost [m].
    sd_mm : float
        Standard deviation of the D1 level over the segment [mm].
    """

    run_id: str
    started_utc: str | None
    rail: str
    segment_start_m: float
    segment_end_m: float
    sd_mm: float


@dataclass(frozen=True)
class LimitForecast:
    """When the fitted growth of a track reaches one limit.

    Attributes
    ----------
    name
        ``"nrv"``, ``"alert"``, ``"intervention"`` or ``"immediate_action"``.
    limit_mm
        The limit of ``|value|`` [mm].
    reached
        The latest value already exceeds it.
    utc, earliest_utc, latest_utc
        ISO 8601 dates of the crossing and of its 95 % range; None where the fit gives none
        (no growth, fewer than two dated runs; ``latest_utc`` None: open-ended).
    """

    name: str
    limit_mm: float
    reached: bool
    utc: str | None
    earliest_utc: str | None
    latest_utc: str | None


@dataclass(frozen=True)
class Growth:
    """Robust straight-line fit of a magnitude against time.

    Attributes
    ----------
    rate_per_year, rate_sd_per_year
        Slope and its standard error [unit per year] (NaN where not determinable).
    centre_year, centre_value, centre_sd
        The fitted value at the weighted mean time and its standard error.
    count
        Points in the fit.
    """

    rate_per_year: float
    rate_sd_per_year: float
    centre_year: float
    centre_value: float
    centre_sd: float
    count: int


@dataclass(frozen=True)
class DefectTrack:
    """One defect followed through the runs (see the module notes).

    Attributes
    ----------
    rail, kind
        Rail; ``difference`` / ``variation`` (NRV 7-3-5.5) or ``level_d1`` (EN 13848-5).
    peak_milepost_m
        Where it is [m] (median peak of its defects, absolute frame).
    sign
        +1 (a crest, a rise) or -1 (a dip, a fall): the values are signed as NRV signs them.
    values_mm
        ``(run_id, value_mm)`` for every run that covers it, in time order (dated runs by date, undated first).
    detected_in
        The runs in which it exceeded its limit.
    first_run_id
        The first run (time order) that shows it beyond its limit.
    new
        The latest run that covers it is the first to show it (and it is not the only one).
    growth
        The fit over the dated runs.
    undated_run_ids
        Runs with a value but without a date: left out of the fit.
    forecasts
        One per limit of its kind.
    latest_run_id, latest_value_mm, latest_utc
        The last run in time order that has a value.
    depths_mm, depth_growth, latest_depth_mm
        The depth of the feature behind it (the D1 level's extremum at its anchor, signed) per run, its fit over the
        dated runs, and its latest value; the EN 13848-5 forecasts of the NRV kinds are made on it.
    """

    rail: str
    kind: str
    peak_milepost_m: float
    sign: int
    values_mm: tuple[tuple[str, float], ...]
    detected_in: tuple[str, ...]
    first_run_id: str
    new: bool
    growth: Growth
    undated_run_ids: tuple[str, ...]
    forecasts: tuple[LimitForecast, ...] = field(default_factory=tuple)
    latest_run_id: str = ""
    latest_value_mm: float = float("nan")
    latest_utc: str | None = None
    depths_mm: tuple[tuple[str, float], ...] = ()
    depth_growth: Growth | None = None
    latest_depth_mm: float = float("nan")


@dataclass(frozen=True)
class OutlierStretch:
    """A stretch of one run left out of the fused profile of a rail (too far from the other runs).

    Attributes
    ----------
    run_id : str
        Identifier of the run in the map.
    rail : str
        ``left`` or ``right``.
    start_m, end_m : float
        First and last milepost left out [m], absolute frame.
    """

    run_id: str
    rail: str
    start_m: float
    end_m: float


@dataclass(frozen=True)
class MapSnapshot:
    """Everything a map holds, as arrays on its grid.

    Attributes
    ----------
    line
        Line identity (the map is refused for runs of another line).
    milepost_m
        Uniform grid [m].
    runs
        The registered runs, in time order.
    run_profiles
        ``run_id -> rail -> z [mm]`` on the grid after registration.
    corrections_m
        ``run_id -> position correction [m]`` on the grid (NaN outside the run).
    fused
        ``rail -> FusedRail``.
    trolley
        ``rail -> z [mm]`` on the grid where surveyed (NaN elsewhere), or empty.
    defects
        NRV defects of the fused profile (``run_id`` None) and of each run.
    trend
        Per-200 m standard deviations per run and rail.
    frame
        How the absolute frame is fixed: free text and figures (for example
        ``{"anchor": "trolley 37800-37956.5", "absolute_error_rms_m": 0.3}``).
    parameter_files
        sha256 -> file name of every parameter file used.
    defect_tracks
        Every NRV defect of the runs followed through time (growth, new ones).
    outliers
        Stretches of runs rejected from the fused profile.
    correction_sd_m
        ``run_id -> standard deviation of the correction [m]`` on the grid.
    path
        The map file read.
    limits
        The limits the defects and the tracks are judged by:
        NRV 7-3-5.5, the EN 13848-5 class of the line speed, their sources.
    """

    line: str
    milepost_m: np.ndarray
    runs: tuple[RunRecord, ...]
    run_profiles: dict[str, dict[str, np.ndarray]]
    corrections_m: dict[str, np.ndarray]
    fused: dict[str, FusedRail]
    trolley: dict[str, np.ndarray] = field(default_factory=dict)
    defects: tuple[MapDefect, ...] = ()
    trend: tuple[TrendRow, ...] = ()
    frame: dict[str, object] = field(default_factory=dict)
    parameter_files: dict[str, str] = field(default_factory=dict)
    defect_tracks: tuple[DefectTrack, ...] = ()
    outliers: tuple[OutlierStretch, ...] = ()
    correction_sd_m: dict[str, np.ndarray] = field(default_factory=dict)
    path: str | None = None
    limits: dict[str, object] = field(default_factory=dict)

    def run(self, run_id: str) -> RunRecord:
        """The record of one run (KeyError naming the runs held).

        Parameters
        ----------
        run_id : str
            The run's identifier in the map.

        Returns
        -------
        RunRecord
            Its name, start, vehicle, direction, speeds [km/h], mileposts [m], status and registration figures.
        """
        for record in self.runs:
            if record.run_id == run_id:
                return record
        raise KeyError(f"no run {run_id!r} in the map (it holds {', '.join(r.run_id for r in self.runs) or 'none'})")
