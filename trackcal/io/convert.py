"""Convert a run folder's accelerations between accel.csv and accel.parquet, streaming, all or nothing.

The copy holds the same run.yaml, gps.csv and trolley.csv (copied byte for
byte) and the accelerations in the other format: columns ``t`` and the
channels of run.yaml, float64, values as in the file (same units). Parquet
is written in row groups of ``row_group_rows`` (262 144 rows, about 10 MB
of five float64 columns) so that a reader can stream it
(:class:`trackcal.io.accel_stream.AccelStream`). The rows are checked on
the way as ``trackcal process`` checks them; what the stream survives (a
truncated last row, gaps, clock resets) is kept as it is, and reported.
The new folder is staged beside ``out`` and renamed into place; the
original is never altered.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa

from trackcal.errors import InputError
from trackcal.io.accel_stream import ACCEL_CSV, ACCEL_PARQUET, AccelStream, AccelWriter, accel_file
from trackcal.io.atomic import default_mode
from trackcal.io.run import RUN_YAML
from trackcal.io.run_reader import read_metadata

__all__ = ["ConversionResult", "convert_run"]


@dataclass
class ConversionResult:
    path: Path
    rows: int
    accel_bytes: int
    seconds: float
    events: list[str] = field(default_factory=list)


def convert_run(
    run: str | Path, out: str | Path, *, to: str = "parquet", row_group_rows: int = 262_144
) -> ConversionResult:
    """Write ``out``: a copy of the run folder ``run`` with its accelerations in ``to`` ('parquet' or 'csv').

    Raises
    ------
    InputError
        ``out`` exists, or the run folder is broken (naming file, column, row).
    """
    started = time.perf_counter()
    folder, out = Path(run), Path(out)
    if to not in ("parquet", "csv"):
        raise ValueError(f"to must be 'parquet' or 'csv', got {to!r}")
    if out.exists():
        raise InputError(out, "the output folder exists already; convert writes a new run folder and replaces nothing")
    metadata = read_metadata(folder / RUN_YAML)
    source = accel_file(folder)
    target_name = ACCEL_PARQUET if to == "parquet" else ACCEL_CSV
    names = ["t"] + [c.name for c in metadata.accelerometers.channels]
    schema = pa.schema([(name, pa.float64()) for name in names])
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp"))
    os.chmod(staging, default_mode(directory=True))
    try:
        for entry in sorted(folder.iterdir()):
            if entry.is_file() and entry.name not in (ACCEL_CSV, ACCEL_PARQUET) and not entry.name.startswith("."):
                shutil.copy2(entry, staging / entry.name)
        stream = AccelStream(source, metadata.accelerometers, file_units=True)
        target = staging / target_name
        writer = AccelWriter(target, names)
        rows = 0
        pending: list = []
        pending_rows = 0

        def flush() -> None:
            nonlocal pending, pending_rows
            if not pending:
                return
            writer.write(pa.Table.from_batches(pending, schema=schema), row_group_size=row_group_rows)
            pending, pending_rows = [], 0

        try:
            for chunk in stream:
                arrays = [pa.array(chunk.time_s)] + [pa.array(chunk.values[:, j]) for j in range(chunk.values.shape[1])]
                pending.append(pa.record_batch(arrays, schema=schema))
                pending_rows += chunk.time_s.size
                rows += chunk.time_s.size
                if pending_rows >= row_group_rows:
                    flush()
            flush()
        finally:
            writer.close()
        accel_bytes = target.stat().st_size
        os.rename(staging, out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return ConversionResult(out, rows, accel_bytes, time.perf_counter() - started, [e.message for e in stream.events])
