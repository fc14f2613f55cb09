"""NMEA 0183 logs (pynmea2): GGA, RMC and VTG sentences into time-ordered fixes in UTC.

Each line is checked before it is used and every defect is counted, with
the line of its first occurrence:

- ``truncated``: no ``*hh`` checksum at the end (a line cut off);
- ``bad_checksum``: the checksum does not match (the sentence is dropped);
- ``unparseable``: pynmea2 cannot read the fields;
- ``no_fix``: GGA fix quality 0, or RMC status V (no position);
- ``empty_fields``: a time, latitude or longitude field left empty;
- ``non_monotonic``: an epoch whose time is not after the previous one kept;
- ``other_sentences``: sentence types that are not used (GSA, GSV, ...).

Sentences with the same time of day in a row form one epoch (the position
and altitude of GGA, else the position of RMC; the speed of RMC, else of
VTG). Dates come only from RMC: the first RMC date is the recording's,
and a time of day that falls back by more than 12 h is the next day
(midnight rollover). Without any RMC date the times are seconds of the
first (unknown) UTC day, and the log is not absolute. NMEA times are UTC
as the receiver reports them (receivers apply the GPS-UTC leap seconds).
GGA altitudes are above mean sea level: the ellipsoidal height of the run
format is the altitude plus GGA's geoid separation, where given.
"""

from __future__ import annotations

import datetime
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pynmea2

from trackcal.errors import InputError
from trackcal.io.loggers import GpsLog

__all__ = ["read_nmea", "DEFECTS"]

DEFECTS = ("truncated", "bad_checksum", "unparseable", "no_fix", "empty_fields", "non_monotonic")
_KNOT_M_PER_S = 1852.0 / 3600.0
_HALF_DAY_S = 43200.0
_DAY_S = 86400.0


@dataclass(slots=True)
class _Epoch:
    time_of_day_s: float
    line: int
    latitude_deg: float = math.nan
    longitude_deg: float = math.nan
    altitude_m: float = math.nan
    rmc_latitude_deg: float = math.nan
    rmc_longitude_deg: float = math.nan
    speed_m_per_s: float = math.nan
    vtg_speed_m_per_s: float = math.nan
    date: datetime.date | None = None
    no_fix: bool = False
    sentences: set = field(default_factory=set)


class _Tally:
    def __init__(self):
        self.counts = {"lines": 0, "sentences_used": 0, "other_sentences": 0, **{name: 0 for name in DEFECTS}}
        self.first_line: dict[str, int] = {}

    def add(self, kind: str, line: int) -> None:
        self.counts[kind] += 1
        self.first_line.setdefault(kind, line)

    def add_many(self, kind: str, lines: np.ndarray) -> None:
        if lines.size:
            self.counts[kind] += int(lines.size)
            self.first_line[kind] = min(self.first_line.get(kind, int(lines.min())), int(lines.min()))


@dataclass
class _EpochTable:
    """The epochs of a log, one row each: what :func:`_gps_log` turns into fixes."""

    time_of_day_s: np.ndarray
    line: np.ndarray
    latitude_deg: np.ndarray
    longitude_deg: np.ndarray
    altitude_m: np.ndarray
    rmc_latitude_deg: np.ndarray
    rmc_longitude_deg: np.ndarray
    speed_m_per_s: np.ndarray
    vtg_speed_m_per_s: np.ndarray
    date: np.ndarray  # datetime64[D], NaT where the epoch has no RMC date
    no_fix: np.ndarray
    sentences: set

    @classmethod
    def of(cls, epochs: list[_Epoch]) -> "_EpochTable":
        def column(name, dtype=np.float64):
            return np.array([getattr(epoch, name) for epoch in epochs], dtype=dtype)

        no_date = np.datetime64("NaT", "D")
        dates = np.array([np.datetime64(e.date, "D") if e.date else no_date for e in epochs], "datetime64[D]")
        return cls(
            column("time_of_day_s"),
            column("line", np.int64),
            column("latitude_deg"),
            column("longitude_deg"),
            column("altitude_m"),
            column("rmc_latitude_deg"),
            column("rmc_longitude_deg"),
            column("speed_m_per_s"),
            column("vtg_speed_m_per_s"),
            dates,
            column("no_fix", bool),
            {name for epoch in epochs for name in epoch.sentences},
        )


def read_nmea(path: str | Path) -> GpsLog:
    """Read an NMEA 0183 log into fixes; see the module docstring for what is kept and counted.

    The checksums of all lines are computed at once (numpy), and the fields
    of GGA, RMC and VTG are split here: pynmea2 takes about 40 us a sentence,
    30 s for a day's 720 000. A sentence whose fields this fast path cannot
    read goes to pynmea2, which reads it or says it is unparseable.

    Raises
    ------
    InputError
        The file cannot be read as text, or it holds fewer than 2 usable fixes
        (the message gives the counts and the first line of each defect).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "the GPS file does not exist")
    tally = _Tally()
    bodies = _checked_bodies(path.read_bytes(), tally)
    table = _bulk_epochs(bodies, tally)
    if table is None:  # a field the bulk path cannot read: sentence by sentence (pynmea2 for the odd ones)
        table = _EpochTable.of(_epochs_one_by_one(bodies.records(), tally))
    return _gps_log(path, table, tally)


@dataclass
class _Bodies:
    """The sentences whose checksum matched: line ``numbers``, and each body as ``data[first:last + 1]``."""

    data: bytes
    numbers: np.ndarray
    first: np.ndarray
    last: np.ndarray

    def records(self, start: int = 0, stop: int | None = None) -> list[tuple[int, bytes]]:
        rows = slice(start, stop)
        spans = zip(self.numbers[rows], self.first[rows], self.last[rows])
        return [(int(number), self.data[first : last + 1]) for number, first, last in spans]


#: Sentences split into Python fields at a time by the bulk path (the fields of a whole day would take 450 MB).
_CHUNK_SENTENCES = 50_000


def _epochs_one_by_one(records: list[tuple[int, bytes]], tally: _Tally) -> list[_Epoch]:
    epochs: list[_Epoch] = []
    for number, body in records:
        text = body.decode("ascii", errors="replace")
        fields = text.split(",")
        kind = fields[0][-3:]
        if kind not in ("GGA", "RMC", "VTG"):
            tally.counts["other_sentences"] += 1
            continue
        try:
            values = _FAST[kind](fields)
        except (ValueError, IndexError):
            values = _values_by_pynmea2(text, number, tally)
            if values is None:
                continue
        _add_sentence(kind, values, number, epochs, tally)
    return epochs


_MIN_FIELDS = {b"GGA": 12, b"RMC": 10, b"VTG": 8}


def _floats(column: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The numbers of a column of byte strings (NaN where empty), and where it was empty; ValueError if not numbers."""
    empty = column == b""
    return np.where(empty, b"nan", column).astype(np.float64), empty


def _bulk_degrees(value: np.ndarray, hemisphere: np.ndarray, negative: bytes, positive: bytes) -> np.ndarray:
    if not np.all(np.isin(hemisphere[np.isfinite(value)], (negative, positive))):
        raise ValueError("hemisphere")
    degrees = np.floor(value / 100.0)
    return np.where(hemisphere == negative, -1.0, 1.0) * (degrees + (value - 100.0 * degrees) / 60.0)


def _bulk_position(columns: dict, kind: bytes, first: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Latitude and longitude [deg] of a sentence type's columns ``first`` to ``first + 3`` (ddmm.mm, N/S,
    dddmm.mm, E/W), and where either is empty; ValueError where a number or a hemisphere is not one."""
    latitude, latitude_empty = _floats(columns[kind, first])
    longitude, longitude_empty = _floats(columns[kind, first + 2])
    latitude = _bulk_degrees(latitude, columns[kind, first + 1], b"S", b"N")
    longitude = _bulk_degrees(longitude, columns[kind, first + 3], b"W", b"E")
    return latitude, longitude, latitude_empty | longitude_empty


def _bulk_time_of_day(value: np.ndarray) -> np.ndarray:
    hours = np.floor(value / 10000.0)
    hundreds = np.floor(value / 100.0)
    if np.any((hours > 23) | (hundreds - 100.0 * hours > 59) | (value - 100.0 * hundreds >= 61)):
        raise ValueError("time of day")
    return hours * 3600.0 + (hundreds - 100.0 * hours) * 60.0 + (value - 100.0 * hundreds)


_COLUMNS = {b"GGA": (1, 2, 3, 4, 5, 6, 9, 11), b"RMC": (1, 2, 3, 4, 5, 6, 7, 9), b"VTG": (7,)}


def _raw_columns(bodies: _Bodies) -> tuple[dict, dict] | None:
    """Per sentence type: the indices of its sentences and the byte-string columns used; None if fields are missing."""
    rows: dict = {kind: [] for kind in _COLUMNS}
    columns: dict = {(kind, index): [] for kind, indices in _COLUMNS.items() for index in indices}
    for start in range(0, bodies.numbers.size, _CHUNK_SENTENCES):
        fields = [body.split(b",") for _, body in bodies.records(start, start + _CHUNK_SENTENCES)]
        kinds = np.array([f[0][-3:] for f in fields], dtype="S3")
        for kind, indices in _COLUMNS.items():
            chosen = np.flatnonzero(kinds == kind)
            if any(len(fields[i]) < _MIN_FIELDS[kind] for i in chosen):
                return None
            rows[kind].append(chosen + start)
            for index in indices:  # the widest field sets the width: nothing is cut
                columns[kind, index].append(np.array([fields[i][index] for i in chosen], dtype=np.bytes_))
    rows = {kind: np.concatenate(parts) if parts else np.zeros(0, np.int64) for kind, parts in rows.items()}
    columns = {key: np.concatenate(parts) if parts else np.zeros(0, "S1") for key, parts in columns.items()}
    return rows, columns


def _bulk_epochs(bodies: _Bodies, tally: _Tally) -> _EpochTable | None:
    """The epochs of all GGA, RMC and VTG sentences at once (numpy); None where a field needs the careful path.

    The same epochs, counts and values as :func:`_epochs_one_by_one` (the tests compare both with pynmea2).
    """
    found = _raw_columns(bodies)
    if found is None:
        return None
    used, columns = found
    numbers = bodies.numbers

    def column(kind, index):
        return columns[kind, index]

    try:
        gga, rmc, vtg = used[b"GGA"], used[b"RMC"], used[b"VTG"]
        gga_time, gga_no_time = _floats(column(b"GGA", 1))
        rmc_time, rmc_no_time = _floats(column(b"RMC", 1))
        gga_lat, gga_lon, gga_position_empty = _bulk_position(columns, b"GGA", 2)
        gga_quality = column(b"GGA", 6)
        gga_altitude, _ = _floats(column(b"GGA", 9))
        gga_separation, _ = _floats(column(b"GGA", 11))
        rmc_lat, rmc_lon, rmc_position_empty = _bulk_position(columns, b"RMC", 3)
        rmc_status = column(b"RMC", 2)
        rmc_speed = _floats(column(b"RMC", 7))[0] * _KNOT_M_PER_S
        rmc_date = _bulk_dates(column(b"RMC", 9))
        vtg_speed = _floats(column(b"VTG", 7))[0] / 3.6
        gga_tod = _bulk_time_of_day(np.where(gga_no_time, 0.0, gga_time))
        rmc_tod = _bulk_time_of_day(np.where(rmc_no_time, 0.0, rmc_time))
    except ValueError:
        return None
    tally.counts["other_sentences"] += int(numbers.size - gga.size - rmc.size - vtg.size)
    tally.add_many("empty_fields", np.concatenate([numbers[gga][gga_no_time], numbers[rmc][rmc_no_time]]))
    # the timed GGA and RMC sentences in file order; a change of time of day starts an epoch
    timed = np.concatenate([gga[~gga_no_time], rmc[~rmc_no_time]])
    order = np.argsort(timed, kind="stable")
    timed = timed[order]
    is_gga = np.concatenate([np.ones((~gga_no_time).sum(), bool), np.zeros((~rmc_no_time).sum(), bool)])[order]
    where = np.concatenate([np.flatnonzero(~gga_no_time), np.flatnonzero(~rmc_no_time)])[order]  # row within its kind
    tod = np.concatenate([gga_tod[~gga_no_time], rmc_tod[~rmc_no_time]])[order]
    tally.counts["sentences_used"] += int(timed.size)
    starts = np.concatenate([[True], tod[1:] != tod[:-1]]) if tod.size else np.zeros(0, bool)
    epoch = np.cumsum(starts) - 1
    count = int(starts.sum())
    table = _EpochTable(
        tod[starts],
        numbers[timed][starts],
        *(np.full(count, np.nan) for _ in range(7)),
        np.full(count, np.datetime64("NaT", "D")),
        np.zeros(count, bool),
        set(),
    )
    g, r = where[is_gga], where[~is_gga]  # rows of gga / rmc arrays, in file order
    g_epoch, r_epoch = epoch[is_gga], epoch[~is_gga]
    no_fix_g = np.isin(gga_quality[g], (b"0", b""))
    no_fix_r = rmc_status[r] != b"A"
    tally.add_many("no_fix", np.concatenate([numbers[gga][g][no_fix_g], numbers[rmc][r][no_fix_r]]))
    table.no_fix[g_epoch[no_fix_g]] = True
    table.no_fix[r_epoch[no_fix_r]] = True
    empty_g, empty_r = ~no_fix_g & gga_position_empty[g], ~no_fix_r & rmc_position_empty[r]
    tally.add_many("empty_fields", np.concatenate([numbers[gga][g][empty_g], numbers[rmc][r][empty_r]]))
    good_g, good_r = ~no_fix_g & ~empty_g, ~no_fix_r & ~empty_r
    rows, epochs = g[good_g], g_epoch[good_g]
    separation = gga_separation[rows]
    table.latitude_deg[epochs], table.longitude_deg[epochs] = gga_lat[rows], gga_lon[rows]
    table.altitude_m[epochs] = gga_altitude[rows] + np.where(np.isfinite(separation), separation, 0.0)
    rows, epochs = r[good_r], r_epoch[good_r]
    table.rmc_latitude_deg[epochs], table.rmc_longitude_deg[epochs] = rmc_lat[rows], rmc_lon[rows]
    table.speed_m_per_s[epochs] = rmc_speed[rows]
    dated = ~np.isnat(rmc_date[rows])
    table.date[epochs[dated]] = rmc_date[rows][dated]
    table.sentences.update(name for name, present in (("GGA", is_gga.any()), ("RMC", (~is_gga).any())) if present)
    if (good_g & ~np.isfinite(gga_separation[g])).any():
        table.sentences.add("GGA-no-separation")
    # a VTG belongs to the epoch of the last timed GGA or RMC before it
    before = np.searchsorted(timed, vtg) - 1
    attach = (before >= 0) & np.isfinite(vtg_speed)
    table.vtg_speed_m_per_s[epoch[before[attach]]] = vtg_speed[attach]
    tally.counts["sentences_used"] += int(attach.sum())
    if attach.any():
        table.sentences.add("VTG")
    return table


def _bulk_dates(column: np.ndarray) -> np.ndarray:
    """``ddmmyy`` of RMC as datetime64[D] (NaT where empty); ValueError where not a date."""
    whole = np.char.str_len(column.astype("U")) == 6
    values = np.where(whole, column, b"010100").astype(np.int64)
    day, month, year = values // 10000, values // 100 % 100, values % 100
    if np.any(whole & ((month < 1) | (month > 12) | (day < 1) | (day > 31))):
        raise ValueError("date")
    year = np.where(year >= 80, 1900 + year, 2000 + year)  # two-digit years; GPS time began in 1980
    months = (year - 1970) * 12 + (month - 1)
    dates = months.astype("datetime64[M]").astype("datetime64[D]") + (day - 1).astype("timedelta64[D]")
    if np.any(whole & (dates.astype("datetime64[M]") != months.astype("datetime64[M]"))):
        raise ValueError("date")  # 31 April
    return np.where(whole, dates, np.datetime64("NaT", "D"))


#: The value of each byte as a hexadecimal digit, -1 for the others.
_HEX = np.full(256, -1, dtype=np.int16)
for _digit in b"0123456789ABCDEFabcdef":
    _HEX[_digit] = int(chr(_digit), 16)
_WHITESPACE = np.zeros(256, dtype=bool)
_WHITESPACE[list(b" \t\r\n\x0b\x0c")] = True


def _checked_bodies(data: bytes, tally: _Tally) -> _Bodies:
    """(line number, text between ``$`` and ``*``) of the lines whose checksum matches; the others counted.

    All lines at once: the first ``$`` and the last ``*`` of each line by
    search in their positions, the checksum as a difference of the running
    XOR of the bytes.
    """
    buffer = np.frombuffer(data, dtype=np.uint8)
    breaks = np.flatnonzero(buffer == 10)
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks, [buffer.size]])
    if starts.size and starts[-1] >= buffer.size:
        starts, ends = starts[:-1], ends[:-1]  # the newline that ends the last line
    tally.counts["lines"] = int(starts.size)
    while True:  # strip trailing white space (a CR, a few blanks: as many rounds as the longest run)
        trailing = (ends > starts) & _WHITESPACE[buffer[np.maximum(ends - 1, 0)]]
        if not trailing.any():
            break
        ends = ends - trailing
    numbers = np.arange(1, starts.size + 1)
    blank = ends == starts
    dollars, stars = np.flatnonzero(buffer == 36), np.flatnonzero(buffer == 42)
    at = np.searchsorted(dollars, starts)  # the first $ at or after the line's start
    dollar = dollars[np.minimum(at, dollars.size - 1)] if dollars.size else np.full(starts.size, -1)
    has_dollar = (at < dollars.size) & (dollar < ends)
    at = np.searchsorted(stars, ends) - 1  # the last * before the line's end
    star = stars[np.maximum(at, 0)] if stars.size else np.full(starts.size, -1)
    has_star = (at >= 0) & (star >= starts) & (star > dollar + 1)
    has_digits = has_dollar & has_star & (ends - star - 1 >= 2)
    high = np.where(has_digits, _HEX[buffer[np.minimum(star + 1, buffer.size - 1)]], -1)
    low = np.where(has_digits, _HEX[buffer[np.minimum(star + 2, buffer.size - 1)]], -1)
    complete = has_digits & (high >= 0) & (low >= 0) & ~blank
    tally.add_many("truncated", numbers[~complete & ~blank])
    running = np.bitwise_xor.accumulate(buffer) if buffer.size else buffer
    first, last = dollar[complete] + 1, star[complete] - 1  # the body's bytes
    checksum = running[last] ^ np.where(first > 0, running[np.maximum(first - 1, 0)], 0)
    good = checksum == (high[complete] * 16 + low[complete])
    tally.add_many("bad_checksum", numbers[complete][~good])
    return _Bodies(data, numbers[complete][good], first[good], last[good])


def _time_of_day(text: str) -> float:
    if len(text) < 6:
        raise ValueError("no time")
    return int(text[0:2]) * 3600 + int(text[2:4]) * 60 + float(text[4:])


def _degrees(text: str, hemisphere: str, degree_digits: int) -> float | None:
    if not text and not hemisphere:
        return None  # an empty field: counted by the caller
    value = int(text[:degree_digits]) + float(text[degree_digits:]) / 60.0
    if hemisphere not in ("N", "S", "E", "W"):
        raise ValueError("hemisphere")
    return -value if hemisphere in ("S", "W") else value


def _gga(fields: list[str]) -> dict:
    return {
        "time": _time_of_day(fields[1]) if fields[1] else None,
        "latitude": _degrees(fields[2], fields[3], 2),
        "longitude": _degrees(fields[4], fields[5], 3),
        "quality": fields[6],
        "altitude": _number(fields[9]),
        "separation": _number(fields[11]),
    }


def _rmc(fields: list[str]) -> dict:
    date = None
    if len(fields[9]) == 6:
        year = int(fields[9][4:6])
        # RMC has two-digit years; GPS time began in 1980, so 80-99 are 19xx
        date = datetime.date((1900 if year >= 80 else 2000) + year, int(fields[9][2:4]), int(fields[9][0:2]))
    return {
        "time": _time_of_day(fields[1]) if fields[1] else None,
        "status": fields[2],
        "latitude": _degrees(fields[3], fields[4], 2),
        "longitude": _degrees(fields[5], fields[6], 3),
        "speed": _number(fields[7]) * _KNOT_M_PER_S,
        "date": date,
    }


def _vtg(fields: list[str]) -> dict:
    return {"speed": _number(fields[7]) / 3.6}


_FAST = {"GGA": _gga, "RMC": _rmc, "VTG": _vtg}


def _values_by_pynmea2(text: str, number: int, tally: _Tally) -> dict | None:
    """The fields of a sentence the fast path could not read, by pynmea2 (None: unparseable, counted)."""
    try:
        message = pynmea2.parse(f"${text}", check=False)
        kind = message.sentence_type
        if kind == "VTG":
            return {"speed": _number(message.spd_over_grnd_kmph) / 3.6}
        when = message.timestamp
        time_of_day = (
            when.hour * 3600 + when.minute * 60 + when.second + when.microsecond * 1e-6
            if isinstance(when, datetime.time)
            else None
        )
        latitude, longitude = (message.latitude, message.longitude) if message.lat and message.lon else (None, None)
        if kind == "GGA":
            return {
                "time": time_of_day,
                "latitude": latitude,
                "longitude": longitude,
                "quality": str(message.gps_qual),
                "altitude": _number(message.altitude),
                "separation": _number(message.geo_sep),
            }
        date = message.datestamp if isinstance(message.datestamp, datetime.date) else None
        return {
            "time": time_of_day,
            "status": message.status,
            "latitude": latitude,
            "longitude": longitude,
            "speed": _number(message.spd_over_grnd) * _KNOT_M_PER_S,
            "date": date,
        }
    except (pynmea2.ParseError, ValueError, TypeError, AttributeError, IndexError):
        tally.add("unparseable", number)
        return None


def _add_sentence(kind: str, values: dict, number: int, epochs: list[_Epoch], tally: _Tally) -> None:
    if kind == "VTG":
        if epochs and math.isfinite(values["speed"]):
            epochs[-1].vtg_speed_m_per_s = values["speed"]
            epochs[-1].sentences.add("VTG")
            tally.counts["sentences_used"] += 1
        return
    time_of_day = values["time"]
    if time_of_day is None:
        tally.add("empty_fields", number)
        return
    if not epochs or epochs[-1].time_of_day_s != time_of_day:
        epochs.append(_Epoch(time_of_day, number))
    epoch = epochs[-1]
    epoch.sentences.add(kind)
    tally.counts["sentences_used"] += 1
    no_fix = values["quality"] in ("0", "") if kind == "GGA" else values["status"] != "A"
    if no_fix:
        tally.add("no_fix", number)
        epoch.no_fix = True
        return
    if values["latitude"] is None or values["longitude"] is None:
        tally.add("empty_fields", number)
        return
    if kind == "GGA":
        epoch.latitude_deg, epoch.longitude_deg = values["latitude"], values["longitude"]
        separation = values["separation"]
        epoch.altitude_m = values["altitude"] + (separation if math.isfinite(separation) else 0.0)
        epoch.sentences.add("GGA-no-separation" if not math.isfinite(separation) else "GGA")
        return
    epoch.rmc_latitude_deg, epoch.rmc_longitude_deg = values["latitude"], values["longitude"]
    epoch.speed_m_per_s = values["speed"]
    if values["date"] is not None:
        epoch.date = values["date"]


def _number(text) -> float:
    """A field's number, NaN where the field is empty; ValueError where it holds something else."""
    if text is None or text == "":
        return math.nan
    return float(text)


def _gps_log(path: Path, table: _EpochTable, tally: _Tally) -> GpsLog:
    tod = table.time_of_day_s
    days = np.concatenate([[0], np.cumsum(tod[1:] < tod[:-1] - _HALF_DAY_S)]) if tod.size else np.zeros(0, np.int64)
    dated = np.flatnonzero(~np.isnat(table.date))
    base = None
    if dated.size:
        base = (table.date[dated[0]] - np.timedelta64(int(days[dated[0]]), "D")).astype(datetime.date)
    origin = None if base is None else datetime.datetime(base.year, base.month, base.day, tzinfo=datetime.timezone.utc)
    from_gga = np.isfinite(table.latitude_deg)
    latitude = np.where(from_gga, table.latitude_deg, table.rmc_latitude_deg)
    longitude = np.where(from_gga, table.longitude_deg, table.rmc_longitude_deg)
    candidate = np.flatnonzero(~table.no_fix & np.isfinite(latitude))
    time_s = days[candidate] * _DAY_S + tod[candidate]
    # kept: later than every candidate before it (those dropped were not later than the last one kept)
    previous = np.concatenate([[-np.inf], np.maximum.accumulate(time_s)[:-1]]) if time_s.size else time_s
    later = time_s > previous
    tally.add_many("non_monotonic", table.line[candidate][~later])
    kept = candidate[later]
    speed = np.where(np.isfinite(table.speed_m_per_s), table.speed_m_per_s, table.vtg_speed_m_per_s)[kept]
    rows = np.column_stack([time_s[later], latitude[kept], longitude[kept], table.altitude_m[kept], speed])
    sentences = sorted(table.sentences)
    counts = dict(tally.counts, epochs=int(tod.size), fixes_kept=int(kept.size))
    if kept.size < 2:
        found = ", ".join(
            f"{kind} {tally.counts[kind]} (first at line {tally.first_line[kind]})" for kind in tally.first_line
        )
        raise InputError(
            path,
            f"fewer than 2 usable GPS fixes in {tally.counts['lines']} lines "
            f"({tod.size} epochs of GGA/RMC; defects: {found or 'none'}); no run can be made",
            row=min(tally.first_line.values(), default=None),
        )
    notes = _notes(base, rows, sentences, tally)
    return GpsLog(
        path=path,
        format="NMEA 0183",
        time_s=rows[:, 0],
        absolute=base is not None,
        latitude_deg=rows[:, 1],
        longitude_deg=rows[:, 2],
        altitude_m=rows[:, 3],
        speed_m_per_s=rows[:, 4] if np.isfinite(rows[:, 4]).any() else None,
        origin_utc=origin,
        seconds_of_day=origin is None,
        counts=counts,
        sentences=sentences,
        notes=notes,
    )


def _notes(base, table: np.ndarray, sentences: list[str], tally: _Tally) -> list[str]:
    notes = []
    if base is None:
        notes.append("no RMC date in the log: times are seconds of the first UTC day (date unknown), not absolute")
    else:
        notes.append(f"date from RMC: {base.isoformat()} (UTC)")
    if "GGA-no-separation" in sentences:
        notes.append(
            "some GGA sentences have no geoid separation: their altitude above mean sea level is taken as "
            "the ellipsoidal height"
        )
    if not np.isfinite(table[:, 3]).any():
        notes.append("no altitude in the log (no GGA with a fix): altitude written as 0 m")
    for kind in DEFECTS:
        if tally.counts[kind]:
            notes.append(f"{kind.replace('_', ' ')}: {tally.counts[kind]} (first at line {tally.first_line[kind]})")
    return notes
