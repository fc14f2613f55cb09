"""A run folder written as loggers write it: TDMS + NMEA 0183 or MDF4 + GPX, with the META.yaml that imports it back.

For the demo's default line (its recording as a logger pair), the tests
(files the libraries themselves write: npTDMS's ``TdmsWriter``, asammdf's
``MDF.append``/``save``, gpxpy; NMEA sentences composed here with their
checksums) and the import benchmark.

The accelerometer clock starts at ``start_utc``; a GPS fix at run time t is
stamped ``start_utc + t`` (UTC), so importing the pair with the files' own
times gives back the run's clock. The speed over ground of RMC is the
speed of the fixes' positions (:func:`trackcal.positioning.clock_offset.speed_from_positions`)
unless ``speeds_m_per_s`` are given. GGA altitudes are written above mean sea
level with ``geoid_separation_m`` beside them (their sum is gps.csv's
ellipsoidal height).
"""

from __future__ import annotations

import argparse
import datetime
import math
from dataclasses import dataclass
from functools import reduce
from pathlib import Path

import gpxpy.gpx
import numpy as np
import yaml

from trackcal.io.atomic import atomic_write_text
from trackcal.io.documents import load_yaml
from trackcal.io.loggers import mdf, tdms
from trackcal.io.run import RUN_YAML, STANDARD_GRAVITY_M_PER_S2, Run
from trackcal.io.run_reader import read_run
from trackcal.io.text import read_utf8
from trackcal.positioning.clock_offset import speed_from_positions

__all__ = [
    "LoggerFiles",
    "DEFAULT_START_UTC",
    "export_run",
    "nmea_sentence",
    "nmea_lines",
    "write_tdms",
    "write_mdf",
    "write_gpx",
    "write_meta",
]

DEFAULT_START_UTC = datetime.datetime(2026, 3, 14, 7, 12, 0, tzinfo=datetime.timezone.utc)
TDMS_GROUP = "Accelerations"
_KNOT_M_PER_S = 1852.0 / 3600.0
#: Samples per TDMS segment: a logger writes its file in pieces (one per second or so), not in one block.
SEGMENT_SAMPLES = 100_000


@dataclass(frozen=True)
class LoggerFiles:
    accel: Path
    gps: Path
    meta: Path


def nmea_sentence(body: str) -> str:
    """``$BODY*HH``: the sentence with its checksum (XOR of the characters between ``$`` and ``*``)."""
    return f"${body}*{reduce(lambda value, char: value ^ ord(char), body, 0):02X}"


def _angle(value_deg: float, positive: str, negative: str, degree_digits: int) -> tuple[str, str]:
    hemisphere = positive if value_deg >= 0 else negative
    value = abs(value_deg)
    degrees = int(value)
    minutes = (value - degrees) * 60.0
    if round(minutes, 7) >= 60.0:
        degrees, minutes = degrees + 1, 0.0
    return f"{degrees:0{degree_digits}d}{minutes:010.7f}", hemisphere


def nmea_lines(
    time_utc_s: np.ndarray,
    latitude_deg,
    longitude_deg,
    altitude_m,
    speed_m_per_s,
    *,
    geoid_separation_m: float = 49.5,
    sentences: tuple[str, ...] = ("GGA", "RMC"),
) -> list[str]:
    """NMEA 0183 sentences (GGA, RMC and/or VTG per fix) for fixes at POSIX times ``time_utc_s`` (UTC)."""
    lines = []
    for when, lat, lon, alt, speed in zip(time_utc_s, latitude_deg, longitude_deg, altitude_m, speed_m_per_s):
        moment = datetime.datetime.fromtimestamp(round(float(when), 3), datetime.timezone.utc)
        clock = f"{moment:%H%M%S}.{moment.microsecond // 1000:03d}"
        latitude, north = _angle(lat, "N", "S", 2)
        longitude, east = _angle(lon, "E", "W", 3)
        for kind in sentences:
            if kind == "GGA":
                body = (
                    f"GPGGA,{clock},{latitude},{north},{longitude},{east},1,08,0.9,{alt - geoid_separation_m:.3f},M,"
                    f"{geoid_separation_m:.1f},M,,"
                )
            elif kind == "RMC":
                body = (
                    f"GPRMC,{clock},A,{latitude},{north},{longitude},{east},{speed / _KNOT_M_PER_S:.3f},0.0,"
                    f"{moment:%d%m%y},,,A"
                )
            else:
                body = f"GPVTG,0.0,T,,M,{speed / _KNOT_M_PER_S:.3f},N,{speed * 3.6:.3f},K,A"
            lines.append(nmea_sentence(body))
    return lines


def _channel_sources(run: Run) -> dict[str, str]:
    return {channel.name: f"AI{index}" for index, channel in enumerate(run.metadata.accelerometers.channels)}


def write_tdms(
    run: Run,
    path: str | Path,
    *,
    start_utc: datetime.datetime | None,
    unit: str = "g",
    sensitivity_mV_per_g: float | None = None,
) -> dict[str, str]:
    """The run's accelerations as TDMS (group ``Accelerations``, channels ``AI0``...) in ``unit`` (g, m/s^2 or mV).

    Returns the META ``source`` of each run channel.
    """
    factor = {"g": 1.0 / STANDARD_GRAVITY_M_PER_S2, "m/s^2": 1.0}.get(unit)
    if unit == "mV" and sensitivity_mV_per_g is not None:
        factor = sensitivity_mV_per_g / STANDARD_GRAVITY_M_PER_S2
    if factor is None:
        raise ValueError(f"unit must be 'g', 'm/s^2' or 'mV' (with sensitivity_mV_per_g), got {unit!r}")
    names = _channel_sources(run)
    increment = 1.0 / run.metadata.accelerometers.sample_rate_hz
    start = np.datetime64(start_utc.astimezone(datetime.timezone.utc).replace(tzinfo=None), "us") if start_utc else None
    channels = {channel: run.accel.channels[name] * factor for name, channel in names.items()}
    tdms.write_tdms(
        path,
        TDMS_GROUP,
        channels,
        increment_s=increment,
        unit=unit,
        start=start,
        name=run.metadata.name,
        segment_samples=SEGMENT_SAMPLES,
    )
    return {name: f"{TDMS_GROUP}/{channel}" for name, channel in names.items()}


def write_mdf(run: Run, path: str | Path, *, start_utc: datetime.datetime, unit: str = "m/s^2") -> dict[str, str]:
    """The run's accelerations as MDF4: data group 0 the channels ``AI0``..., data group 1 a status channel at 1 Hz."""
    factor = 1.0 / STANDARD_GRAVITY_M_PER_S2 if unit == "g" else 1.0
    names = _channel_sources(run)
    channels = {channel: run.accel.channels[name] * factor for name, channel in names.items()}
    mdf.write_mdf(path, channels, run.accel.time_s - run.accel.time_s[0], unit=unit, start_utc=start_utc)
    return dict(names)


def write_gpx(time_utc_s, latitude_deg, longitude_deg, altitude_m, path: str | Path, *, name: str = "run") -> None:
    """Fixes as one GPX 1.1 track (times in UTC, ``ele`` the ellipsoidal height as gps.csv holds it)."""
    document = gpxpy.gpx.GPX()
    track = gpxpy.gpx.GPXTrack(name=name)
    segment = gpxpy.gpx.GPXTrackSegment()
    for when, lat, lon, alt in zip(time_utc_s, latitude_deg, longitude_deg, altitude_m):
        moment = datetime.datetime.fromtimestamp(round(float(when), 3), datetime.timezone.utc)
        segment.points.append(
            gpxpy.gpx.GPXTrackPoint(float(lat), float(lon), elevation=round(float(alt), 3), time=moment)
        )
    track.segments.append(segment)
    document.tracks.append(track)
    atomic_write_text(Path(path), document.to_xml(version="1.1"))


def write_meta(
    run_folder: Path, path: Path, sources: dict[str, str], *, units: str, sensitivity_mV_per_g: float | None = None
) -> None:
    """META.yaml: the run's run.yaml with each channel's ``source`` (and units as the logger file holds them)."""
    document = load_yaml(read_utf8(run_folder / RUN_YAML))
    accelerometers = document["accelerometers"]
    accelerometers["units"] = "g" if units in ("g", "mV") else units
    for name, entry in accelerometers["channels"].items():
        entry["source"] = sources[name]
        if sensitivity_mV_per_g is not None:
            entry["sensitivity_mV_per_g"] = sensitivity_mV_per_g
    document.pop("started_utc", None)  # the logger's file says when it started
    atomic_write_text(
        path,
        "# trackcal import metadata (see 'Import metadata' in docs/run-format.md)\n"
        + yaml.safe_dump(document, sort_keys=False, allow_unicode=True),
    )


def export_run(
    run_folder: str | Path,
    out: str | Path,
    *,
    kind: str = "tdms+nmea",
    start_utc: datetime.datetime = DEFAULT_START_UTC,
    speeds_m_per_s: np.ndarray | None = None,
    unit: str = "g",
    sensitivity_mV_per_g: float | None = None,
    absolute_start: bool = True,
) -> LoggerFiles:
    """Write the run folder's recording to ``out``: ``recording.tdms`` + ``gps.nmea``, or ``.mf4`` + ``gps.gpx``.

    ``absolute_start`` False writes a TDMS without ``wf_start_time`` (a
    logger without a clock: the offset must then be estimated or given).
    """
    folder, out = Path(run_folder), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    run = read_run(folder)
    gps = run.gps
    stamps = start_utc.timestamp() + gps.time_s
    if kind == "tdms+nmea":
        accel = out / "recording.tdms"
        sources = write_tdms(
            run,
            accel,
            start_utc=start_utc if absolute_start else None,
            unit=unit,
            sensitivity_mV_per_g=sensitivity_mV_per_g,
        )
        speeds = (
            speed_from_positions(gps.time_s, gps.latitude_deg, gps.longitude_deg)
            if speeds_m_per_s is None
            else speeds_m_per_s
        )
        speeds = np.where(np.isfinite(speeds), speeds, 0.0)
        gps_path = out / "gps.nmea"
        lines = nmea_lines(stamps, gps.latitude_deg, gps.longitude_deg, gps.altitude_m, speeds)
        atomic_write_text(gps_path, "\r\n".join(lines) + "\r\n")
    elif kind == "mdf4+gpx":
        accel = out / "recording.mf4"
        sources = write_mdf(run, accel, start_utc=start_utc, unit=unit)
        gps_path = out / "gps.gpx"
        write_gpx(stamps, gps.latitude_deg, gps.longitude_deg, gps.altitude_m, gps_path, name=run.metadata.name)
    else:
        raise ValueError(f"kind must be 'tdms+nmea' or 'mdf4+gpx', got {kind!r}")
    meta = out / "META.yaml"
    write_meta(folder, meta, sources, units=unit, sensitivity_mV_per_g=sensitivity_mV_per_g)
    if not math.isfinite(float(stamps[0])):
        raise ValueError("the GPS times are not finite")
    return LoggerFiles(accel, gps_path, meta)


def main(argv: list[str] | None = None) -> int:
    """``python -m trackcal.workflows.recording_export RUN OUT [--kind KIND]``: makes the default line's logger/."""
    parser = argparse.ArgumentParser(description="write a run folder's recording as a logger's files (and META.yaml)")
    parser.add_argument("run", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--kind", choices=("tdms+nmea", "mdf4+gpx"), default="tdms+nmea")
    args = parser.parse_args(argv)
    files = export_run(args.run, args.out, kind=args.kind)
    print(f"wrote {files.accel}, {files.gps}, {files.meta}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
