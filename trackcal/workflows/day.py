"""A day of service in one run folder: passes found, each processed in its own direction, in one read of the file.

:func:`process_day` reads run.yaml, the GPS (whole: it is small) and the
trolley survey, finds the passes in the fixes
(:func:`trackcal.positioning.passes.find_passes`), and then streams the
accelerations once (:class:`trackcal.io.accel_stream.AccelStream`): the
samples of each pass, with ``margin_s`` either side (the overlap where a
chunk cuts a pass), are collected, processed by
:func:`trackcal.workflows.process.process_run` as a run of its own
direction, written, and dropped. Memory holds one pass and one block of
the file.

Each pass is processed as a single run of its direction: ``reference.travel``
is the pass's, and on a pass towards falling mileposts the physical axle 2
leads, so the channels are renumbered (axle 2 -> 1) and the distance from
the GPS antenna back from the leading axle is ``wheelbase -
antenna_from_axle1_m`` instead of ``antenna_from_axle1_m``. Which heading
grows the mileposts comes from the trolley survey (rows in growing
milepost) where there is one, else from which axle leads
(:func:`trackcal.positioning.passes.leading_axle_from_lag`: axle 1 leads
while mileposts grow).

Outputs (:func:`write` through one staged folder, all or nothing):
``passes.csv``, ``passes/NNN/{profile,defects}.csv`` and
``processing-log.{json,txt}``, ``day-summary.{json,txt}``, ``day-timeline.png``.
"""

from __future__ import annotations

import datetime as _datetime
import hashlib
import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from trackcal import __version__
from trackcal.errors import InputError
from tqdm import tqdm

from trackcal.io.accel_stream import AccelStream, accel_file
from trackcal.io.atomic import atomic_output_dir, run_sha256, sha256_of
from trackcal.io.gps_epochs import read_gps_epochs
from trackcal.io.paramfile import CalibratedParameters
from trackcal.io.run import AccelerometerSpec, AccelRecording, ChannelSpec, GpsFixes, Run, RunMetadata
from trackcal.io.run import GPS_CSV, RUN_YAML, TROLLEY_CSV
from trackcal.io.text import write_utf8
from trackcal.report.figures import save_figure
from trackcal.io.run_reader import read_metadata, read_trolley
from trackcal.linemap.store import AddedRun, add_run, load_snapshot
from trackcal.model.positioning import project_onto_polyline, smooth_track
from trackcal.positioning.passes import PassSpan, find_passes, leading_axle_from_lag
from trackcal.positioning.registration import RegistrationRejected
from trackcal.positioning.samples import fixes_in_survey_crs, transform_fixes
from trackcal.workflows.linemap import write_registered_outputs
from trackcal.workflows.process import ProcessingOptions, load_nrv_limits, process_run, write_outputs

__all__ = ["DayOptions", "PassRecord", "DayResult", "process_day", "PASS_COLUMNS", "is_day_run"]

#: A gap between fixes longer than this is an outage: the smoother bridges only shorter ones [s].
MAX_GPS_GAP_S = 30.0

PASS_COLUMNS = (
    "pass",
    "t_start_s",
    "t_end_s",
    "direction",
    "milepost_start_m",
    "milepost_end_m",
    "length_m",
    "speed_min_km_h",
    "speed_max_km_h",
    "status",
)


@dataclass(frozen=True)
class DayOptions:
    """Options of :func:`process_day`.

    Parameters
    ----------
    processing
        Options of each pass's processing. ``antenna_from_axle1_m`` (or
        run.yaml's) is the antenna's place from the *physical* axle 1; each
        pass gets it from its own leading axle.
    min_pass_length_m
        A pass (or piece of one) shorter than this is skipped [m].
    complete_fraction
        A pass covering at least this fraction of the line's extent (all
        passes together, and the trolley survey) is complete; shorter ones
        are partial.
    margin_s
        Samples and fixes taken either side of a pass [s].
    block_size_bytes
        Bytes of accel.csv parsed at a time (see :class:`~trackcal.io.accel_stream.AccelStream`).
    progress
        Show a progress bar (tqdm).
    map_path
        A line map (:mod:`trackcal.linemap.store`): every processed pass is
        registered to it and added (the store serialises adds: one
        transaction each). None: no map.
    parameter_file
        The parameter file the passes are processed with (recorded by the map).
    """

    processing: ProcessingOptions = field(default_factory=ProcessingOptions)
    map_path: Path | None = None
    parameter_file: Path | None = None
    min_pass_length_m: float = 200.0
    complete_fraction: float = 0.9
    margin_s: float = 10.0
    block_size_bytes: int = 1 << 20
    progress: bool = False


@dataclass
class PassRecord:
    """One row of passes.csv, and what the day summary says about it."""

    number: int
    epoch: int
    t_start_s: float
    t_end_s: float
    direction: str = ""
    milepost_start_m: float = float("nan")
    milepost_end_m: float = float("nan")
    length_m: float = float("nan")
    speed_min_km_per_h: float = float("nan")
    speed_max_km_per_h: float = float("nan")
    status: str = ""
    notes: list[str] = field(default_factory=list)
    defects: int = 0
    map_result: str = ""  # what the line map said when the pass was added (with a map)
    trace: tuple[np.ndarray, np.ndarray] | None = None  # (t, milepost) at 1 Hz, for the timeline plot

    def row(self) -> list[str]:
        def number(value: float) -> str:
            return "NaN" if not np.isfinite(value) else f"{value:.12g}"

        return [
            str(self.number),
            number(self.t_start_s),
            number(self.t_end_s),
            self.direction or "unknown",
            number(self.milepost_start_m),
            number(self.milepost_end_m),
            number(self.length_m),
            number(self.speed_min_km_per_h),
            number(self.speed_max_km_per_h),
            self.status,
        ]


@dataclass
class DayResult:
    run_name: str
    passes: list[PassRecord]
    events: list[str]
    extent_m: tuple[float, float] | None
    timings_s: dict[str, float]
    samples: int
    orientation: str

    def summary(self) -> dict[str, Any]:
        statuses = [p.status.split(":")[0] for p in self.passes]
        processed = [p for p in self.passes if not p.status.startswith("skipped")]
        return {
            "trackcal_version": __version__,
            "run": self.run_name,
            "samples": self.samples,
            "passes": len(self.passes),
            "complete": statuses.count("complete"),
            "partial": statuses.count("partial"),
            "skipped": statuses.count("skipped"),
            "km_processed": round(sum(p.length_m for p in processed if np.isfinite(p.length_m)) / 1000.0, 4),
            "line_extent_m": list(self.extent_m) if self.extent_m else None,
            "orientation": self.orientation,
            "events": list(self.events),
            "skipped_passes": [
                {"pass": p.number, "why": p.status} for p in self.passes if p.status.startswith("skipped")
            ],
            "partial_passes": [
                {"pass": p.number, "why": p.status} for p in self.passes if p.status.startswith("partial")
            ],
            "map": [{"pass": p.number, "result": p.map_result} for p in self.passes if p.map_result],
            "timings_s": {k: round(v, 3) for k, v in self.timings_s.items()},
            "table": [dict(zip(PASS_COLUMNS, p.row())) for p in self.passes],
        }


def is_day_run(folder: str | Path) -> bool:
    """Whether a run folder is a day of service: ``reference.travel: both`` or an accel.parquet."""
    folder = Path(folder)
    if folder.is_file():
        folder = folder.parent
    if (folder / "accel.parquet").is_file():
        return True
    return read_metadata(folder / RUN_YAML).reference.travel == "both"


# ---------------------------------------------------------------------------


@dataclass
class _Pending:
    record: PassRecord
    span: PassSpan
    epoch: int
    fixes: GpsFixes
    heading_class: int
    window: tuple[float, float]
    pieces_t: list[np.ndarray] = field(default_factory=list)
    pieces_v: list[np.ndarray] = field(default_factory=list)


def _pass_metadata(metadata: RunMetadata, direction: str) -> RunMetadata:
    """run.yaml of one pass: its direction, and axle 1 = the leading axle (physical axle 2 on the way back)."""
    channels = metadata.accelerometers.channels
    if direction == "decreasing":
        channels = tuple(ChannelSpec(c.name, 3 - c.axle if c.axle in (1, 2) else c.axle, c.rail) for c in channels)
    accelerometers = AccelerometerSpec(metadata.accelerometers.sample_rate_hz, metadata.accelerometers.units, channels)
    reference = replace(metadata.reference, travel=direction, travel_given=True)
    return replace(metadata, accelerometers=accelerometers, reference=reference)


def _uniform(
    times: list[np.ndarray], values: list[np.ndarray], step: float
) -> tuple[np.ndarray, np.ndarray, list[tuple[float, float]]]:
    """Concatenate pieces; missing samples between them become NaN rows (the chain leaves them out)."""
    t0 = times[0][0]
    last = times[-1][-1]
    count = int(round((last - t0) / step)) + 1
    grid_t = t0 + np.arange(count) * step
    grid_v = np.full((count, values[0].shape[1]), np.nan)
    holes = []
    previous_end = None
    for piece_t, piece_v in zip(times, values):
        first = int(round((piece_t[0] - t0) / step))
        grid_v[first : first + piece_t.size] = piece_v
        grid_t[first : first + piece_t.size] = piece_t
        if previous_end is not None and piece_t[0] - previous_end > 1.5 * step:
            holes.append((previous_end, float(piece_t[0])))
        previous_end = float(piece_t[-1])
    return grid_t, grid_v, holes


def process_day(
    folder: str | Path,
    parameters: CalibratedParameters,
    options: DayOptions | None = None,
    out_dir: str | Path | None = None,
) -> DayResult:
    """Find and process the passes of a day recording; write everything to ``out_dir`` (all or nothing).

    Returns
    -------
    DayResult
        The passes (passes.csv rows), the events (what was skipped and why)
        and the timings.
    """
    options = options or DayOptions()
    folder = Path(folder)
    if folder.is_file():
        folder = folder.parent
    started = time.perf_counter()
    metadata = read_metadata(folder / RUN_YAML)
    trolley = read_trolley(folder / TROLLEY_CSV) if (folder / TROLLEY_CSV).is_file() else None
    if not (folder / GPS_CSV).is_file():
        raise InputError(folder / GPS_CSV, "gps.csv is missing from the run folder")
    epochs, events = read_gps_epochs(folder / GPS_CSV)
    pending = _passes_in_fixes(folder, metadata, epochs, events, options.margin_s)
    timings = {"gps_and_passes": time.perf_counter() - started}
    passes = _DayPasses(folder, metadata, trolley, parameters, options)

    with atomic_output_dir(out_dir) if out_dir is not None else _null_dir() as staging:
        passes.staging = staging
        for item in pending:
            if item.span.approximate_length_m < 0.5 * options.min_pass_length_m:
                item.record.status = (
                    f"skipped: about {item.span.approximate_length_m:.0f} m of travel, "
                    f"shorter than {options.min_pass_length_m:g} m"
                )
        stream = passes.process_while_reading(pending)
        events = [e.message for e in stream.events] + events
        accel_epochs = 1 + sum(1 for e in stream.events if e.kind == "clock")
        if accel_epochs != len(epochs):
            events.append(
                f"accel has {accel_epochs} clock epoch(s) and gps.csv {len(epochs)}: epochs are matched in order"
            )

        results = passes.results
        extent = _grade_passes(results, trolley, options.complete_fraction)
        if not any(r.status == "complete" for r in results):
            events.append("no complete pass in the day: only partial passes (if any) were processed")
        results.sort(key=lambda r: r.number)
        day = DayResult(
            metadata.name,
            results,
            events,
            extent,
            {
                **timings,
                "read_s": passes.t_reading,
                "read_cpu_s": passes.cpu_reading,
                "process_s": passes.t_processing,
                "process_cpu_s": passes.cpu_processing,
                "total_s": time.perf_counter() - started,
            },
            passes.samples,
            passes.orientation_how or "none",
        )
        if staging is not None:
            _write_day(Path(staging), day)
    return day


def _passes_in_fixes(folder: Path, metadata: RunMetadata, epochs, events: list[str], margin_s: float) -> list[_Pending]:
    """The passes in the fixes, epoch by epoch (the heading classes carry over); GPS outages appended to ``events``."""
    pending: list[_Pending] = []
    heading_class, heading = 1, None
    number = 0
    for epoch_index, epoch in enumerate(epochs):
        fixes = epoch.fixes
        x, y, _ = transform_fixes(
            fixes.longitude_deg,
            fixes.latitude_deg,
            metadata.survey_crs,
            gps_file=folder / GPS_CSV,
            metadata_file=folder / RUN_YAML,
            first_row=epoch.first_row,
        )
        spans, _, heading = find_passes(
            fixes.time_s, x, y, max_gap_s=MAX_GPS_GAP_S, first_heading_class=heading_class, reference_heading=heading
        )
        steps = np.diff(fixes.time_s)
        for index in np.flatnonzero(steps > MAX_GPS_GAP_S):
            a, b = float(fixes.time_s[index]), float(fixes.time_s[index + 1])
            events.append(
                f"{GPS_CSV}: no fixes for {a:.1f}-{b:.1f} s "
                f"({b - a:.0f} s, a GPS outage; data rows {epoch.first_row + index}-"
                f"{epoch.first_row + index + 1}): nothing is positioned there, a pass across it is cut"
            )
        for span in spans:
            number += 1
            record = PassRecord(number, epoch_index, span.t_start_s, span.t_end_s)
            for cut in (span.cut_before, span.cut_after):
                if cut.startswith("gps gap"):
                    record.notes.append(f"cut by a GPS outage ({cut.replace('gps gap', 'no fixes')})")
            window = (span.t_start_s - margin_s, span.t_end_s + margin_s)
            keep = (fixes.time_s >= window[0] - 5.0) & (fixes.time_s <= window[1] + 5.0)
            pass_fixes = GpsFixes(
                fixes.time_s[keep], fixes.latitude_deg[keep], fixes.longitude_deg[keep], fixes.altitude_m[keep]
            )
            pending.append(_Pending(record, span, epoch_index, pass_fixes, span.heading_class, window))
            if spans:
                heading_class = spans[-1].heading_class
    return pending


def _grade_passes(results: list[PassRecord], trolley, complete_fraction: float) -> tuple[float, float] | None:
    """The line's extent (the processed passes and the survey), and each processed pass complete or partial on it."""
    processed = [r for r in results if r.status == "processed"]
    if not processed:
        return None
    lows = [min(r.milepost_start_m, r.milepost_end_m) for r in processed]
    highs = [max(r.milepost_start_m, r.milepost_end_m) for r in processed]
    if trolley is not None and trolley.milepost_m is not None:  # the surveyed line counts towards its extent
        lows.append(float(trolley.milepost_m[0]))
        highs.append(float(trolley.milepost_m[-1]))
    extent = (float(min(lows)), float(max(highs)))
    for r in processed:
        covered = r.length_m / max(extent[1] - extent[0], 1e-9)
        reasons = list(r.notes)
        if covered >= complete_fraction and not any(n.startswith(("cut", "accelerometer")) for n in r.notes):
            r.status = "complete"
        else:
            reasons.insert(0, f"covers {r.length_m:.0f} of {extent[1] - extent[0]:.0f} m of the line")
            r.status = "partial: " + "; ".join(reasons)
    return extent


class _DayPasses:
    """The passes of one day processed as the accelerations stream past: each one as soon as its window is read.

    Holds what every pass shares (the run's metadata and survey, the NRV
    limits, the day's data hash), which heading grows the mileposts once a
    pass has told, the records of the passes done and the time spent
    reading and processing.
    """

    def __init__(
        self, folder: Path, metadata: RunMetadata, trolley, parameters: CalibratedParameters, options: DayOptions
    ):
        self.folder, self.metadata, self.trolley = folder, metadata, trolley
        self.parameters, self.options = parameters, options
        self.spec = metadata.accelerometers
        self.step = 1.0 / self.spec.sample_rate_hz
        self.staging: Path | None = None  # the output folder being written, None: nothing written
        self.orientation: int | None = None  # the heading class that grows the mileposts, once known
        self.orientation_how = "trolley survey (rows in growing milepost)" if trolley is not None else ""
        self.limits = options.processing.nrv_limits or load_nrv_limits()  # read once for the day, not per pass
        # A calibrated parameter set is checked against the data hash of the run it processes: the day's
        # folder, hashed at most once (each pass is a Run of its own, whose cached hash would be redone).
        self.day_sha256 = None
        if parameters.provenance and parameters.provenance.get("data_sha256"):
            self.day_sha256 = run_sha256(folder)
        self.day_identity = _day_identity(folder) if options.map_path is not None else None
        # the antenna's place from the physical axle 1 towards axle 2: the option where given, else run.yaml's, else 0
        antenna = options.processing.antenna_from_axle1_m
        if antenna is None:
            antenna = metadata.antenna_from_axle1_m or 0.0
        self.antenna = antenna
        self.wheelbase = metadata.vehicle.wheelbase_m
        self.results: list[PassRecord] = []
        self.samples = 0
        # wall and CPU time of the passes' processing (CPU: what a busy machine does not inflate), and of the reading
        self.t_processing = self.cpu_processing = 0.0
        self.t_reading = self.cpu_reading = 0.0

    def process_while_reading(self, pending: list[_Pending]) -> AccelStream:
        """Read the accelerations once, gather each pass's samples and process it once its window is read."""
        queue = list(pending)
        stream = AccelStream(self.folder, self.spec, block_size_bytes=self.options.block_size_bytes)
        bar = None
        if self.options.progress:
            bar = tqdm(total=len(queue), unit="pass", desc=self.metadata.name[:30])
        tick, cpu_tick = time.perf_counter(), time.process_time()
        for chunk in stream:
            self.t_reading += time.perf_counter() - tick
            self.cpu_reading += time.process_time() - cpu_tick
            self.samples += chunk.time_s.size
            t0, t1 = float(chunk.time_s[0]), float(chunk.time_s[-1])
            while queue and (
                queue[0].epoch < chunk.epoch or (queue[0].epoch == chunk.epoch and queue[0].window[1] < t0)
            ):
                self.finish(queue.pop(0))
                if bar is not None:
                    bar.update(1)
            for item in queue:
                if item.epoch != chunk.epoch or item.window[0] > t1:
                    break
                if item.record.status:
                    continue
                inside = (chunk.time_s >= item.window[0]) & (chunk.time_s <= item.window[1])
                if np.any(inside):
                    item.pieces_t.append(chunk.time_s[inside])
                    item.pieces_v.append(chunk.values[inside])
            tick, cpu_tick = time.perf_counter(), time.process_time()
        self.t_reading += time.perf_counter() - tick
        self.cpu_reading += time.process_time() - cpu_tick
        while queue:
            self.finish(queue.pop(0))
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        return stream

    def finish(self, item: _Pending) -> None:
        """Process one pass whose samples are all read (or skip it, saying why) and let its samples go."""
        tick = time.perf_counter()
        cpu_tick = time.process_time()
        self.results.append(item.record)
        try:
            if not item.record.status:
                self._process(item)
        finally:
            item.pieces_t, item.pieces_v = [], []
            self.t_processing += time.perf_counter() - tick
            self.cpu_processing += time.process_time() - cpu_tick

    def _process(self, item: _Pending) -> None:
        record = item.record
        if not item.pieces_t:
            record.status = "skipped: no accelerometer samples during the pass"
            return
        t, v, holes = _uniform(item.pieces_t, item.pieces_v, self.step)
        for a, b in holes:
            record.notes.append(f"accelerometer samples missing {a:.2f}-{b:.2f} s: processed around the gap")
        direction = self.direction_of(item, t, v)
        if direction is None:
            record.status = (
                "skipped: no stretch at steady speed to tell which axle leads, and no trolley survey "
                "to tell the direction; a later pass decides it for the day"
            )
            return
        pass_run = self._pass_run(record, t, v, item.fixes, direction)
        # the pass's axle 1 is its leading axle: the antenna's place from it towards the trailing axle
        pass_antenna = self.antenna if direction == "increasing" else self.wheelbase - self.antenna
        processing = replace(self.options.processing, antenna_from_axle1_m=pass_antenna, nrv_limits=self.limits)
        try:
            result = process_run(pass_run, self.parameters, processing)
        except (InputError, ValueError) as error:
            record.status = f"skipped: {error}"
            return
        if not _record_positions(record, result, t, self.step, direction):
            record.status = "skipped: the tram does not move in it"
            return
        if record.length_m < self.options.min_pass_length_m:
            record.status = f"skipped: {record.length_m:.0f} m is shorter than {self.options.min_pass_length_m:g} m"
            return
        record.status = "processed"
        added = None
        if self.options.map_path is not None:
            record.map_result, added = _add_to_map(
                self.options, result, pass_run, record, self.metadata, self.day_identity
            )
        if self.staging is not None:
            _write_pass(Path(self.staging) / "passes" / f"{record.number:03d}", result, pass_run, added)

    def _pass_run(self, record: PassRecord, t: np.ndarray, v: np.ndarray, fixes: GpsFixes, direction: str) -> Run:
        """One pass as a run of its own: its direction, its leading axle as axle 1, the day's survey and data hash."""
        metadata = self.metadata
        pass_metadata = _pass_metadata(metadata, direction)
        pass_run = Run(
            metadata=replace(pass_metadata, name=f"{metadata.name} pass {record.number:03d}"),
            accel=AccelRecording(time_s=t, channels={c.name: v[:, j] for j, c in enumerate(self.spec.channels)}),
            gps=fixes,
            trolley=self.trolley,
            path=self.folder,
            known_sha256=self.day_sha256,  # the day's, computed once
        )
        return pass_run

    def direction_of(self, item: _Pending, t: np.ndarray, v: np.ndarray) -> str | None:
        """Which way the pass runs: on the survey where there is one, else by which axle leads (None: not told yet)."""
        folder, metadata, trolley = self.folder, self.metadata, self.trolley
        if trolley is not None:
            # the survey milepost of the first and the last tenth of the pass's fixes
            # (only those are converted and projected)
            inside = np.flatnonzero(
                (item.fixes.time_s >= item.span.t_start_s) & (item.fixes.time_s <= item.span.t_end_s)
            )
            tenth = max(inside.size // 10, 1)
            ends = np.concatenate([inside[:tenth], inside[-tenth:]])
            fx, fy, _ = transform_fixes(
                item.fixes.longitude_deg[ends],
                item.fixes.latitude_deg[ends],
                metadata.survey_crs,
                gps_file=folder / GPS_CSV,
                metadata_file=folder / RUN_YAML,
                first_row=None,
            )
            survey_m = (
                trolley.milepost_m if trolley.milepost_m is not None else np.arange(trolley.x_m.size, dtype=float)
            )
            feet = project_onto_polyline(fx, fy, trolley.x_m, trolley.y_m).interpolate(survey_m)
            return "increasing" if np.median(feet[tenth:]) > np.median(feet[:tenth]) else "decreasing"
        if self.orientation is None:
            names = {(c.axle, c.rail): j for j, c in enumerate(self.spec.channels)}
            pair = next(
                ((names[(1, r)], names[(2, r)]) for r in ("left", "right") if (1, r) in names and (2, r) in names), None
            )
            if pair is None:
                raise InputError(
                    folder / RUN_YAML,
                    "travel: both without a trolley survey needs two axles on one rail to tell which leads",
                    column="accelerometers.channels",
                )
            fx, fy, _ = transform_fixes(
                item.fixes.longitude_deg,
                item.fixes.latitude_deg,
                metadata.survey_crs,
                gps_file=folder / GPS_CSV,
                metadata_file=folder / RUN_YAML,
                first_row=None,
            )
            track = smooth_track(item.fixes.time_s, fx, fy)
            _, velocity = track.at(t)
            speed = np.hypot(velocity[:, 0], velocity[:, 1])
            axle, contrast = leading_axle_from_lag(t, v[:, pair[0]], v[:, pair[1]], speed, metadata.vehicle.wheelbase_m)
            if abs(contrast) < 0.02:
                return None  # no clear answer on this pass (no steady stretch): a later pass decides
            # axle 1 leads while mileposts grow: this heading class grows them if axle 1 leads here
            self.orientation = item.heading_class * (1 if axle == 1 else -1)
            self.orientation_how = (
                f"axle {axle} leads on pass {item.record.number} (trailing-axle delay, contrast {contrast:+.3f}): "
                f"heading class {self.orientation:+d} grows the mileposts"
            )
        return "increasing" if item.heading_class * self.orientation > 0 else "decreasing"


def _record_positions(record: PassRecord, result, t: np.ndarray, step: float, direction: str) -> bool:
    """The pass's times, mileposts, speeds, defects and 1 Hz trace from its processing;
    False if the tram does not move."""
    positions = result.positions
    moving = np.flatnonzero(positions.moving)
    if moving.size < 2 or result.milepost_m.size == 0:
        return False
    first, last = moving[0], moving[-1]
    record.direction = positions.direction
    record.t_start_s, record.t_end_s = float(t[first]), float(t[last])
    record.milepost_start_m = float(positions.milepost_m[first])
    record.milepost_end_m = float(positions.milepost_m[last])
    record.length_m = abs(record.milepost_end_m - record.milepost_start_m)
    speed = positions.speed_m_per_s[positions.moving] * 3.6
    record.speed_min_km_per_h, record.speed_max_km_per_h = float(speed.min()), float(speed.max())
    record.defects = len(result.defects)
    marks = np.arange(first, last + 1, max(int(round(1.0 / step)), 1))
    record.trace = (t[marks], positions.milepost_m[marks])
    if record.direction != direction:
        record.notes.append(f"positioning found the pass {record.direction}, the heading said {direction}")
    return True


def _day_identity(folder: Path) -> str:
    """A cheap identity of a day recording for the map's duplicate check: run.yaml, gps.csv and the accel file's size.

    Hashing the whole accel file would read a 0.3 GB recording a second time.
    """
    accel = accel_file(folder)
    return sha256_of(folder / RUN_YAML, folder / GPS_CSV, f"{accel.name}:{accel.stat().st_size}".encode())


def _add_to_map(
    options: DayOptions, result, pass_run: Run, record: PassRecord, metadata: RunMetadata, identity: str | None
):
    """Register one pass to the line map and add it:
    what the map said (for the pass's notes) and the add (None: not added)."""
    # each pass is its own entry in the map: its identity is the day's plus its number and times
    pass_run = pass_run.with_sha256(
        hashlib.sha256(f"{identity}:pass:{record.number}:{record.t_start_s:.2f}".encode()).hexdigest()
    )
    started = None
    if metadata.started_utc is not None:  # a timezone-aware UTC datetime
        started = (metadata.started_utc + _datetime.timedelta(seconds=record.t_start_s)).strftime("%Y-%m-%dT%H:%M:%SZ")
    try:
        added = add_run(
            options.map_path,
            result,
            pass_run,
            parameter_file=options.parameter_file,
            name=f"{metadata.name}-pass-{record.number:03d}",
            started_utc=started,
        )
    except RegistrationRejected as error:
        if error.reason == "duplicate" and getattr(error, "run_id", None):
            # the day processed again: nothing added, the pass written as the map holds it (as `process RUN --map` does)
            return f"map: not added ({error})", AddedRun.stored(load_snapshot(options.map_path), error.run_id)
        return f"map: not added ({error})", None
    return f"map: added as {added.record.run_id} ({added.record.status})", added


def _write_pass(folder: Path, result, pass_run: Run, added) -> None:
    """DIR/passes/NNN: in the map's frame where the pass is in the map,
    exactly as `process RUN --map` writes one run."""
    if added is not None:
        write_registered_outputs(added, result, pass_run, folder)
    else:
        write_outputs(result, pass_run, folder)


class _null_dir:
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


def _write_day(staging: Path, day: DayResult) -> None:
    lines = [",".join(PASS_COLUMNS)] + [",".join(r.row()) for r in day.passes]
    write_utf8(staging / "passes.csv", "\n".join(lines) + "\n")
    summary = day.summary()
    write_utf8(staging / "day-summary.json", json.dumps(summary, indent=2) + "\n")
    write_utf8(staging / "day-summary.txt", day_summary_text(summary))
    plot_day_timeline(day, staging / "day-timeline.png")


def day_summary_text(summary: dict[str, Any]) -> str:
    """The day summary as text: counts, the pass table, what was skipped and why."""
    out = [
        f"trackcal {summary['trackcal_version']} day summary: {summary['run']}",
        f"{summary['passes']} passes: {summary['complete']} complete, "
        f"{summary['partial']} partial, {summary['skipped']} skipped; "
        f"{summary['km_processed']:.3f} km processed from {summary['samples']} samples",
        f"line extent: {summary['line_extent_m']}",
        f"which heading grows the mileposts: {summary['orientation']}",
        "",
        f"{'pass':>4} {'t_start_s':>10} {'t_end_s':>10} {'direction':>10} "
        f"{'from_m':>10} {'to_m':>10} {'length_m':>9} {'v_km_h':>11}  status",
    ]
    for row in summary["table"]:
        speed = (
            f"{float(row['speed_min_km_h']):.0f}-{float(row['speed_max_km_h']):.0f}"
            if row["speed_max_km_h"] != "NaN"
            else "-"
        )
        out.append(
            f"{row['pass']:>4} {float(row['t_start_s']):>10.1f} {float(row['t_end_s']):>10.1f} {row['direction']:>10} "
            f"{float(row['milepost_start_m']):>10.1f} {float(row['milepost_end_m']):>10.1f} "
            f"{float(row['length_m']):>9.1f} {speed:>11}  {row['status']}"
        )
    out.append("")
    out.append(
        "what was skipped or survived, and why:"
        if summary["events"] or summary["skipped_passes"]
        else "nothing was skipped"
    )
    out.extend(f"  - {e}" for e in summary["events"])
    out.extend(f"  - pass {p['pass']}: {p['why']}" for p in summary["skipped_passes"])
    out.append("timings [s]: " + ", ".join(f"{k} {v}" for k, v in summary["timings_s"].items()))
    return "\n".join(out) + "\n"


def plot_day_timeline(day: DayResult, path: Path | None = None, ax=None):
    """Milepost against time over the day, each pass marked and numbered (complete, partial, skipped)."""
    import matplotlib  # plotting is optional: imported only here

    if ax is None:
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        figure, ax = plt.subplots(figsize=(11, 4.5))
    else:
        figure = ax.figure
    colours = {"complete": "tab:blue", "partial": "tab:orange", "skipped": "tab:grey"}
    for record in day.passes:
        kind = record.status.split(":")[0]
        if record.trace is not None:
            ax.plot(record.trace[0] / 3600.0, record.trace[1], color=colours.get(kind, "k"), lw=1.2)
            middle = len(record.trace[0]) // 2
            ax.annotate(str(record.number), (record.trace[0][middle] / 3600.0, record.trace[1][middle]), fontsize=7)
        else:
            ax.axvspan(record.t_start_s / 3600.0, record.t_end_s / 3600.0, color=colours["skipped"], alpha=0.3)
    for kind, colour in colours.items():
        ax.plot([], [], color=colour, label=kind)
    ax.set_xlabel("time since the start of the recording [h] (per clock epoch)")
    ax.set_ylabel("milepost of the leading axle [m]")
    ax.set_title(f"{day.run_name}: {len(day.passes)} passes")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    if path is not None:
        figure.tight_layout()
        save_figure(figure, path, dpi=110)
        import matplotlib.pyplot as plt

        plt.close(figure)
    return ax


def check_single_pass(run: Run, *, min_pass_length_m: float = 200.0) -> None:
    """Refuse a run whose GPS shows reversals unless it says ``travel: both``: one profile over many passes is nonsense.

    Raises
    ------
    InputError
        Naming gps.csv and the times of the reversals.
    """
    x, y, _ = fixes_in_survey_crs(run)  # a fix that cannot be transformed: one InputError naming gps.csv and its row
    try:
        spans, _, _ = find_passes(run.gps.time_s, x, y)
    except ValueError:
        return  # time that does not increase is reported by the positioning, with its row
    long_enough = [s for s in spans if s.approximate_length_m >= min_pass_length_m]
    reversals = [s for s in long_enough[1:] if s.cut_before == "reversal"]
    if reversals:
        path = (run.path / GPS_CSV) if run.path is not None else Path(GPS_CSV)
        times = ", ".join(f"{s.t_start_s:.0f} s" for s in reversals[:5]) + (", ..." if len(reversals) > 5 else "")
        raise InputError(
            path,
            f"the GPS shows {len(long_enough)} passes with {len(reversals)} "
            f"reversal(s) (departing at {times}), but run.yaml "
            f"says reference.travel: {run.metadata.reference.travel}; "
            f"a recording with reversals (a day of service) needs "
            "reference.travel: both (axles numbered physically), or process it with --passes",
            column="t",
        )
