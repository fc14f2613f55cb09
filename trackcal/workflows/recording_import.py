"""``trackcal import``: a logger's accelerations and a GPS log into one run folder (format run/1) with its provenance.

Steps: META.yaml (run.yaml's schema plus each channel's ``source``, see
"Import metadata" in docs/run-format.md) -> the accelerations file (TDMS,
MDF4 or CSV, :mod:`trackcal.io.loggers`) and the GPS log (NMEA 0183, GPX or
CSV) -> units to m/s^2 -> the GPS times on the accelerometer clock -> the run
folder, written whole or not at all (:func:`trackcal.io.run_writer.write_run`
inside :func:`trackcal.io.atomic.atomic_output_dir`), with
``import-provenance.json`` beside run.yaml.

The clock offset ``offset_s`` is the accelerometer-clock time [s from the
first sample] of the first GPS fix kept, so that ``gps.csv t = (GPS time -
first GPS time) + offset_s``. It comes from the files' absolute times where
both have them, else from ``--clock-offset``, else it is estimated from the
signals (:mod:`trackcal.positioning.clock_offset`); an estimate is also made,
as a check, where the files give the offset. An estimated offset aligns the
motion the two instruments saw, so it includes the system delay (GPS time
tags, the acquisition filter): a run imported with it is processed with
``--delay 0``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from trackcal import __version__
from trackcal.errors import InputError
from trackcal.io.accel_stream import ACCEL_PARQUET, AccelWriter
from trackcal.io.atomic import atomic_output_dir, atomic_write_text, file_sha256
from trackcal.io.csv_table import csv_text
from trackcal.io.documents import DuplicateKeyError, load_yaml
from trackcal.io.loggers import GpsLog, LoggerRecording
from trackcal.io.loggers.csv_export import read_accel_csv, read_gps_csv
from trackcal.io.loggers.gpx import read_gpx
from trackcal.io.loggers.mdf import read_mdf
from trackcal.io.loggers.nmea import read_nmea
from trackcal.io.loggers.tdms import read_tdms
from trackcal.io.run import (
    GPS_COLUMNS,
    GPS_CSV,
    RUN_YAML,
    STANDARD_GRAVITY_M_PER_S2,
    AccelRecording,
    GpsFixes,
    Run,
    RunMetadata,
)
from trackcal.io.fields import check_keys, number
from trackcal.io.run_reader import metadata_from_document
from trackcal.io.run_writer import run_yaml_text, write_run
from trackcal.io.text import read_utf8
from trackcal.positioning.clock_offset import (
    ClockOffsetEstimate,
    estimate_clock_offset,
    speed_from_positions,
    speeds_from_axle_lag,
)

__all__ = [
    "ImportOptions",
    "ImportResult",
    "ImportMetadata",
    "read_import_metadata",
    "import_recording",
    "PROVENANCE_FILE",
    "ACCEL_SUFFIXES",
    "GPS_SUFFIXES",
    "PARQUET_ROWS",
]

PROVENANCE_FILE = "import-provenance.json"
ACCEL_SUFFIXES = {".tdms": "TDMS", ".mf4": "MDF4", ".mdf": "MDF4", ".csv": "CSV"}
GPS_SUFFIXES = {".nmea": "NMEA", ".txt": "NMEA", ".log": "NMEA", ".gpx": "GPX", ".csv": "CSV"}
#: From this many samples on the accelerations are written as accel.parquet (about 2.8 h at 100 Hz; a day of service).
PARQUET_ROWS = 1_000_000
#: Rows per Parquet row group (as ``trackcal convert`` writes them: about 10 MB of five float64 columns).
_ROW_GROUP_ROWS = 262_144
#: Relative difference between the file's sample rate and META's ``sample_rate_hz`` above which the import is refused.
RATE_TOLERANCE = 0.005
#: An estimate (the check) further than this many sigma plus 0.05 s from the files' offset is reported as disagreeing.
CHECK_SIGMAS = 4.0
_CHANNEL_KEYS = ("axle", "rail", "source", "sensitivity_mV_per_g")
_UNITS = {
    "g": "g",
    "gn": "g",
    "g0": "g",
    "m/s^2": "m/s^2",
    "m/s²": "m/s^2",
    "m/s2": "m/s^2",
    "m s^-2": "m/s^2",
    "m/s/s": "m/s^2",
    "mv": "mV",
    "v": "V",
}


@dataclass(frozen=True)
class ImportMetadata:
    """META.yaml: the run's metadata, and per channel name its ``source`` and optional ``sensitivity_mV_per_g``."""

    path: Path
    metadata: RunMetadata
    sources: dict[str, str]
    sensitivities_mV_per_g: dict[str, float]


@dataclass(frozen=True)
class ImportOptions:
    """``clock_offset_s``: given offset [s] (see the module docstring), None: from the files or estimated.

    ``check_offset``: estimate the offset from the signals also where the
    files give it, and report both.
    """

    clock_offset_s: float | None = None
    check_offset: bool = True


@dataclass
class ImportResult:
    path: Path
    rows: int
    fixes: int
    accel_file: str
    clock: dict[str, Any]
    gps_counts: dict[str, int]
    notes: list[str] = field(default_factory=list)
    outside: int = 0  # GPS fixes outside the accelerations' time span, left out


def read_import_metadata(path: str | Path) -> ImportMetadata:
    """Read META.yaml: run.yaml's schema, each channel with ``source`` and (for mV or V) ``sensitivity_mV_per_g``.

    Errors name META.yaml and the key; the run.yaml part is checked by
    :func:`trackcal.io.run_reader.read_metadata` itself.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "the import metadata file (META.yaml) does not exist")
    text = read_utf8(path)
    try:
        document = load_yaml(text)
    except DuplicateKeyError as error:
        raise InputError(path, f"key {error.key!r} appears twice (line {error.line})", column=str(error.key)) from None
    except Exception as error:  # yaml.YAMLError and its marks
        raise InputError(path, f"not valid YAML: {error}") from None
    channels = ((document or {}).get("accelerometers") or {}).get("channels") if isinstance(document, dict) else None
    sources, sensitivities = {}, {}
    if isinstance(channels, dict):
        for name, entry in channels.items():
            key = f"accelerometers.channels.{name}"
            if not isinstance(entry, dict):
                continue  # read_metadata says what is wrong
            check_keys(entry, _CHANNEL_KEYS, path, key)
            source = entry.pop("source", None)
            if not isinstance(source, str) or not source.strip():
                raise InputError(
                    path,
                    f"channel {name!r} needs a source: the TDMS group/channel, the MDF4 channel name or the "
                    f"CSV column it is read from, got {source!r}",
                    column=f"{key}.source",
                )
            if source.strip() in sources.values():
                other = next(channel for channel, given in sources.items() if given == source.strip())
                raise InputError(
                    path,
                    f"channels {other!r} and {name!r} both name the source {source.strip()!r}",
                    column=f"{key}.source",
                )
            sources[str(name)] = source.strip()
            if "sensitivity_mV_per_g" in entry:
                sensitivities[str(name)] = number(
                    entry.pop("sensitivity_mV_per_g"), path, f"{key}.sensitivity_mV_per_g", positive=True
                )
    metadata = metadata_from_document(document, path)  # run.yaml's schema, the import's own keys taken out
    if "name" not in document:
        metadata = dataclasses.replace(metadata, name=path.stem)
    return ImportMetadata(path, metadata, sources, sensitivities)


def _read_accelerations(path: Path, meta: ImportMetadata) -> LoggerRecording:
    kind = ACCEL_SUFFIXES.get(path.suffix.lower())
    sources = [meta.sources[channel.name] for channel in meta.metadata.accelerometers.channels]
    if kind == "TDMS":
        return read_tdms(path, sources)
    if kind == "MDF4":
        return read_mdf(path, sources)
    if kind == "CSV":
        return read_accel_csv(path, sources, meta.metadata.accelerometers.sample_rate_hz)
    raise InputError(
        path,
        f"unknown kind of accelerations file {path.suffix!r}: trackcal reads {', '.join(sorted(ACCEL_SUFFIXES))}",
    )


def _read_gps(path: Path) -> GpsLog:
    kind = GPS_SUFFIXES.get(path.suffix.lower())
    if kind == "NMEA":
        return read_nmea(path)
    if kind == "GPX":
        return read_gpx(path)
    if kind == "CSV":
        return read_gps_csv(path)
    raise InputError(
        path,
        f"unknown kind of GPS file {path.suffix!r}: trackcal reads {', '.join(sorted(GPS_SUFFIXES))} "
        "(NMEA 0183 logs as .nmea, .txt or .log)",
    )


def _channel_scales(recording: LoggerRecording, meta: ImportMetadata) -> list[dict[str, Any]]:
    """Per run channel: the unit used, where it came from, and the factor to m/s^2."""
    choices = []
    for channel in meta.metadata.accelerometers.channels:
        source = meta.sources[channel.name]
        held = recording.channels[source]
        given = held.unit
        unit_text = given if given is not None else meta.metadata.accelerometers.units
        unit = _UNITS.get(unit_text.strip().lower()) if unit_text.strip() not in ("mV", "V") else unit_text.strip()
        if unit is None:
            raise InputError(
                recording.path,
                f"channel {source!r} (run channel {channel.name!r}) has the unit {unit_text!r}, "
                "which trackcal does not know: it reads g, m/s^2, and mV or V with a sensitivity",
                column=source,
            )
        sensitivity = meta.sensitivities_mV_per_g.get(channel.name)
        if unit in ("mV", "V"):
            if sensitivity is None:
                raise InputError(
                    meta.path,
                    f"channel {channel.name!r} is in {unit} in {recording.path.name}: give its sensitivity_mV_per_g",
                    column=f"accelerometers.channels.{channel.name}.sensitivity_mV_per_g",
                )
            per_g = (1.0 if unit == "mV" else 1000.0) / sensitivity
            factor = per_g * STANDARD_GRAVITY_M_PER_S2
        else:
            factor = STANDARD_GRAVITY_M_PER_S2 if unit == "g" else 1.0
        choices.append(
            {
                "channel": channel.name,
                "source": source,
                "unit_in_file": given,
                "unit_used": unit,
                "unit_from": "file" if given is not None else "META.yaml accelerometers.units",
                "sensitivity_mV_per_g": sensitivity if unit in ("mV", "V") else None,
                "factor_to_m_per_s2": factor,
                "properties": held.properties,
            }
        )
    return choices


def _sample_rate(recording: LoggerRecording, meta: ImportMetadata) -> tuple[float, str]:
    stated = meta.metadata.accelerometers.sample_rate_hz
    if not math.isfinite(recording.increment_s):
        return stated, f"the file has no time increment: META.yaml's sample_rate_hz {stated!r} Hz"
    rate = 1.0 / recording.increment_s
    if abs(rate - stated) > RATE_TOLERANCE * stated:
        raise InputError(
            recording.path,
            f"the file's sample rate {rate:.6g} Hz ({recording.time_base}) differs from META.yaml's "
            f"sample_rate_hz {stated:g} Hz",
            column="time base",
        )
    if abs(rate - stated) <= 1e-9 * stated:
        return stated, f"the file's increment {recording.increment_s!r} s agrees with META.yaml's {stated!r} Hz"
    return rate, f"the file's rate {rate!r} Hz (META.yaml says {stated!r} Hz; the file's own time base is kept)"


def _axle_pairs(metadata: RunMetadata, accelerations: dict[str, np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
    pairs = []
    for rail in ("left", "right"):
        on_rail = metadata.accelerometers.channels_of(rail)
        if len(on_rail) >= 2:
            pairs.append((accelerations[on_rail[0].name], accelerations[on_rail[1].name]))
    return pairs


def _gps_speed(gps: GpsLog) -> tuple[np.ndarray, str]:
    if gps.speed_m_per_s is not None and np.isfinite(gps.speed_m_per_s).sum() >= 0.5 * gps.fixes:
        return gps.speed_m_per_s, "the receiver's speed over ground"
    return (
        speed_from_positions(gps.time_s, gps.latitude_deg, gps.longitude_deg),
        "the speed of the positions (4 s line fits)",
    )


def _estimate(
    metadata: RunMetadata, rate_hz: float, accelerations: dict[str, np.ndarray], gps: GpsLog, around: float | None
) -> tuple[ClockOffsetEstimate | None, str]:
    pairs = _axle_pairs(metadata, accelerations)
    if not pairs:
        return None, "no rail has two axles' channels: the offset cannot be estimated from the inter-axle delay"
    duration_s = pairs[0][0].size / rate_hz
    # a day of service has far more speed changes than the fit needs: at most about 40 000 windows
    axle = speeds_from_axle_lag(rate_hz, pairs, metadata.vehicle.wheelbase_m, hop_s=max(0.25, duration_s / 40_000))
    speed, speed_source = _gps_speed(gps)
    relative = gps.time_s - gps.time_s[0]
    try:
        if around is None:
            estimate = estimate_clock_offset(axle, relative, speed)
        else:
            estimate = estimate_clock_offset(axle, relative, speed, search_s=2.0, around_s=around)
    except ValueError as error:
        return None, str(error)
    return estimate, (f"inter-axle delay speed (wheelbase {metadata.vehicle.wheelbase_m!r} m) against {speed_source}")


def _offset_from_files(recording: LoggerRecording, gps: GpsLog, clock: dict[str, Any]) -> float | None:
    """The offset [s] the files' own times give (None where one lacks an absolute time); recorded in ``clock``."""
    first = gps.utc(0)
    files_offset = None
    if first is not None and recording.start_utc is not None:
        files_offset = (first - recording.start_utc).total_seconds()  # exact to the microsecond
        clock["from_files_s"] = files_offset
    elif gps.seconds_of_day and recording.start_utc is not None:
        start = recording.start_utc
        start_of_day = start.hour * 3600 + start.minute * 60 + start.second + start.microsecond * 1e-6
        # no date in the log: the fix nearest in time of day to the logger's start, within half a day either way
        files_offset = (float(gps.time_s[0]) - start_of_day + 43200.0) % 86400.0 - 43200.0
        clock["from_files_s"] = files_offset
        clock["date"] = (
            f"the GPS log has no date (no RMC): its times of day are taken on the logger's UTC day "
            f"{start.date().isoformat()}, the nearer day where they are 12 h or more apart"
        )
    return files_offset


def _estimate_entry(estimate, how: str) -> dict[str, Any]:
    """The log's entry on the offset estimated from the signals: the estimate and its method, or why it failed."""
    if not estimate:
        return {"failed": how}
    return {
        "offset_s": estimate.offset_s,
        "uncertainty_s": estimate.uncertainty_s,
        "method": how,
        "speed_scale": estimate.speed_scale,
        "windows": estimate.windows_used,
        "residual_rms_m_per_s": estimate.residual_rms_m_per_s,
    }


def _clock(
    recording: LoggerRecording,
    gps: GpsLog,
    options: ImportOptions,
    metadata: RunMetadata,
    rate_hz: float,
    accelerations: dict[str, np.ndarray],
) -> dict[str, Any]:
    """The offset [s] (accelerometer time of the first GPS fix) and how it was found, with its uncertainty."""
    first = gps.utc(0)
    first_text = first.isoformat() if first is not None else f"{gps.time_s[0]!r} s"
    clock: dict[str, Any] = {
        "first_fix_gps_time": first_text,
        "gps_times": "UTC" if gps.absolute else "the GPS log's own seconds",
        "accelerometer_start_utc": recording.start_utc.isoformat() if recording.start_utc else None,
        "leap_seconds": (
            "none applied by trackcal: the GPS times are UTC as the receiver gives them, "
            "the logger's are taken as its file states them (TDMS: UTC; MDF4: UTC from its "
            "header's offsets)"
        ),
    }
    files_offset = _offset_from_files(recording, gps, clock)
    estimate = None
    if (options.clock_offset_s is None and files_offset is None) or options.check_offset:
        estimate, how = _estimate(
            metadata,
            rate_hz,
            accelerations,
            gps,
            files_offset if options.clock_offset_s is None else options.clock_offset_s,
        )
        clock["estimate"] = _estimate_entry(estimate, how)
    if options.clock_offset_s is not None:
        clock.update(
            method="given (--clock-offset)",
            offset_s=float(options.clock_offset_s),
            uncertainty_s=None,
            uncertainty="as given: trackcal does not know it",
        )
    elif files_offset is not None:
        clock.update(
            method="the files' absolute times" if "date" not in clock else "the files' times of day",
            offset_s=files_offset,
            uncertainty_s=None,
            uncertainty=(
                "the two clocks' synchronisation to UTC, which the files do not state; the estimate from "
                "the signals is the check"
            ),
        )
    elif estimate is not None:
        clock.update(
            method="estimated from the signals",
            offset_s=estimate.offset_s,
            uncertainty_s=estimate.uncertainty_s,
            uncertainty="1 sigma of the fit; the offset includes the system delay: process with --delay 0",
        )
    else:
        missing = [
            name
            for name, has in ((recording.path.name, recording.start_utc is not None), (gps.path.name, gps.absolute))
            if not has
        ]
        raise InputError(
            recording.path,
            f"the clocks cannot be aligned: no absolute time in {' and '.join(missing)}, and the "
            f"offset cannot be estimated ({clock['estimate']['failed']}); give --clock-offset SECONDS",
        )
    if files_offset is not None and estimate is not None and options.clock_offset_s is None:
        difference = estimate.offset_s - files_offset
        clock["check"] = (
            f"the estimate differs from the files' offset by {difference:+.3f} s "
            f"(+- {estimate.uncertainty_s:.3f} s); that difference is the system delay plus any clock error"
        )
        clock["check_agrees"] = bool(abs(difference) <= CHECK_SIGMAS * estimate.uncertainty_s + 0.05)
    return clock


def _fixes_on_accelerometer_clock(gps: GpsLog, offset_s: float, duration_s: float) -> tuple[GpsFixes, dict[str, Any]]:
    time_s = gps.time_s - gps.time_s[0] + offset_s
    inside = (time_s >= 0.0) & (time_s <= duration_s)
    if inside.sum() < 2:
        raise InputError(
            gps.path,
            f"the GPS log and the accelerations do not overlap in time: the fixes fall at "
            f"{time_s[0]:.3f} ... {time_s[-1]:.3f} s of the accelerometer clock, the accelerations "
            f"span 0 ... {duration_s:.3f} s",
        )
    altitude = gps.altitude_m[inside].copy()
    finite = np.isfinite(altitude)
    filled = int((~finite).sum())
    if filled and finite.any():
        altitude[~finite] = np.interp(time_s[inside][~finite], time_s[inside][finite], altitude[finite])
    elif filled:
        altitude[:] = 0.0
    fixes = GpsFixes(time_s[inside], gps.latitude_deg[inside], gps.longitude_deg[inside], altitude)
    return fixes, {
        "fixes_in_log": gps.fixes,
        "fixes_written": int(inside.sum()),
        "outside_the_recording": int((~inside).sum()),
        "altitudes_filled": filled,
    }


def _write(out: Path, run: Run, provenance: dict[str, Any], parquet: bool) -> None:
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError(
            out, "the output exists and is not an empty folder; import writes a new run folder and replaces nothing"
        )
    with atomic_output_dir(out) as staging:
        if parquet:
            names = [channel.name for channel in run.metadata.accelerometers.channels]
            scale = 1.0 / STANDARD_GRAVITY_M_PER_S2 if run.metadata.accelerometers.units == "g" else 1.0
            with AccelWriter(staging / ACCEL_PARQUET, ["t"] + names) as writer:
                for first in range(
                    0, run.accel.time_s.size, _ROW_GROUP_ROWS
                ):  # a row group at a time: no second copy of the day
                    rows = slice(first, first + _ROW_GROUP_ROWS)
                    writer.write([run.accel.time_s[rows]] + [run.accel.channels[name][rows] * scale for name in names])
            atomic_write_text(staging / RUN_YAML, run_yaml_text(run.metadata))
            gps = run.gps
            atomic_write_text(
                staging / GPS_CSV,
                csv_text(GPS_COLUMNS, [gps.time_s, gps.latitude_deg, gps.longitude_deg, gps.altitude_m], finite=True),
            )
        else:
            write_run(
                run, staging, overwrite=True
            )  # an empty folder: the run writer stages and renames in its own turn
        atomic_write_text(
            staging / PROVENANCE_FILE, json.dumps(provenance, indent=2, ensure_ascii=False, default=str) + "\n"
        )


def import_recording(
    accel: str | Path, gps: str | Path, meta: str | Path, out: str | Path, options: ImportOptions = ImportOptions()
) -> ImportResult:
    """Import a logger's accelerations and a GPS log into the run folder ``out`` (see the module docstring).

    Raises
    ------
    InputError
        Any file that cannot give a run (naming the file and the place);
        nothing is written then.
    """
    accel, gps_path, meta_path, out = Path(accel), Path(gps), Path(meta), Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputError(
            out, "the output exists and is not an empty folder; import writes a new run folder and replaces nothing"
        )
    described = read_import_metadata(meta_path)
    log = _read_gps(gps_path)  # first: what parsing the log holds is freed before a day of accelerations comes in
    recording = _read_accelerations(accel, described)
    scales = _channel_scales(recording, described)
    rate_hz, rate_note = _sample_rate(recording, described)
    channels = {}
    for choice in scales:
        values = recording.channels[choice["source"]].values
        if values.flags.writeable:
            values *= choice["factor_to_m_per_s2"]  # in place: a day of service holds no second copy
        else:
            values = values * choice["factor_to_m_per_s2"]
        channels[choice["channel"]] = values
    recording.channels = {}
    rows = next(iter(channels.values())).size
    time_s = np.arange(rows, dtype=np.float64) / rate_hz
    clock = _clock(recording, log, options, described.metadata, rate_hz, channels)
    fixes, gps_summary = _fixes_on_accelerometer_clock(log, clock["offset_s"], float(time_s[-1]))
    metadata = described.metadata
    accelerometers = dataclasses.replace(metadata.accelerometers, sample_rate_hz=rate_hz)
    started = metadata.started_utc if metadata.started_utc is not None else recording.start_utc
    metadata = dataclasses.replace(metadata, accelerometers=accelerometers, started_utc=started)
    run = Run(metadata=metadata, accel=AccelRecording(time_s, channels), gps=fixes)
    parquet = rows >= PARQUET_ROWS
    provenance = _provenance(
        accel, gps_path, meta_path, recording, log, scales, rate_note, clock, gps_summary, parquet, rows
    )
    _write(out, run, provenance, parquet)
    return ImportResult(
        out,
        rows,
        gps_summary["fixes_written"],
        "accel.parquet" if parquet else "accel.csv",
        clock,
        log.counts,
        log.notes,
        gps_summary["outside_the_recording"],
    )


def _provenance(
    accel: Path,
    gps_path: Path,
    meta_path: Path,
    recording: LoggerRecording,
    log: GpsLog,
    scales,
    rate_note: str,
    clock: dict,
    gps_summary: dict,
    parquet: bool,
    rows: int,
) -> dict[str, Any]:
    return {
        "made_by": f"trackcal {__version__} import",
        "sources": [
            {"role": role, "path": str(path), "sha256": file_sha256(path), "bytes": path.stat().st_size}
            for role, path in (("accelerations", accel), ("gps", gps_path), ("metadata", meta_path))
        ],
        "accelerations": {
            "format": recording.format,
            "time_base": recording.time_base,
            "sample_rate": rate_note,
            "rows": rows,
            "channels": scales,
            "notes": recording.notes,
            "written_as": "accel.parquet" if parquet else "accel.csv",
            "why": (
                f"{rows} rows >= {PARQUET_ROWS}: a long recording goes to Parquet"
                if parquet
                else f"{rows} rows < {PARQUET_ROWS}: CSV"
            ),
        },
        "gps": {
            "format": log.format,
            "sentences_used": log.sentences,
            "counts": log.counts,
            "notes": log.notes,
            **gps_summary,
        },
        "clock": clock,
    }
