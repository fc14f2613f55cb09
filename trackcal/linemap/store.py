"""The line map store: one SQLite file per line, append-only, every registered run and what is fused from them.

Two functions are the interface (the schema is in ``docs/line-map.md``)::

    add_run(map_path, processed, run, *, parameter_file=None, name=None, started_utc=None,
            registration=None, gps_sd_m=1.0) -> AddedRun
    load_snapshot(map_path) -> MapSnapshot

``add_run`` registers one processed run (a :class:`trackcal.workflows.process.ProcessingResult`,
whole run or one pass of a longer recording, with the :class:`trackcal.io.run.Run`
it came from for its metadata, GPS track and survey) to the map and appends
it, creating the map if absent; ``name`` and ``started_utc`` override the
run's (a pass of a day-long recording names itself). It raises
:class:`~trackcal.positioning.registration.RegistrationRejected` where the run
does not match (nothing is written) and :class:`~trackcal.errors.InputError`
naming the map file where the map is not a sound map of this line.
``load_snapshot`` reads everything into a :class:`~trackcal.linemap.snapshot.MapSnapshot`.

How it holds
------------
- Append-only: the ``runs`` table only grows (SQLite triggers refuse UPDATE
  and DELETE); the fused profile, the absolute frame, the defects and the
  trend are *recomputed on read* from the runs (:mod:`trackcal.linemap.fusion`),
  so adding a run never rewrites one.
- Each add is one ``BEGIN IMMEDIATE`` transaction in WAL mode that reads the
  map, registers the run against it and inserts the row: two processes
  adding at the same time are serialised (the second waits, then registers
  against a map that holds the first), and a kill at any moment leaves the
  map as it was before or after the add. A new map is built in a temporary
  file and linked into place (``os.link`` fails if another process made it
  first), so it never exists half-made.
- Integrity: the file must carry the map's ``application_id``, pass
  ``PRAGMA quick_check``, hold schema version :data:`SCHEMA_VERSION` with
  its columns, as many run rows as its ``PRAGMA user_version`` records, and
  every run row must match its sha256 (chained to the previous row's and
  salted with the line and the grid) and hold values of the right type and
  range (:func:`trackcal.linemap.integrity.check_contents`), so that a file edited by hand, truncated
  or written by another program gives one :class:`~trackcal.errors.InputError`
  naming it.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import re
import sqlite3
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from trackcal import __version__
from trackcal.errors import InputError
from trackcal.io.atomic import file_sha256, run_sha256
from trackcal.io.standards import LEVEL_LIMITS_FILE, level_limits_for_speed, load_level_limits, load_nrv_limits
from trackcal.model import positioning as mp
from trackcal.linemap import fusion, tracks
from trackcal.linemap.integrity import check_contents, check_header, verify
from trackcal.linemap.schema import (  # noqa: F401  (SCHEMA, SCHEMA_VERSION, APPLICATION_ID: the store's public constants)
    APPLICATION_ID,
    ROW_FIELDS,
    SCHEMA,
    SCHEMA_VERSION,
    TRACK_STEP_M,
    MapFileError,
)
from trackcal.linemap.snapshot import (
    FusedRail,
    MapDefect,
    MapSnapshot,
    OutlierStretch,
    RunRecord,
    TrendRow,
)
from trackcal.positioning.registration import (
    RegistrationOptions,
    RegistrationRejected,
    RegistrationResult,
    register_profile,
    single_lag,
    warp,
)
from trackcal.model.rails import RAILS

__all__ = [
    "add_run",
    "load_snapshot",
    "AddedRun",
    "SCHEMA_VERSION",
    "line_identity",
    "MapFileError",
    "trolley_mileposts",
]

BUSY_TIMEOUT_S = 120.0
ANCHOR_MIN_CORRELATION = 0.6  # a run against its own trolley survey (D1)
ANCHOR_FALLBACK_SD_M = 0.3  # survey-projected positions, not refined by the profile


class AddedRun:
    """What :func:`add_run` did.

    Attributes
    ----------
    run_id
        The run's identifier in the map.
    registration
        The registration (None where the run entered on its own positions).
    elapsed_s
        Wall time of the add, registration included [s].
    notes
        How the run was placed.
    snapshot
        The map just after the add (computed on first use: fused profile, frame, defects, trend).
    record
        The run as that snapshot holds it.

    Parameters
    ----------
    the_map : object or None
        The map as read inside the add's transaction, the run included (the snapshot is computed from it);
        None where the snapshot is given instead (:meth:`stored`).
    run_id : str
        The run's identifier in the map.
    registration : RegistrationResult or None
        The registration against the map, or None.
    elapsed_s : float
        Wall time of the add [s].
    notes : list of str
        How the run was placed, in words.
    """

    def __init__(
        self,
        the_map: "_Map | None",
        run_id: str,
        registration: RegistrationResult | None,
        elapsed_s: float,
        notes: list[str],
    ):
        self._map = the_map
        self.run_id = run_id
        self.registration = registration
        self.elapsed_s = elapsed_s
        self.notes = notes
        self._snapshot: MapSnapshot | None = None

    @classmethod
    def stored(cls, snapshot: MapSnapshot, run_id: str) -> "AddedRun":
        """A run the map holds already, as an add would have returned it (nothing added, no registration now).

        Parameters
        ----------
        snapshot : MapSnapshot
            The map as it is.
        run_id : str
            The identifier of the run it holds.

        Returns
        -------
        AddedRun
            With no registration, 0 s and a note saying that nothing was added.
        """
        added = cls(
            None, run_id, None, 0.0, [f"already in the map as {run_id} (same data, same parameters): nothing added"]
        )
        added._snapshot = snapshot
        return added

    @property
    def snapshot(self) -> MapSnapshot:
        """The map just after the add: fused profile, frame, defects and trend (computed on first use)."""
        if self._snapshot is None:
            self._snapshot = _snapshot(self._map)
        return self._snapshot

    @property
    def record(self) -> RunRecord:
        """The added run's record in :attr:`snapshot`."""
        return self.snapshot.run(self.run_id)


# --------------------------------------------------------------------------
# encoding


def _blob(values: np.ndarray | None) -> bytes | None:
    return None if values is None else np.ascontiguousarray(values, dtype="<f8").tobytes()


def _array(blob: bytes | None) -> np.ndarray | None:
    return None if blob is None else np.frombuffer(blob, dtype="<f8").copy()


def _real(value: Any) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if np.isfinite(value) else None


def _canonical(value: Any) -> bytes:
    if value is None:
        return b"N"
    if isinstance(value, bytes):
        return b"B" + str(len(value)).encode() + b":" + value
    if isinstance(value, float):
        return b"F" + repr(value).encode()
    if isinstance(value, int):
        return b"I" + str(value).encode()
    text = str(value).encode()
    return b"S" + str(len(text)).encode() + b":" + text


def _row_hash(row: dict[str, Any], salt: str) -> str:
    digest = hashlib.sha256(b"trackcal line map row v1\n" + salt.encode() + b"\n")
    for name in ROW_FIELDS:
        digest.update(name.encode() + b"=" + _canonical(row[name]) + b"\n")
    return digest.hexdigest()


def line_identity(run) -> str:
    """The line a run belongs to, as a map records it: survey CRS and the reference point of run.yaml.

    Parameters
    ----------
    run : trackcal.io.run.Run
        The run (its ``metadata.survey_crs`` and ``metadata.reference``).

    Returns
    -------
    str
        ``"<CRS> reference <milepost> m at (<x>, <y>)"``, milepost and coordinates [m] to the millimetre.
    """
    reference = run.metadata.reference
    return f"{run.metadata.survey_crs} reference {reference.milepost_m:.3f} m at ({reference.x:.3f}, {reference.y:.3f})"


# --------------------------------------------------------------------------
# opening


def _connect(path: Path) -> sqlite3.Connection:
    connection = sqlite3.connect(str(path), timeout=BUSY_TIMEOUT_S, isolation_level=None)
    connection.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000)}")
    return connection


def _create(path: Path, line: str, spacing_m: float) -> None:
    """Make a new, empty map at ``path`` unless one appears there first."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(handle)
    temporary = Path(temporary)
    try:
        connection = sqlite3.connect(str(temporary), isolation_level=None)
        connection.execute(f"PRAGMA application_id = {APPLICATION_ID}")
        connection.execute("PRAGMA journal_mode = WAL")
        connection.executescript(SCHEMA)
        connection.execute("BEGIN")
        now = _now()
        for key, value in (
            ("schema_version", str(SCHEMA_VERSION)),
            ("line", line),
            ("grid_spacing_m", repr(float(spacing_m))),
            ("track_step_m", repr(TRACK_STEP_M)),
            ("created_utc", now),
            ("created_by", f"trackcal {__version__}"),
        ):
            connection.execute("INSERT INTO meta (key, value) VALUES (?, ?)", (key, value))
        connection.execute("COMMIT")
        connection.close()
        os.chmod(temporary, 0o644)
        try:
            os.link(temporary, path)  # atomic, and fails where the map already exists
        except FileExistsError:
            pass  # another process made the map first: use theirs
        except OSError:
            # a file system without hard links: a rename, which another process creating the map at
            # the same instant could overtake (both maps are empty then, so no run is lost)
            if not path.exists():
                os.replace(temporary, path)
    finally:
        for suffix in ("", "-wal", "-shm"):
            Path(str(temporary) + suffix).unlink(missing_ok=True)


def _iso_utc(value: Any, path: Path) -> str | None:
    """A start time as ISO 8601 UTC text (``2026-03-14T07:12:00Z``), from text or a datetime."""
    if value is None:
        return None
    if isinstance(value, str):
        try:
            value = _dt.datetime.fromisoformat(value.replace("Z", "+00:00"))
        except ValueError:
            raise InputError(path, f"started_utc {value!r} is not an ISO 8601 time") from None
    if value.tzinfo is None:
        value = value.replace(tzinfo=_dt.timezone.utc)
    return value.astimezone(_dt.timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z")


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat().replace("+00:00", "Z")


# --------------------------------------------------------------------------
# reading


@dataclass
class _Map:
    path: Path
    meta: dict[str, str]
    rows: list[dict[str, Any]]

    @property
    def spacing_m(self) -> float:
        return float(self.meta["grid_spacing_m"])

    @property
    def salt(self) -> str:
        return f"{self.meta['line']}|{self.meta['grid_spacing_m']}|{self.meta['created_utc']}"


def _read(connection: sqlite3.Connection, path: Path, *, full_check: bool = True) -> _Map:
    meta = verify(connection, path, full=full_check)
    problem = None
    try:
        cursor = connection.execute("SELECT * FROM runs ORDER BY seq")
    except sqlite3.DatabaseError as error:
        raise MapFileError(path, f"not a readable line map ({error})") from None
    try:
        names = [d[0] for d in cursor.description]
        rows = [dict(zip(names, values)) for values in cursor.fetchall()]
    except sqlite3.DatabaseError as error:
        problem = str(error)
    finally:
        # a statement left open (held by the traceback of an error) would keep the connection, and the
        # -wal and -shm files beside the map, alive after close()
        cursor.close()
    if problem is not None:
        raise MapFileError(path, f"not a readable line map ({problem})")
    try:
        recorded = connection.execute("PRAGMA user_version").fetchone()[0]
    except sqlite3.DatabaseError as error:
        raise MapFileError(path, f"not a readable line map ({error})") from None
    if recorded not in (0, len(rows)):  # 0: a map written before the count was kept
        raise MapFileError(
            path, f"the map holds {len(rows)} run rows but recorded {recorded}: a row was removed or the file edited"
        )
    result = _Map(path, meta, rows)
    previous = ""
    for number, row in enumerate(rows, start=1):
        if row["seq"] != number:
            raise MapFileError(
                path, f"run rows are not numbered 1..{len(rows)} (row {number} has seq {row['seq']}): a row was removed"
            )
        if row["previous_sha256"] != previous or _row_hash(row, result.salt) != row["content_sha256"]:
            raise MapFileError(
                path,
                f"run {row['run_id']!r} does not match its content hash: the map was edited outside trackcal",
                row=number,
            )
        previous = row["content_sha256"]
    check_contents(result, path)
    return result


def _open_existing(path: Path) -> sqlite3.Connection:
    if not path.exists():
        raise MapFileError(path, "no such line map")
    if path.is_dir():
        raise MapFileError(path, "is a folder, not a line map file")
    check_header(path)
    try:
        return _connect(path)
    except sqlite3.DatabaseError as error:
        raise MapFileError(path, f"not a readable line map ({error})") from None


def _stored_runs(the_map: _Map, grid: np.ndarray) -> list[fusion.StoredRun]:
    runs = []
    n = grid.size
    for row in the_map.rows:
        first = row["first_index"] - _grid_origin(the_map)
        z = {}
        for rail in RAILS:
            values = _array(row[f"z_{rail}_mm"])
            z[rail] = None if values is None else _place(values, first, n)
        survey = None
        if row["survey_start_m"] is not None:
            survey = (float(row["survey_start_m"]), float(row["survey_end_m"]))
        runs.append(
            fusion.StoredRun(
                run_id=row["run_id"],
                status=row["status"],
                z_mm=z,
                correction_m=_place(_array(row["correction_m"]), first, n),
                correction_sd_m=_place(_array(row["correction_sd_m"]), first, n),
                gps_sd_m=float(row["gps_sd_m"]),
                anchor_lag_m=float(row["anchor_lag_m"]),
                survey_m=survey,
                survey_sd_m=float(row["survey_sd_m"]) if row["survey_sd_m"] is not None else 0.0,
                direction=row["direction"],
            )
        )
    return runs


def _grid_origin(the_map: _Map) -> int:
    if not the_map.rows:
        return 0
    return min(int(row["first_index"]) for row in the_map.rows) - _GRID_MARGIN


_GRID_MARGIN = 40  # grid points kept beyond the runs so that the frame shift has room


def _grid(the_map: _Map) -> np.ndarray:
    if not the_map.rows:
        return np.zeros(0)
    origin = _grid_origin(the_map)
    end = max(int(row["first_index"]) + int(row["point_count"]) for row in the_map.rows) + _GRID_MARGIN
    return np.arange(origin, end) * the_map.spacing_m


def _place(values: np.ndarray, first: int, n: int) -> np.ndarray:
    """``values`` from grid index ``first`` on a grid of ``n`` points (what falls outside the grid is dropped)."""
    out = np.full(n, np.nan)
    lo, hi = max(first, 0), min(first + values.size, n)
    if hi > lo:
        out[lo:hi] = values[lo - first : hi - first]
    return out


def _internal_fused(the_map: _Map) -> tuple[np.ndarray, fusion.FusedProfile | None, list[fusion.StoredRun]]:
    grid = _grid(the_map)
    if grid.size == 0:
        return grid, None, []
    runs = _stored_runs(the_map, grid)
    return grid, fusion.fuse(grid, runs), runs


def load_snapshot(map_path: str | Path, *, nrv_limits=None) -> MapSnapshot:
    """Everything the map at ``map_path`` holds, in the absolute frame (see :mod:`trackcal.linemap.fusion`).

    Parameters
    ----------
    map_path : str or path-like
        The map file (SQLite).
    nrv_limits : NrvLimits, optional
        The limits defects are found by; default those of ``data/standards/nrv_7-3-5-5.yaml``.

    Returns
    -------
    MapSnapshot
        Runs, their profiles [mm] and corrections [m], the fused profile, the frame, defects, trend and defect
        tracks, on the map grid in the absolute frame.

    Raises
    ------
    InputError
        Naming the file, where it is not a sound line map.
    """
    path = Path(map_path)
    connection = _open_existing(path)
    try:
        connection.execute("BEGIN")
        the_map = _read(connection, path)
        connection.execute("COMMIT")
    except sqlite3.DatabaseError as error:
        raise MapFileError(path, f"not a readable line map ({error})") from None
    finally:
        connection.close()
    return _snapshot(the_map, nrv_limits)


def _snapshot(the_map: _Map, nrv_limits=None) -> MapSnapshot:
    limits = nrv_limits or load_nrv_limits()
    grid, fused, runs = _internal_fused(the_map)
    if fused is None:
        return MapSnapshot(
            line=the_map.meta["line"],
            milepost_m=grid,
            runs=(),
            run_profiles={},
            corrections_m={},
            fused={},
            frame={"anchor": "empty map"},
            path=str(the_map.path),
        )
    frame = fusion.estimate_frame(grid, runs)
    shift = -np.nan_to_num(frame.error_m, nan=0.0)

    def absolute(values):
        return None if values is None else warp(grid, values, shift, grid)

    run_profiles, corrections, correction_sds, records = {}, {}, {}, []
    defects: list[MapDefect] = []
    trend: list[TrendRow] = []
    per_run_defects: dict[str, list] = {}
    for row, run in zip(the_map.rows, runs):
        profiles = {rail: absolute(run.z_mm[rail]) for rail in RAILS if run.z_mm[rail] is not None}
        run_profiles[run.run_id] = profiles
        # total correction, own position -> absolute: c_i - e_F, placed at the absolute positions
        total = run.correction_m - np.nan_to_num(frame.error_m, nan=0.0)
        corrections[run.run_id] = absolute(total)
        correction_sds[run.run_id] = absolute(run.correction_sd_m)
        records.append(_run_record(row, run, grid, profiles, corrections[run.run_id]))
        found = []
        for rail, values in profiles.items():
            found.extend(fusion.profile_defects(grid, values, rail, limits, float(row["line_speed_km_h"])))
            for segment_start, segment_end, sd in fusion.segment_sd(grid, values):
                trend.append(TrendRow(run.run_id, row["started_utc"], rail, segment_start, segment_end, sd))
        per_run_defects[run.run_id] = found
        defects.extend(_map_defect(d, run.run_id) for d in found)
    line_speed = max(float(row["line_speed_km_h"]) for row in the_map.rows)
    fused_rails = {}
    for rail in RAILS:
        z = absolute(fused.z_mm[rail])
        fused_rails[rail] = FusedRail(
            z_mm=z,
            sd_mm=absolute(fused.sd_mm[rail]),
            n_runs=np.rint(np.nan_to_num(absolute(fused.n_runs[rail].astype(float)), nan=0.0)).astype(int),
            absolute_error_m=absolute(frame.error_sd_m),
        )
        if np.any(np.isfinite(z)):
            defects.extend(_map_defect(d, None) for d in fusion.profile_defects(grid, z, rail, limits, line_speed))
    level, limits_info = _level_limits(limits, line_speed)
    track_runs = []
    for row, run in zip(the_map.rows, runs):
        profiles = run_profiles[run.run_id]
        found = list(per_run_defects[run.run_id])
        if level is not None:
            for rail, values in profiles.items():
                found.extend(tracks.level_defects(grid, values, rail, level))
        track_runs.append(
            tracks.TrackRun(
                run.run_id, row["started_utc"], profiles, found, correction_sds[run.run_id], limits.variation_base_m
            )
        )
    trolley = _trolley(the_map, grid)
    frame_info = _frame_info(the_map, frame)
    outliers = tuple(
        OutlierStretch(run_id, rail, float(grid[a] - shift[a]), float(grid[b - 1] - shift[b - 1]))
        for run_id, rail, a, b in fused.outliers
    )
    parameter_files = {row["parameter_file_sha256"]: row["parameter_file_name"] or "" for row in the_map.rows}
    return MapSnapshot(
        line=the_map.meta["line"],
        milepost_m=grid,
        runs=tuple(records),
        run_profiles=run_profiles,
        corrections_m=corrections,
        fused=fused_rails,
        trolley=trolley,
        defects=tuple(defects),
        trend=tuple(trend),
        frame=frame_info,
        parameter_files=parameter_files,
        defect_tracks=tuple(tracks.follow_defects(grid, track_runs, tracks.limits_by_kind(limits, level, line_speed))),
        limits=limits_info,
        outliers=outliers,
        correction_sd_m=correction_sds,
        path=str(the_map.path),
    )


def _run_record(row: dict, run, grid: np.ndarray, profiles: dict[str, np.ndarray], correction: np.ndarray) -> RunRecord:
    """The snapshot's record of one run: its row's metadata, the mileposts its profiles cover, its rms correction."""
    finite = np.isfinite(correction)
    covered = np.zeros(grid.size, bool)
    for values in profiles.values():
        covered |= np.isfinite(values)
    start = float(grid[covered][0]) if covered.any() else float("nan")
    end = float(grid[covered][-1]) if covered.any() else float("nan")
    return RunRecord(
        run_id=run.run_id,
        name=row["name"],
        started_utc=row["started_utc"],
        vehicle=row["vehicle"],
        parameter_file_sha256=row["parameter_file_sha256"],
        direction=row["direction"],
        speed_min_km_per_h=float(row["speed_min_km_h"]),
        speed_max_km_per_h=float(row["speed_max_km_h"]),
        milepost_start_m=start,
        milepost_end_m=end,
        status=row["status"],
        correlation=float(row["correlation"]) if row["correlation"] is not None else float("nan"),
        correction_rms_m=float(np.sqrt(np.mean(correction[finite] ** 2))) if finite.any() else float("nan"),
        run_sha256=row["run_sha256"],
    )


def _frame_info(the_map: _Map, frame) -> dict[str, object]:
    """What the snapshot says of the absolute frame: its anchors, the GPS runs, its errors and shifts."""
    anchors = [row for row in the_map.rows if row["survey_start_m"] is not None]
    return {
        "anchor": (
            "; ".join(
                f"trolley {row['survey_start_m']:.1f}-{row['survey_end_m']:.1f} m (run {row['run_id']})"
                for row in anchors
            )
            or "GPS positions of the runs only"
        ),
        "gps_runs": sum(1 for row in the_map.rows if row["survey_start_m"] is None),
        "gps_sd_m": frame.gps_sd_m,
        "gps_sd_source": frame.gps_sd_source,
        "absolute_error_rms_m": float(np.sqrt(np.nanmean(frame.error_sd_m**2)))
        if np.any(np.isfinite(frame.error_sd_m))
        else float("nan"),
        "frame_shift_rms_m": float(np.sqrt(np.nanmean(frame.error_m**2)))
        if np.any(np.isfinite(frame.error_m))
        else float("nan"),
        "internal_frame": "positions of the first run, each later run registered to the runs before it",
        # mean correction of increasing minus decreasing GPS runs: about 2 v tau where positions lag by tau
        "direction_split_m": frame.direction_split_m,
    }


def _map_defect(defect, run_id: str | None) -> MapDefect:
    return MapDefect(
        rail=defect.rail,
        kind=defect.kind,
        start_m=float(defect.start_m),
        end_m=float(defect.end_m),
        peak_milepost_m=float(defect.peak_milepost_m),
        value_mm=float(defect.value_mm),
        limit_mm=float(defect.limit_mm),
        run_id=run_id,
    )


def _trolley(the_map: _Map, grid: np.ndarray) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    origin = _grid_origin(the_map)
    for row in the_map.rows:
        if row["trolley_first_index"] is None:
            continue
        first = int(row["trolley_first_index"]) - origin
        for rail in RAILS:
            values = _array(row[f"trolley_{rail}_mm"])
            if values is None:
                continue
            placed = _place(values, first, grid.size)
            if rail in out:
                placed = np.where(np.isfinite(out[rail]), out[rail], placed)
            out[rail] = placed
    return out


def _level_limits(limits, line_speed: float) -> tuple[Any, dict[str, Any]]:
    """The EN 13848-5 class of the map's line speed (None above the table) and what the snapshot says of the limits."""
    info: dict[str, Any] = {
        "line_speed_km_h": line_speed,
        "nrv_7-3-5-5": dict(limits.__dict__),
        "nrv_variation_limit_mm": limits.variation_limit_mm(line_speed),
    }
    try:
        level = level_limits_for_speed(line_speed)
    except InputError as error:
        info["en_13848-5"] = f"not applied: {error.message}"
        return None, info
    info["en_13848-5"] = {
        "speed_class": level.speed_class,
        **level.named(),
        "source": load_level_limits(LEVEL_LIMITS_FILE)[1],
    }
    return level, info


# --------------------------------------------------------------------------
# adding


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", text).strip("-")[:60] or "run"


def _centreline(processed, spacing_step: float) -> tuple[int, np.ndarray, np.ndarray]:
    positions = processed.positions
    keep = positions.moving & np.isfinite(positions.milepost_m)
    m = positions.milepost_m[keep]
    order = np.argsort(m, kind="stable")
    m, x, y = m[order], positions.x_m[keep][order], positions.y_m[keep][order]
    first = int(np.ceil(m[0] / spacing_step))
    last = int(np.floor(m[-1] / spacing_step))
    k = np.arange(first, last + 1) * spacing_step
    return first, np.interp(k, m, x), np.interp(k, m, y)


def _check_geometry(the_map: _Map, run_track: tuple[int, np.ndarray, np.ndarray], path: Path, run_label: str) -> bool:
    """Whether the run's GPS track lies on the map's line at the same mileposts; raises where it contradicts it.

    Returns True where the run overlaps the map's mileposts.
    """
    if not the_map.rows:
        return False
    step = float(the_map.meta.get("track_step_m", TRACK_STEP_M))
    map_k, map_x, map_y = [], [], []
    for row in the_map.rows:
        x, y = _array(row["track_x_m"]), _array(row["track_y_m"])
        map_k.append(int(row["track_first_index"]) + np.arange(x.size))
        map_x.append(x)
        map_y.append(y)
    k = np.concatenate(map_k)
    tree = cKDTree(np.column_stack([np.concatenate(map_x), np.concatenate(map_y)]))
    first, x, y = run_track
    run_k = first + np.arange(x.size)
    distance, nearest = tree.query(np.column_stack([x, y]))
    on_line = distance < 15.0
    overlap = np.isin(run_k, k)
    if on_line.mean() > 0.5:
        milepost_difference = np.abs(run_k[on_line] - k[nearest[on_line]]) * step
        if np.median(milepost_difference) > 20.0:
            raise RegistrationRejected(
                f"{run_label}: its GPS track lies on the line of map "
                f"{path} but {np.median(milepost_difference):.0f} m (median) "
                "from the map's mileposts there: the run probably travels the other way without saying so "
                "(set reference.travel in run.yaml), or its reference "
                "point is wrong or too far from the run to anchor it",
                reason="direction",
            )
    elif overlap.mean() > 0.2:
        raise RegistrationRejected(
            f"{run_label}: its GPS track is {np.median(distance):.0f} m "
            f"(median) from the line of map {path} at the same "
            "mileposts: a run of another line",
            reason="line",
        )
    return bool(overlap.any())


def _speed_range(processed) -> tuple[float, float]:
    speed = processed.positions.speed_m_per_s[processed.positions.moving]
    if speed.size == 0:
        return 0.0, 0.0
    return float(np.min(speed) * 3.6), float(np.max(speed) * 3.6)


def trolley_mileposts(run) -> np.ndarray:
    """Mileposts of the rows of a run's trolley.csv: its own column, or from the reference point along the rows.

    Parameters
    ----------
    run : trackcal.io.run.Run
        The run (its ``trolley`` and ``metadata.reference``; a day's run may carry ``survey_mileposts``).

    Returns
    -------
    numpy.ndarray
        One milepost per trolley row [m], in the rows' order.
    """
    trolley = run.trolley
    if trolley.milepost_m is not None:
        return np.asarray(trolley.milepost_m, dtype=float)
    if hasattr(run, "survey_mileposts"):
        return np.asarray(run.survey_mileposts[0], dtype=float)
    reference = run.metadata.reference
    milepost, _ = mp.survey_mileposts_from_reference(
        trolley.x_m, trolley.y_m, reference.x, reference.y, reference.milepost_m
    )
    return np.asarray(milepost, dtype=float)


def _trolley_anchor(
    run, processed, spacing: float, options: RegistrationOptions
) -> tuple[float, float, tuple[float, float], dict]:
    """Lag of the run's profile against its own trolley survey
    on the surveyed stretch, its sd, the stretch, trolley on the grid."""
    trolley = run.trolley
    milepost = trolley_mileposts(run)
    order = np.argsort(milepost)
    milepost = np.asarray(milepost)[order]
    first = int(np.ceil(milepost[0] / spacing))
    last = int(np.floor(milepost[-1] / spacing))
    grid = np.arange(first, last + 1) * spacing
    on_grid = {
        "first_index": first,
        "left": np.interp(grid, milepost, np.asarray(trolley.z_left_mm)[order]),
        "right": np.interp(grid, milepost, np.asarray(trolley.z_right_mm)[order]),
    }
    stretch = (float(milepost[0]), float(milepost[-1]))
    lag, sd, r = single_lag(
        processed.milepost_m, _z(processed), grid, {"left": on_grid["left"], "right": on_grid["right"]}
    )
    if not (np.isfinite(lag) and np.isfinite(sd) and r >= ANCHOR_MIN_CORRELATION):
        # the profile cannot refine the survey's placement: keep the run's survey-projected positions
        lag, sd = 0.0, ANCHOR_FALLBACK_SD_M
    return lag, max(sd, 0.02), stretch, on_grid


def _z(processed) -> dict[str, np.ndarray]:
    return {rail: values for rail, values in processed.z_mm.items() if values is not None}


def add_run(
    map_path: str | Path,
    processed,
    run,
    *,
    parameter_file: str | Path | None = None,
    name: str | None = None,
    started_utc: str | None = None,
    registration: RegistrationOptions | None = None,
    gps_sd_m: float = 1.0,
) -> AddedRun:
    """Register a processed run to the map at ``map_path`` and append it (creating the map if absent).

    Parameters
    ----------
    map_path
        The map file (SQLite).
    processed
        :class:`trackcal.workflows.process.ProcessingResult` of the run (or of one pass).
    run
        The :class:`trackcal.io.run.Run` it came from (metadata, survey).
    parameter_file
        The parameter file it was processed with (hashed into the record);
        None: the parameter set's own provenance or the paper's tables.
    name, started_utc
        Override the run's name and start time (ISO 8601, UTC).
    registration
        :class:`RegistrationOptions`.
    gps_sd_m
        Prior standard deviation of the run's GPS position error [m].

    Returns
    -------
    AddedRun

    Raises
    ------
    RegistrationRejected
        The run does not match the map (nothing is written).
    InputError
        The map file is not a sound map of the run's line (nothing is written).
    """
    started = time.perf_counter()
    path = Path(map_path)
    options = registration or RegistrationOptions(gps_sd_m=max(2.0 * gps_sd_m, 1.0))
    line = line_identity(run)
    spacing = float(processed.milepost_m[1] - processed.milepost_m[0])
    label = f"run {name or run.metadata.name!r}"
    notes: list[str] = []

    # outside the lock: everything that depends on the run alone
    parameter_sha, parameter_name = _parameter_identity(parameter_file, processed)
    run_sha = getattr(run, "sha256", None)
    if run_sha is None and run.path is not None:
        run_sha = run_sha256(run.path)
    anchor = None
    if run.trolley is not None:
        anchor = _trolley_anchor(run, processed, spacing, options)
        notes.append(
            f"anchored on its trolley survey {anchor[2][0]:.1f}-{anchor[2][1]:.1f} m "
            f"(lag {anchor[0]:+.3f} +- {anchor[1]:.3f} m)"
        )
    track = _centreline(processed, TRACK_STEP_M)
    speed_min, speed_max = _speed_range(processed)
    vehicle = run.metadata.vehicle
    vehicle_text = ", ".join(f"{k}={v:g}" for k, v in vehicle.as_dict().items())

    if not path.exists():
        _create(path, line, spacing)
    connection = _open_existing(path)
    try:
        try:
            connection.execute("BEGIN IMMEDIATE")
            the_map = _read(connection, path)
        except sqlite3.DatabaseError as error:
            raise MapFileError(path, f"not a readable line map ({error})") from None
        try:
            _check_new_run(the_map, line, run_sha, parameter_sha, path, label)
            overlaps = _check_geometry(the_map, track, path, label)
            result, correction, correction_sd, status = _correction(
                the_map, processed, anchor, overlaps, options, gps_sd_m, notes, path=path, label=label
            )
            row = _row(
                the_map,
                processed,
                run,
                spacing,
                correction,
                correction_sd,
                anchor,
                track,
                result,
                name=name or run.metadata.name,
                started_utc=_iso_utc(started_utc or getattr(run.metadata, "started_utc", None), path),
                vehicle=vehicle_text,
                parameter_sha=parameter_sha,
                parameter_name=parameter_name,
                run_sha=run_sha,
                speed=(speed_min, speed_max),
                status=status,
                gps_sd_m=gps_sd_m,
                notes=notes,
            )
            _insert(connection, row)
            connection.execute("COMMIT")
        except BaseException:
            if connection.in_transaction:
                connection.execute("ROLLBACK")
            raise
        the_map.rows.append(row)
    finally:
        connection.close()
    return AddedRun(the_map, row["run_id"], result, time.perf_counter() - started, notes)


def _check_new_run(the_map: _Map, line: str, run_sha: str | None, parameter_sha: str, path: Path, label: str) -> None:
    """Raises where the map is of another line or already holds the run with the same parameters."""
    if the_map.meta["line"] != line:
        raise MapFileError(path, f"a map of another line ({the_map.meta['line']}); {label} is of {line}")
    for row in the_map.rows:
        if run_sha is not None and row["run_sha256"] == run_sha and row["parameter_file_sha256"] == parameter_sha:
            raise RegistrationRejected(
                f"{label} is already in map {path} as {row['run_id']!r} (same data, same parameters)",
                reason="duplicate",
                run_id=row["run_id"],
            )


def _parameter_identity(parameter_file: str | Path | None, processed) -> tuple[str, str]:
    """The sha256 and the name the map records for the parameter set a run was processed with."""
    if parameter_file is not None:
        return file_sha256(parameter_file), Path(parameter_file).name
    provenance_sha = (processed.parameters.provenance or {}).get("sha256")
    return str(
        provenance_sha or hashlib.sha256(processed.parameter_source.encode()).hexdigest()
    ), processed.parameter_source


def _correction(
    the_map,
    processed,
    anchor,
    overlaps: bool,
    options: RegistrationOptions,
    gps_sd_m: float,
    notes: list[str],
    *,
    path: Path,
    label: str,
):
    """The run's position correction on its grid: registered to the fused profile where it overlaps the map.

    Returns the registration (None where the run was not registered), the
    correction and its sd [m] per sample, and the run's status in the map;
    appends what was done to ``notes``.
    """
    grid, fused, _ = _internal_fused(the_map)
    result = None
    lag = anchor[0] if anchor else 0.0
    correction = np.full(processed.milepost_m.size, lag)
    correction_sd = np.full(processed.milepost_m.size, anchor[1] if anchor else gps_sd_m)
    status = "anchored" if anchor else "gps"
    if fused is not None and overlaps:
        try:
            result = register_profile(processed.milepost_m, _z(processed), grid, fused.z_mm, options)
        except RegistrationRejected as error:
            raise RegistrationRejected(
                f"{label} rejected by map {path}: {error}",
                reason=error.reason,
                correlation=error.correlation,
                overlap_m=error.overlap_m,
            ) from None
        correction, correction_sd = result.correction_m, result.correction_sd_m
        status = "anchored" if anchor else "registered"
        notes.extend(result.notes)
    elif fused is not None:
        notes.append("no overlap with the map: entered on its own positions")
    return result, correction, correction_sd, status


def _insert(connection: sqlite3.Connection, row: dict[str, Any]) -> None:
    """Append the row inside the open transaction, and its sequence number to the file header."""
    columns = list(ROW_FIELDS) + ["content_sha256"]
    connection.execute(
        f"INSERT INTO runs ({', '.join(columns)}) VALUES ({', '.join('?' for _ in columns)})", [row[c] for c in columns]
    )
    # the number of rows, in the file header: the chain links each row to the one before, so only
    # this finds the last rows removed
    connection.execute(f"PRAGMA user_version = {int(row['seq'])}")


def _row(
    the_map,
    processed,
    run,
    spacing,
    correction,
    correction_sd,
    anchor,
    track,
    result,
    *,
    name,
    started_utc,
    vehicle,
    parameter_sha,
    parameter_name,
    run_sha,
    speed,
    status,
    gps_sd_m,
    notes,
) -> dict[str, Any]:
    map_spacing = the_map.spacing_m
    s = processed.milepost_m
    registered = s + np.nan_to_num(
        correction, nan=float(np.nanmean(correction)) if np.any(np.isfinite(correction)) else 0.0
    )
    first = int(np.ceil(np.nanmin(registered) / map_spacing))
    last = int(np.floor(np.nanmax(registered) / map_spacing))
    grid = np.arange(first, last + 1) * map_spacing
    z = {
        rail: (warp(s, values, correction, grid) if values is not None else None)
        for rail, values in processed.z_mm.items()
    }
    placed_correction = warp(s, correction, correction, grid)
    placed_sd = warp(s, correction_sd, correction, grid)
    seq = len(the_map.rows) + 1
    row: dict[str, Any] = {
        "seq": seq,
        "run_id": f"{seq:04d}-{_slug(name)}",
        "added_utc": _now(),
        "name": str(name),
        "started_utc": started_utc,
        "vehicle": vehicle,
        "parameter_file_sha256": parameter_sha,
        "parameter_file_name": parameter_name,
        "run_sha256": run_sha,
        "direction": processed.positions.direction,
        "speed_min_km_h": _real(speed[0]),
        "speed_max_km_h": _real(speed[1]),
        "line_speed_km_h": _real(processed.line_speed_km_per_h),
        "status": status,
        "correlation": _real(result.correlation) if result else None,
        "correlation_before": _real(result.correlation_before) if result else None,
        "global_lag_m": _real(result.global_lag_m) if result else None,
        "overlap_m": _real(result.overlap_m) if result else None,
        "gps_sd_m": float(gps_sd_m),
        "anchor_lag_m": float(anchor[0]) if anchor else 0.0,
        "survey_start_m": _real(anchor[2][0]) if anchor else None,
        "survey_end_m": _real(anchor[2][1]) if anchor else None,
        "survey_sd_m": _real(anchor[1]) if anchor else None,
        "first_index": first,
        "point_count": int(grid.size),
        "z_left_mm": _blob(z.get("left")),
        "z_right_mm": _blob(z.get("right")),
        "correction_m": _blob(placed_correction),
        "correction_sd_m": _blob(placed_sd),
        "trolley_first_index": int(anchor[3]["first_index"]) if anchor else None,
        "trolley_point_count": int(anchor[3]["left"].size) if anchor else None,
        "trolley_left_mm": _blob(anchor[3]["left"]) if anchor else None,
        "trolley_right_mm": _blob(anchor[3]["right"]) if anchor else None,
        "track_first_index": int(track[0]),
        "track_x_m": _blob(track[1]),
        "track_y_m": _blob(track[2]),
        "notes": json.dumps(list(notes)),
        "previous_sha256": the_map.rows[-1]["content_sha256"] if the_map.rows else "",
    }
    if abs(map_spacing - spacing) > 1e-9:
        notes.append(f"profile resampled from {spacing:g} m to the map's {map_spacing:g} m grid")
        row["notes"] = json.dumps(list(notes))
    row["content_sha256"] = _row_hash(row, the_map.salt)
    return row
