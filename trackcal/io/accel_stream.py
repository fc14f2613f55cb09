"""Stream accel.csv or accel.parquet in chunks: a day of service is read once, never whole.

:class:`AccelStream` yields :class:`AccelChunk` s in file order, each a
stretch of uniform time within one clock epoch, accelerations in m/s^2.
CSV is parsed by pyarrow's streaming CSV reader (blocks of
``block_size_bytes``), Parquet by row groups (``pyarrow.parquet``). Memory
holds one block.

The columns are checked as :func:`trackcal.io.run_reader.read_accel` checks
them (the same :func:`~trackcal.io.run_reader.check_accel_columns`); cell
errors (text, NaN, infinite, a row with too many or too few fields) raise
:class:`trackcal.errors.InputError` naming the file, the column and the line.
What a day recording survives is reported, not fatal, in :attr:`AccelStream.events`:

- missing samples (``t`` steps by a whole number of sample periods, more
  than one): a *gap*; the next chunk starts after it;
- the clock jumps back or resets: a new *epoch* (GPS fixes are on the same
  clock and are matched epoch by epoch);
- a truncated last row (fewer fields than the header, the recorder cut off
  mid-line): skipped.

A step that is neither one period (within
:data:`~trackcal.io.run_reader.TIME_STEP_TOLERANCE`) nor a whole number of
periods is an error, as in a run read whole.

:class:`AccelWriter` is the other way: accel.csv or accel.parquet written a
block at a time (the simulator's day, an import, a conversion), so that a
day never has to be held whole either.
"""

from __future__ import annotations

import csv as _csv
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from trackcal.errors import InputError
from trackcal.io.run import STANDARD_GRAVITY_M_PER_S2, AccelerometerSpec
from trackcal.io.csv_table import read_header as _read_header
from trackcal.io.run_reader import TIME_STEP_TOLERANCE, check_accel_columns

__all__ = ["ACCEL_PARQUET", "ACCEL_CSV", "AccelChunk", "StreamEvent", "AccelStream", "AccelWriter", "accel_file"]

ACCEL_PARQUET = "accel.parquet"
ACCEL_CSV = "accel.csv"
#: A step within this fraction of a whole number (> 1) of sample periods is a gap of missing samples.
GAP_TOLERANCE = 0.1


@dataclass
class AccelChunk:
    """Uniformly sampled accelerations, one clock epoch.

    ``time_s`` (n,), ``values`` (n, channels) in m/s^2 in the order of
    ``spec.channels``; ``first_row`` is the 1-based data row of the first
    sample; ``epoch`` counts clock resets (0 first), ``segment`` the stretches
    of uniform time (a gap or a reset starts a new one).
    """

    time_s: np.ndarray
    values: np.ndarray
    first_row: int
    epoch: int
    segment: int


@dataclass(frozen=True)
class StreamEvent:
    """Something the stream survived: kind 'gap', 'clock' or 'truncated'."""

    kind: str
    row: int
    time_s: float
    end_time_s: float
    message: str


def accel_file(folder: str | Path) -> Path:
    """accel.csv or accel.parquet of a run folder (exactly one must exist)."""
    folder = Path(folder)
    csv_path, parquet_path = folder / ACCEL_CSV, folder / ACCEL_PARQUET
    if csv_path.is_file() and parquet_path.is_file():
        raise InputError(
            parquet_path, "the run folder holds both accel.csv and accel.parquet; the format allows one or the other"
        )
    if parquet_path.is_file():
        return parquet_path
    if csv_path.is_file():
        return csv_path
    raise InputError(csv_path, "accel.csv (or accel.parquet) is missing from the run folder")


class AccelStream:
    """Iterate over the accelerations of a run folder in chunks (see the module notes).

    Parameters
    ----------
    folder
        The run folder (or the accel file itself).
    spec
        The accelerometer block of run.yaml.
    block_size_bytes
        CSV: bytes parsed at a time. Parquet: rows per batch is
        ``block_size_bytes // 40``. Small blocks keep the reader's memory
        flat (measured on a 20 h, 305 MB accel.csv, reading alone: 1 MB
        blocks 206 MB peak and 1.8 CPU s, 8 MB blocks 502 MB and 2.6 s: the
        streaming reader works ahead and its allocator keeps what it freed).
    file_units
        Yield the values in the file's units (``accelerometers.units``)
        instead of m/s^2.
    """

    def __init__(
        self, folder: str | Path, spec: AccelerometerSpec, *, block_size_bytes: int = 1 << 20, file_units: bool = False
    ):
        folder = Path(folder)
        self.path = folder if folder.is_file() else accel_file(folder)
        self.spec = spec
        self.block_size_bytes = int(block_size_bytes)
        self.events: list[StreamEvent] = []
        self.rows = 0
        # file_units: values as written (a converter keeps them), else m/s^2
        self.scale = STANDARD_GRAVITY_M_PER_S2 if spec.units == "g" and not file_units else 1.0
        self.columns = [c.name for c in spec.channels]

    # -- the batches of the file -------------------------------------------------

    def _csv_batches(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        header = _read_header(self.path)
        wanted = check_accel_columns(self.path, header, self.spec)
        last_line = _last_line(self.path)
        truncated: list[tuple[int | None, str]] = []

        def on_invalid(row) -> str:
            text = (row.text or "").strip()
            if row.actual_columns < row.expected_columns and text == last_line:
                truncated.append((row.number, text))
                return "skip"
            return "error"

        try:
            reader = pacsv.open_csv(
                self.path,
                read_options=pacsv.ReadOptions(
                    column_names=header, skip_rows=1, block_size=self.block_size_bytes, encoding="utf8"
                ),
                parse_options=pacsv.ParseOptions(invalid_row_handler=on_invalid),
                convert_options=pacsv.ConvertOptions(
                    column_types={name: pa.float64() for name in wanted},
                    include_columns=wanted,
                    strings_can_be_null=False,
                ),
            )
            for batch in reader:
                yield self._arrays(batch, wanted)
        except pa.ArrowInvalid as error:
            raise self._arrow_error(error, wanted) from None
        if truncated:
            number, text = truncated[0]
            line = number if number is not None else self.rows + 2
            self.events.append(
                StreamEvent(
                    "truncated",
                    line - 1,
                    float("nan"),
                    float("nan"),
                    f"{self.path.name}: the last row (line {line}: {text[:60]!r}) is truncated; it was skipped",
                )
            )

    def _parquet_batches(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        try:
            handle = pq.ParquetFile(self.path)
        except Exception as error:  # pyarrow raises several types for a file that is not Parquet
            raise InputError(self.path, f"cannot be read as Parquet: {error}") from None
        wanted = check_accel_columns(self.path, handle.schema_arrow.names, self.spec)
        for name in wanted:
            kind = handle.schema_arrow.field(name).type
            if not (str(kind).startswith(("double", "float", "int", "uint", "halffloat"))):
                raise InputError(self.path, f"column {name!r} is of type {kind}, not a number", column=name)
        for batch in handle.iter_batches(batch_size=max(self.block_size_bytes // 40, 1024), columns=wanted):
            yield self._arrays(batch, wanted)

    def _arrays(self, batch, wanted: list[str]) -> tuple[np.ndarray, np.ndarray]:
        n = batch.num_rows
        values = np.empty((n, len(wanted) - 1))
        time_s = None
        for j, name in enumerate(wanted):
            column = batch.column(name) if hasattr(batch, "column") else batch[name]
            if column.null_count:
                mask = np.asarray(column.is_null())
                row = self.rows + int(np.flatnonzero(mask)[0]) + 1
                raise InputError(
                    self.path,
                    f"value of column {name!r} at data row {row} is empty or NaN; every value must be a finite number",
                    column=name,
                    row=row,
                )
            array = column.to_numpy(zero_copy_only=False).astype(np.float64, copy=False)
            bad = ~np.isfinite(array)
            if np.any(bad):
                row = self.rows + int(np.flatnonzero(bad)[0]) + 1
                raise InputError(
                    self.path,
                    f"value of column {name!r} at data row {row} is not finite ({array[bad][0]!r})",
                    column=name,
                    row=row,
                )
            if j == 0:
                time_s = array
            else:
                values[:, j - 1] = array
        self.rows += n
        if self.scale != 1.0:
            values *= self.scale
        return time_s, values

    def _arrow_error(self, error: Exception, wanted: list[str]) -> InputError:
        text = str(error)
        match = re.search(r"Expected (\d+) columns, got (\d+): (.*)", text)
        if match:
            return InputError(
                self.path,
                f"a row has {match.group(2)} fields but the header has {match.group(1)}: {match.group(3)[:60]!r} "
                "(only a truncated last row is skipped)",
            )
        match = re.search(
            r"In CSV column #(\d+): (?:Row #\d+: )?CSV conversion error to double: invalid value '([^']*)'", text
        )
        if match:
            column = wanted[int(match.group(1))] if int(match.group(1)) < len(wanted) else None
            row = self._find_cell(column, match.group(2))
            where = (
                f"at data row {row} (line {row + 1} of the file)"
                if row
                else "in a block after data row " + str(self.rows)
            )
            return InputError(
                self.path,
                f"value of column {column!r} {where} is not a number: {match.group(2)!r}",
                column=column,
                row=row,
            )
        return InputError(self.path, f"cannot be read as CSV: {text}")

    def _find_cell(self, column: str | None, text: str) -> int | None:
        """The data row of the first cell ``text`` in ``column``
        after the rows already read (an error path: a plain scan)."""
        header = _read_header(self.path)
        if column not in header:
            return None
        position = header.index(column)
        with open(self.path, encoding="utf-8-sig", newline="") as stream:
            for number, cells in enumerate(_csv.reader(stream)):
                if number > self.rows and position < len(cells) and cells[position].strip() == text:
                    return number
        return None

    # -- chunks of uniform time ----------------------------------------------------

    def __iter__(self) -> Iterator[AccelChunk]:
        batches = self._parquet_batches() if self.path.suffix == ".parquet" else self._csv_batches()
        step = 1.0 / self.spec.sample_rate_hz
        epoch, segment = 0, 0
        previous_t = None
        segment_t0, segment_n = None, 0  # for the drift check
        row = 1
        for time_s, values in batches:
            if time_s.size == 0:
                continue
            steps = np.diff(time_s, prepend=time_s[0] - step if previous_t is None else previous_t)
            regular = np.abs(steps - step) <= TIME_STEP_TOLERANCE * step
            breaks = np.flatnonzero(~regular)
            start = 0
            for index in list(breaks) + [time_s.size]:
                if index > start:
                    piece_t = time_s[start:index]
                    if segment_t0 is None:
                        segment_t0, segment_n = float(piece_t[0]), 0
                    self._check_drift(piece_t, segment_t0, segment_n, row + start, step)
                    segment_n += piece_t.size
                    yield AccelChunk(piece_t, values[start:index], row + start, epoch, segment)
                if index == time_s.size:
                    break
                d = float(steps[index])
                before = float(time_s[index - 1]) if index > 0 else float(previous_t)
                after = float(time_s[index])
                data_row = int(row + index)
                periods = d / step
                if d <= 0:
                    epoch += 1
                    segment += 1
                    self.events.append(
                        StreamEvent(
                            "clock",
                            data_row,
                            before,
                            after,
                            f"{self.path.name}: the clock jumps back from t = "
                            f"{before:.2f} s to t = {after:.2f} s at data row {data_row}: "
                            f"a new clock epoch ({epoch}) starts there",
                        )
                    )
                elif periods > 1.5 and abs(periods - round(periods)) <= GAP_TOLERANCE:
                    segment += 1
                    missing = int(round(periods)) - 1
                    self.events.append(
                        StreamEvent(
                            "gap",
                            data_row,
                            before,
                            after,
                            f"{self.path.name}: {missing} samples "
                            f"({missing * step:.1f} s) missing between t = {before:.2f} s and "
                            f"t = {after:.2f} s (data rows {data_row - 1}-{data_row})",
                        )
                    )
                else:
                    raise InputError(
                        self.path,
                        f"t is not uniform at sample_rate_hz = {self.spec.sample_rate_hz:g} (step {step:g} s within "
                        f"{100 * TIME_STEP_TOLERANCE:g} %): "
                        f"step of {d:.6g} s from t = {before:.12g} at data row {data_row - 1} "
                        f"to t = {after:.12g} at data row {data_row}, "
                        f"and not a whole number of periods (missing samples)",
                        column="t",
                        row=data_row,
                    )
                segment_t0, segment_n = None, 0
                start = index
            previous_t = float(time_s[-1])
            row += time_s.size
        if self.rows < 2:
            raise InputError(
                self.path, f"{self.path.name} has {self.rows} data row(s); at least 2 are needed", column="t"
            )

    def _check_drift(self, piece_t: np.ndarray, t0: float, n0: int, first_row: int, step: float) -> None:
        nominal = t0 + (n0 + np.arange(piece_t.size)) * step
        drift = np.flatnonzero(np.abs(piece_t - nominal) > 0.5 * step)
        if drift.size:
            index = int(drift[0])
            raise InputError(
                self.path,
                f"t drifts from the sample_rate_hz = {self.spec.sample_rate_hz:g} grid: "
                f"t = {piece_t[index]:.12g} at data row "
                f"{first_row + index}, {piece_t[index] - nominal[index]:+.4g} s off; check sample_rate_hz in run.yaml",
                column="t",
                row=first_row + index,
            )


def _last_line(path: Path) -> str:
    with open(path, "rb") as stream:
        stream.seek(0, 2)
        size = stream.tell()
        stream.seek(max(size - 4096, 0))
        tail = stream.read().decode("utf-8", errors="replace")
    lines = [line for line in tail.splitlines() if line.strip()]
    return lines[-1].strip() if lines else ""


class AccelWriter:
    """Write accel.csv or accel.parquet (by the file's suffix) block by block: ``t`` and the channels, float64.

    CSV: the header unquoted as the format shows it, then the rows by pyarrow's
    CSV writer (no quoting). Parquet: each block written is one or more row
    groups (``row_group_size``). Use as a context manager; the file is
    complete when it closes.

    Parameters
    ----------
    path
        The file (``.parquet``: Parquet; anything else: CSV). Usually inside a
        staging folder that is swapped in whole (:func:`trackcal.io.atomic.atomic_output_dir`).
    names
        Column names, ``t`` first.
    """

    def __init__(self, path: str | Path, names: list[str]):
        self.path = Path(path)
        self.schema = pa.schema([(name, pa.float64()) for name in names])
        self.parquet = self.path.suffix.lower() == ".parquet"
        self._sink = None
        if self.parquet:
            self._writer = pq.ParquetWriter(self.path, self.schema)
        else:
            self._sink = open(self.path, "wb")
            self._sink.write((",".join(names) + "\n").encode("utf-8"))
            self._writer = pacsv.CSVWriter(
                self._sink, self.schema, write_options=pacsv.WriteOptions(include_header=False, quoting_style="none")
            )

    def write(
        self, block: "pa.Table | pa.RecordBatch | list[np.ndarray]", *, row_group_size: int | None = None
    ) -> None:
        """Append rows: a table, a record batch, or one array per column (in the order of ``names``).

        ``row_group_size``: the largest Parquet row group (None: pyarrow's default); no effect on CSV.
        """
        if isinstance(block, list):
            block = pa.table(dict(zip(self.schema.names, block)), schema=self.schema)
        if isinstance(block, pa.RecordBatch):
            if not self.parquet:
                self._writer.write_batch(block)
                return
            block = pa.Table.from_batches([block])
        if self.parquet:
            self._writer.write_table(block, row_group_size=row_group_size)
        else:
            self._writer.write_table(block)

    def close(self) -> None:
        """Finish the file (the Parquet footer; the CSV flushed) and close it."""
        try:
            self._writer.close()
        finally:
            if self._sink is not None:
                self._sink.close()

    def __enter__(self) -> "AccelWriter":
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False
