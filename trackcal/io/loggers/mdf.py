"""ASAM MDF4 files (asammdf): channels by name (``NAME@GROUP`` where several data groups hold one name), master time.

The time base is each channel's master channel (seconds from the header's
start time). The header's start time is absolute; MDF4 stores it as UTC
nanoseconds with the time zone and daylight saving offsets beside it
(time flags bit 0 set: the recorder stored local time without offsets). A
start in local time without offsets cannot be put in UTC and is reported
as no absolute start (said, not guessed).
"""

from __future__ import annotations

import datetime
from pathlib import Path

import numpy as np
from asammdf import MDF, Signal

from trackcal.errors import InputError
from trackcal.io.loggers import LoggerChannel, LoggerRecording
from trackcal.model.names import did_you_mean

__all__ = ["read_mdf", "write_mdf"]

#: Largest deviation of a master time step from the median step, as a fraction of it.
_STEP_TOLERANCE = 0.01
_LOCAL_TIME_FLAG = 0x01
_OFFSETS_VALID_FLAG = 0x02


def read_mdf(path: str | Path, sources: list[str]) -> LoggerRecording:
    """Read the channels ``sources`` (``"NAME"``, or ``"NAME@GROUP"`` with the data group's 0-based index).

    Raises
    ------
    InputError
        Not an MDF file; a channel missing, or in several data groups
        without ``@GROUP``; channels of different or non-uniform time bases.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "the accelerations file does not exist")
    try:
        mdf = MDF(path)
    except Exception as error:  # asammdf raises bare Exceptions and MdfException on a damaged file
        raise InputError(path, f"not a readable MDF file ({type(error).__name__}: {error})") from None
    try:
        notes = [f"MDF version {mdf.version}, {len(mdf.groups)} data group(s)"]
        channels: dict[str, LoggerChannel] = {}
        masters = {}
        for source in sources:
            group, index = _locate(path, mdf, source)
            signal = mdf.get(group=group, index=index, raw=False)
            values = np.asarray(signal.samples, dtype=np.float64)
            unit = str(signal.unit) if signal.unit else None
            channels[source] = LoggerChannel(
                source,
                values,
                unit,
                {"data_group": group, "channel_index": index, "comment": str(signal.comment or "")},
            )
            masters[source] = np.asarray(signal.timestamps, dtype=np.float64)
        groups = sorted({channel.properties["data_group"] for channel in channels.values()})
        notes.append(f"channels read from data group(s) {', '.join(map(str, groups))}")
        start, start_note = _start_time(mdf)
        notes.append(start_note)
    finally:
        mdf.close()
    increment, first = _time_base(path, masters)
    start_utc = None if start is None else start + datetime.timedelta(seconds=first)
    time_base = f"master channel: first sample at {first!r} s from the header's start, step {increment!r} s"
    return LoggerRecording(
        path=path,
        format="MDF4",
        channels=channels,
        increment_s=increment,
        start_utc=start_utc,
        time_base=time_base,
        notes=notes,
    )


def _locate(path: Path, mdf: MDF, source: str) -> tuple[int, int]:
    name, _, group_text = source.partition("@")
    occurrences = mdf.channels_db.get(name, ())
    if not occurrences:
        known = [key for key in mdf.channels_db if key != "time"]
        raise InputError(
            path,
            f"channel {name!r} is missing from the file{did_you_mean(name, known)} "
            f"(channels present: {', '.join(known) or 'none'})",
            column=source,
        )
    if group_text:
        try:
            group = int(group_text)
        except ValueError:
            raise InputError(
                path, f"data group {group_text!r} of source {source!r} is not a whole number", column=source
            ) from None
        for found_group, index in occurrences:
            if found_group == group:
                return found_group, index
        raise InputError(
            path,
            f"channel {name!r} is not in data group {group}; it is in {', '.join(str(g) for g, _ in occurrences)}",
            column=source,
        )
    if len(occurrences) > 1:
        groups = ", ".join(str(g) for g, _ in occurrences)
        raise InputError(
            path,
            f"channel {name!r} is in several data groups ({groups}); name one as '{name}@{occurrences[0][0]}'",
            column=source,
        )
    return occurrences[0]


def _start_time(mdf: MDF) -> tuple[datetime.datetime | None, str]:
    header = mdf.header
    flags = int(getattr(header, "time_flags", 0) or 0)
    if flags & _LOCAL_TIME_FLAG and not flags & _OFFSETS_VALID_FLAG:
        return None, (
            "header start time is local time without time zone offsets (MDF4 time flags "
            f"{flags}): not used as an absolute time"
        )
    start = header.start_time
    if start.tzinfo is None:
        return None, f"header start time {start.isoformat()} has no time zone: not used as an absolute time"
    start = start.astimezone(datetime.timezone.utc)
    return start, f"header start time {start.isoformat()} (UTC; MDF4 time flags {flags})"


def _time_base(path: Path, masters: dict[str, np.ndarray]) -> tuple[float, float]:
    reference_source, reference = next(iter(masters.items()))
    for source, times in masters.items():
        if times.size != reference.size or (times.size and not np.allclose(times, reference, rtol=0, atol=1e-9)):
            raise InputError(
                path,
                f"channel {source!r} has another time base than {reference_source!r} "
                f"({times.size} and {reference.size} samples): the channels must be sampled together",
                column=source,
            )
    if reference.size < 2:
        raise InputError(path, "the channels hold fewer than 2 samples", column=reference_source)
    steps = np.diff(reference)
    increment = float(np.median(steps))
    off = np.flatnonzero(np.abs(steps - increment) > _STEP_TOLERANCE * increment)
    if not increment > 0 or off.size:
        row = int(off[0]) + 2 if off.size else 1
        raise InputError(
            path,
            f"the master time is not uniform: step {steps[row - 2] if off.size else increment!r} s at "
            f"sample {row}, median step {increment!r} s",
            column=reference_source,
            row=row,
        )
    # the mean step over the whole recording: the median of float steps is one rounded value
    increment = float((reference[-1] - reference[0]) / (reference.size - 1))
    return increment, float(reference[0])


def write_mdf(
    path: str | Path,
    channels: dict[str, np.ndarray],
    time_s: np.ndarray,
    *,
    unit: str,
    start_utc: datetime.datetime,
    comment: str = "axle-box accelerations",
) -> None:
    """Channels on one time base as an MDF 4.10 file (asammdf),
    with a 1 Hz ``logger_status`` data group as a logger adds.

    Parameters
    ----------
    path
        The file (replaced if it exists).
    channels
        Channel name -> values (one per time).
    time_s
        Times of the samples from the start [s].
    unit
        Unit of every channel.
    start_utc
        The header's start time.
    comment
        Comment of the channels' data group.
    """
    mdf = MDF(version="4.10")
    mdf.header.start_time = start_utc.astimezone(datetime.timezone.utc)
    mdf.append(
        [Signal(values, time_s, name=channel, unit=unit) for channel, values in channels.items()], comment=comment
    )
    seconds = np.arange(0.0, float(time_s[-1]), 1.0)
    mdf.append([Signal(np.ones_like(seconds), seconds, name="logger_status", unit="")], comment="logger status")
    mdf.save(Path(path), overwrite=True)
    mdf.close()
