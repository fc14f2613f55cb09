"""NI TDMS files (npTDMS): channels by ``group/channel``, waveform time base, the file's own scaling and units.

TDMS time stamps are UTC by the format's definition (seconds since
1904-01-01 UTC, no leap seconds), so ``wf_start_time`` is taken as UTC; a
start time of exactly 1904-01-01 (LabVIEW's zero, what a logger writes
without a clock) counts as no absolute start. Channels with NI scaling
properties are read scaled (npTDMS applies ``NI_Scaling`` itself); the
scaling properties go into the provenance.
"""

from __future__ import annotations

import datetime
from pathlib import Path

import numpy as np
from nptdms import ChannelObject, GroupObject, RootObject, TdmsFile, TdmsWriter

from trackcal.errors import InputError
from trackcal.io.loggers import LoggerChannel, LoggerRecording
from trackcal.model.names import did_you_mean

__all__ = ["read_tdms", "write_tdms"]

_LABVIEW_ZERO = np.datetime64("1904-01-01T00:00:00", "us")
#: Relative difference of two channels' ``wf_increment`` below which they share a time base.
_INCREMENT_TOLERANCE = 1e-9


def read_tdms(path: str | Path, sources: list[str]) -> LoggerRecording:
    """Read the channels ``sources`` (each ``"group/channel"``, or ``"channel"`` where one group holds it).

    Parameters
    ----------
    path
        The .tdms file.
    sources
        Channel references as META.yaml's ``source`` keys give them.

    Returns
    -------
    LoggerRecording
        Values after the file's scaling, units from ``unit_string``, time
        base from ``wf_increment`` [s] and ``wf_start_time`` (None where a
        channel has no ``wf_increment``: the caller then takes the sample rate
        of META.yaml and says so).

    Raises
    ------
    InputError
        The file is not TDMS, a channel is missing (naming it and suggesting
        the closest), or the channels disagree on length or time base.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "the accelerations file does not exist")
    stream = open(path, "rb")  # our own handle: npTDMS leaves its own open when the file is not TDMS
    try:
        handle = TdmsFile.open(stream)
    except (ValueError, KeyError, OSError, EOFError) as error:
        stream.close()
        raise InputError(path, f"not a readable TDMS file ({error})") from None
    notes: list[str] = []
    try:
        available = {
            f"{group.name}/{channel.name}": channel for group in handle.groups() for channel in group.channels()
        }
        channels: dict[str, LoggerChannel] = {}
        bases = {}
        for source in sources:
            channel = _find(path, available, source)
            properties = {key: _plain(value) for key, value in channel.properties.items()}
            values = np.asarray(channel[:], dtype=np.float64)
            unit = channel.properties.get("unit_string")
            channels[source] = LoggerChannel(source, values, str(unit) if unit not in (None, "") else None, properties)
            bases[source] = (channel.properties.get("wf_increment"), channel.properties.get("wf_start_time"))
        notes.append(
            f"{len(available)} channel(s) in {len({name.split('/')[0] for name in available})} group(s); "
            f"{len(sources)} read: {', '.join(sources)}"
        )
    finally:
        handle.close()
        stream.close()
    _check_lengths(path, channels)
    increment, start = _common_time_base(path, bases)
    time_base = f"wf_increment {increment!r} s" if increment is not None else "no wf_increment in the file"
    time_base += (
        f", wf_start_time {start.isoformat()} (TDMS time stamps are UTC)"
        if start is not None
        else ", no absolute start"
    )
    return LoggerRecording(
        path=path,
        format="TDMS",
        channels=channels,
        increment_s=increment if increment is not None else float("nan"),
        start_utc=start,
        time_base=time_base,
        notes=notes,
    )


def _find(path: Path, available: dict, source: str):
    if source in available:
        return available[source]
    matches = [name for name in available if name.split("/", 1)[1] == source]
    if len(matches) == 1:
        return available[matches[0]]
    if len(matches) > 1:
        raise InputError(
            path,
            f"channel {source!r} is in several groups ({', '.join(matches)}); name it as group/channel",
            column=source,
        )
    listing = ", ".join(available) or "none"
    raise InputError(
        path,
        f"channel {source!r} is missing from the file{did_you_mean(source, available)} (channels present: {listing})",
        column=source,
    )


def _check_lengths(path: Path, channels: dict[str, LoggerChannel]) -> None:
    sizes = {source: channel.values.size for source, channel in channels.items()}
    if len(set(sizes.values())) > 1:
        shortest = min(sizes, key=sizes.get)
        raise InputError(
            path,
            "the channels differ in length ("
            + ", ".join(f"{s}: {n}" for s, n in sizes.items())
            + f"); {shortest!r} is cut short",
            column=shortest,
        )
    if sizes and min(sizes.values()) < 2:
        raise InputError(path, "the channels hold fewer than 2 samples", column=next(iter(sizes)))


def _common_time_base(path: Path, bases: dict) -> tuple[float | None, datetime.datetime | None]:
    increments = {source: float(base[0]) for source, base in bases.items() if base[0] is not None}
    if increments and len(increments) < len(bases):
        missing = next(source for source in bases if source not in increments)
        raise InputError(path, "some channels have wf_increment and this one has none", column=missing)
    first = next(iter(increments.values()), None)
    for source, increment in increments.items():
        if not increment > 0:
            raise InputError(path, f"wf_increment {increment!r} s is not positive", column=source)
        if abs(increment - first) > _INCREMENT_TOLERANCE * first:
            raise InputError(
                path,
                f"wf_increment {increment!r} s differs from the first channel's {first!r} s: "
                "the channels must share one sample rate",
                column=source,
            )
    starts = {source: base[1] for source, base in bases.items() if base[1] is not None}
    values = {source: np.datetime64(start, "us") for source, start in starts.items()}
    distinct = set(values.values())
    if len(distinct) > 1 or (values and len(values) < len(bases)):
        source = next(iter(bases))
        raise InputError(
            path,
            "the channels have different wf_start_time ("
            + ", ".join(f"{s}: {v}" for s, v in values.items())
            + "): they must share one time base",
            column=source,
        )
    start = next(iter(distinct), None)
    if start is None or start == _LABVIEW_ZERO:
        return first, None
    moment = start.astype("datetime64[us]").astype(datetime.datetime).replace(tzinfo=datetime.timezone.utc)
    return first, moment


def _plain(value):
    """A property as JSON can hold it."""
    if isinstance(value, np.datetime64):
        return str(value)
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return str(value)


def write_tdms(
    path: str | Path,
    group: str,
    channels: dict[str, np.ndarray],
    *,
    increment_s: float,
    unit: str,
    start: np.datetime64 | None = None,
    name: str = "",
    segment_samples: int = 100_000,
) -> None:
    """Waveform channels of one length as a TDMS file (npTDMS's writer), in segments as a logger writes its file.

    Parameters
    ----------
    path
        The file.
    group
        The TDMS group of the channels.
    channels
        Channel name -> values (float64, all of one length).
    increment_s
        ``wf_increment``: the sample period [s].
    unit
        ``unit_string`` of every channel.
    start
        ``wf_start_time`` (UTC), or None for none.
    name
        The root's ``name`` property.
    segment_samples
        Samples per segment (the properties go with the first).
    """
    size = len(next(iter(channels.values()))) if channels else 0
    with TdmsWriter(Path(path)) as writer:
        for first in range(0, size, segment_samples):
            objects = [RootObject({"name": name}), GroupObject(group)] if first == 0 else []
            for channel, values in channels.items():
                properties = {"wf_increment": increment_s, "unit_string": unit, "wf_samples": size}
                if start is not None:
                    properties["wf_start_time"] = start
                objects.append(
                    ChannelObject(
                        group,
                        channel,
                        values[first : first + segment_samples],
                        properties=properties if first == 0 else {},
                    )
                )
            writer.write_segment(objects)
