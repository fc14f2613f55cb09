"""A day of service in one recording: round trips between the termini, written in chunks.

A day config is a simulator config (:mod:`trackcal.simulate.config`: the
line, track, defects, vehicle, accelerometers, GPS, trolley) plus a ``day``
block. ``speed`` describes one traversal from ``start_milepost_m`` to
``end_milepost_m`` (the termini): its ``targets`` are the speed profile
between stations, its ``stops`` the stations with their dwell times; the
way back runs the same profile mirrored (same speed limits at the same
places, same stations).

``day`` keys (defaults in brackets):

``round_trips`` [2]: a round trip is two passes, there and back.
``first_direction`` [increasing]: the first pass grows the mileposts or not.
``start_standstill_s`` [120], ``end_standstill_s`` [120]: standing at the
first and the last terminus before the first and after the last pass.
``terminus_dwell_s`` [300]: standing at a terminus between two passes (the
reversal). ``depot``: ``{after_pass: N, duration_s: S}`` a standstill of S
seconds after pass N instead of the terminus dwell (null: none).
``speed_scales`` [[1.0]]: each pass runs the speed targets times one of
these factors, drawn per pass from the seed (timetable variants).
``gps_outages`` [[]]: ``{start_s, duration_s}`` no fixes at those times
(besides ``gps.gaps``, which are places, e.g. a bridge, met on every pass).
``started_utc`` [2026-03-14T05:00:00Z]: written to run.yaml.
``antenna_from_axle1_m`` [0]: GPS antenna position from axle 1 towards axle 2.
``accel_format`` [csv]: ``csv`` or ``parquet`` (accel.parquet).
``chunk_s`` [600]: the recording is generated and written this many seconds
at a time (memory stays bounded whatever the length of the day).

The recording has ``reference.travel: both`` and its axles are numbered
physically (``run-format.md``): axle 1 leads while the mileposts grow, axle
2 while they fall. The vehicle's response to one traversal in one direction
at one speed scale is the same on every pass with those (the track does not
change within a day), so it is simulated once per (direction, scale) in the
time domain (:func:`trackcal.simulate.vehicle.simulate_vehicle`, the way
back on the mirrored track) and placed at each pass; sensor noise and GPS
errors are drawn afresh for every sample and fix. Deterministic by seed.

Truth (``DIR/truth/``): ``passes.csv`` (pass, t_start_s, t_end_s, direction,
milepost_start_m, milepost_end_m of the leading axle, speed_scale),
``profile.csv`` (the true geometry), ``summary.yaml``, ``config.yaml``.
"""

from __future__ import annotations

import datetime
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import pyarrow as pa
import yaml
from pydantic import Field, ValidationError
from tqdm import tqdm

import trackcal
from trackcal.errors import ConfigError, TrackcalError
from trackcal.io.csv_table import csv_text  # the format's one CSV writer
from trackcal.io.accel_stream import ACCEL_CSV, ACCEL_PARQUET, AccelWriter
from trackcal.io.text import read_utf8, write_utf8
from trackcal.io.run import STANDARD_GRAVITY_M_PER_S2, RunMetadata
from trackcal.model.bogie import WHEELS, BogieParameters
from trackcal.io.documents import FrozenStrictModel as _Strict  # the one strict model base (unknown keys are errors)
from trackcal.io.run_writer import run_yaml_text  # and run.yaml's writer
from trackcal.simulate.config import (
    NonNegativeFloat,
    PositiveFloat,
    SimulationConfig,
    Speed,
    SpeedTarget,
    Stop,
    config_to_yaml,
    parse_config,
    validation_problems,
)
from trackcal.simulate.gps import simulate_gps
from trackcal.simulate.motion import Motion, plan_motion
from trackcal.simulate.runner import (
    build_alignment,
    build_line_track,
    height_function,
    simulated_run_metadata,
    stream_rng,
    survey_stretch_m,
    vehicle_model,
)
from trackcal.simulate.sensor import analog_chain, channel_gains, digitise
from trackcal.simulate.track import TrackProfile
from trackcal.simulate.trolley import simulate_trolley
from trackcal.simulate.vehicle import simulate_vehicle

__all__ = [
    "DaySection",
    "DayConfig",
    "load_day_config",
    "is_day_config",
    "simulate_day",
    "simulate_fleet",
    "DayTruthPass",
]

_TRACK_MARGIN_M = 5.0


class Depot(_Strict):
    after_pass: Annotated[int, Field(ge=1)]
    duration_s: PositiveFloat


class GpsOutage(_Strict):
    start_s: NonNegativeFloat
    duration_s: PositiveFloat


class DaySection(_Strict):
    round_trips: Annotated[int, Field(ge=1)] = 2
    first_direction: Literal["increasing", "decreasing"] = "increasing"
    start_standstill_s: NonNegativeFloat = 120.0
    end_standstill_s: NonNegativeFloat = 120.0
    terminus_dwell_s: PositiveFloat = 300.0
    depot: Depot | None = None
    speed_scales: list[PositiveFloat] = Field(default_factory=lambda: [1.0], min_length=1)
    gps_outages: list[GpsOutage] = Field(default_factory=list)
    started_utc: str = "2026-03-14T05:00:00Z"
    antenna_from_axle1_m: float = 0.0
    accel_format: Literal["csv", "parquet"] = "csv"
    chunk_s: PositiveFloat = 600.0


@dataclass(frozen=True)
class DayConfig:
    """A simulator config and its ``day`` block."""

    base: SimulationConfig
    day: DaySection


@dataclass(frozen=True)
class DayTruthPass:
    number: int
    t_start_s: float
    t_end_s: float
    direction: str
    milepost_start_m: float
    milepost_end_m: float
    speed_scale: float


def is_day_config(path: str | Path) -> bool:
    """Whether the YAML file at ``path`` has a ``day`` block."""
    try:
        document = yaml.safe_load(read_utf8(path))
    except (OSError, TrackcalError, yaml.YAMLError):
        return False  # not a readable day config: the simulator config loader reports what is wrong
    return isinstance(document, dict) and "day" in document


def load_day_config(path: str | Path, *, seed: int | None = None) -> DayConfig:
    """Read a day config (a simulator config with a ``day`` block); errors name the dotted key."""
    path = Path(path)
    try:
        document = yaml.safe_load(read_utf8(path))
    except (OSError, TrackcalError, yaml.YAMLError) as error:
        raise ConfigError(f"{path}: cannot read the day config ({error})") from None
    if not isinstance(document, dict) or "day" not in document:
        raise ConfigError(f"{path}: a day config is a simulator config with a 'day' block")
    document = dict(document)
    block = document.pop("day") or {}
    if seed is not None:
        document["seed"] = seed
    base = parse_config(document, source=str(path))
    try:
        day = DaySection.model_validate(block)
    except ValidationError as error:
        lines = validation_problems(error, block, root=DaySection, prefix="day")
        raise ConfigError(f"{path}: {len(lines)} problem(s) in the day block:\n  " + "\n  ".join(lines)) from None
    if day.depot is not None and day.depot.after_pass >= 2 * day.round_trips:
        raise ConfigError(f"{path}: day.depot.after_pass must be below the number of passes ({2 * day.round_trips})")
    return DayConfig(base=base, day=day)


# ---------------------------------------------------------------------------
# One traversal in one direction (a template)


def _mirrored_speed(speed: Speed, scale: float, direction: str) -> Speed:
    """``speed`` for one pass: scaled, and in the mirrored coordinate u = -s for the way back."""
    targets = [SpeedTarget(from_m=t.from_m, speed_kmh=t.speed_kmh * scale) for t in speed.targets]
    common = dict(
        start_speed_kmh=0.0,
        end_speed_kmh=0.0,
        dwell_start_s=0.0,
        dwell_end_s=0.0,
        lead_in_s=0.0,
        acceleration_m_per_s2=speed.acceleration_m_per_s2,
        braking_m_per_s2=speed.braking_m_per_s2,
    )
    if direction == "increasing":
        return Speed(
            start_milepost_m=speed.start_milepost_m,
            end_milepost_m=speed.end_milepost_m,
            targets=targets,
            stops=list(speed.stops),
            **common,
        )
    starts = [t.from_m for t in targets]
    mirrored = []
    for i in range(len(targets) - 1, -1, -1):
        if starts[i] >= speed.end_milepost_m:
            continue  # beyond the far terminus
        upper = starts[i + 1] if i + 1 < len(targets) and starts[i + 1] < speed.end_milepost_m else None
        begin = -speed.end_milepost_m - 1.0 if upper is None else -upper
        mirrored.append(SpeedTarget(from_m=begin, speed_kmh=targets[i].speed_kmh))
    stops = [Stop(milepost_m=-s.milepost_m, dwell_s=s.dwell_s) for s in reversed(speed.stops)]
    return Speed(
        start_milepost_m=-speed.end_milepost_m,
        end_milepost_m=-speed.start_milepost_m,
        targets=mirrored,
        stops=stops,
        **common,
    )


def _mirrored_track(track: TrackProfile) -> TrackProfile:
    return TrackProfile(
        milepost_m=-track.milepost_m[::-1].copy(),
        geometry_left_m=track.geometry_left_m[::-1].copy(),
        geometry_right_m=track.geometry_right_m[::-1].copy(),
        roughness_left_m=track.roughness_left_m[::-1].copy(),
        roughness_right_m=track.roughness_right_m[::-1].copy(),
        defects=[],
        stiffness_breaks_m=-track.stiffness_breaks_m[::-1].copy(),
        stiffness_values=track.stiffness_values[::-1].copy(),
    )


@dataclass
class _Template:
    direction: str
    scale: float
    motion: Motion  # in the pass's own coordinate (u = s, or u = -s on the way back)
    acquired_m_per_s2: np.ndarray  # (samples, channels) after gain and analog chain, before noise
    moving_s: float  # time from departure to arrival at the far terminus

    @property
    def samples(self) -> int:
        return self.acquired_m_per_s2.shape[0]

    def leading_milepost(self, time_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u, v = self.motion.state(time_s)
        return (u if self.direction == "increasing" else -u), v


def _template(
    config: SimulationConfig, track: TrackProfile, model, gains: np.ndarray, chain, direction: str, scale: float
) -> _Template:
    speed = _mirrored_speed(config.speed, scale, direction)
    try:
        motion = plan_motion(speed)
    except ValueError as error:
        raise ConfigError(f"speed ({direction}, scale {scale:g}): {error}") from None
    fs = config.accelerometers.sample_rate_hz
    ratio = int(round(config.simulation.rate_hz / fs))
    count = int(np.floor(motion.duration_s * fs + 1e-9)) + 1
    internal_time = np.arange(ratio * (count - 1) + 1) / (fs * ratio)
    leading, _ = motion.state(internal_time)
    names = list(config.accelerometers.channels)
    selection = np.zeros((len(names), len(WHEELS)))
    for row, channel in enumerate(config.accelerometers.channels.values()):
        model_axle = channel.axle if direction == "increasing" else 3 - channel.axle  # the leading axle is model axle 1
        selection[row, WHEELS.index((model_axle, channel.rail))] = 1.0
    response = simulate_vehicle(
        model,
        track if direction == "increasing" else _mirrored_track(track),
        internal_time,
        leading,
        acquisition=(selection, gains, chain),
        output_stride=ratio,
    )
    return _Template(
        direction, scale, motion, np.ascontiguousarray(response.acquired_m_per_s2), float(motion.arrival_s[-1])
    )


# ---------------------------------------------------------------------------
# The day


@dataclass
class _Placed:
    number: int
    template: _Template
    start_index: int  # first sample of the pass in the recording


class _DayMotion:
    """Milepost of the GPS antenna and speed over the whole day (the interface simulate_gps uses)."""

    def __init__(self, placed: list[_Placed], fs: float, total: int, wheelbase_m: float, antenna_from_axle1_m: float):
        self.placed = placed
        self.fs = fs
        self.duration_s = (total - 1) / fs
        self.recording_start_s = 0.0
        # simulate_gps shifts the antenna by antenna_offset_m along `direction`; the day's antenna
        # place is in state() already (its offset is 0 there)
        self.direction = 1
        self.wheelbase_m = wheelbase_m
        self.antenna_from_axle1_m = antenna_from_axle1_m

    def state(self, time_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(time_s, dtype=float)
        milepost = np.empty(t.shape)
        speed = np.zeros(t.shape)
        starts = np.array([p.start_index / self.fs for p in self.placed])
        which = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.placed) - 1)
        for index, placed in enumerate(self.placed):
            mask = which == index
            if not np.any(mask):
                continue
            local = np.clip(t[mask] - starts[index], 0.0, None)
            s, v = placed.template.leading_milepost(local)
            # axle 1 is the leading axle while mileposts grow; on the way back it trails by the wheelbase
            axle1 = s if placed.template.direction == "increasing" else s + self.wheelbase_m
            milepost[mask] = axle1 - self.antenna_from_axle1_m
            speed[mask] = v
        return milepost, speed


def simulate_day(
    config: DayConfig,
    out_dir: str | Path,
    *,
    overwrite: bool = False,
    progress: bool = False,
    seed_offset: int = 0,
    template_cache: dict | None = None,
) -> tuple[Path, Path, list[DayTruthPass]]:
    """Simulate and write a day of service: ``out_dir/run/`` (travel: both) and ``out_dir/truth/``.

    The accelerations are generated and written ``day.chunk_s`` at a time;
    memory holds the templates (one traversal each), the GPS fixes and one
    chunk. Both folders are staged and renamed into place.

    ``seed_offset`` changes the draws of everything but the track (gains,
    sensor noise, GPS, timetable): another vehicle or another day on the
    same line. ``template_cache`` (a dict) keeps the simulated traversals
    for the next call with the same config (a fleet of one line).

    Returns
    -------
    run_dir, truth_dir, passes
    """
    base, day = config.base, config.day
    out_dir = Path(out_dir)
    run_dir, truth_dir = out_dir / "run", out_dir / "truth"
    for folder in (run_dir, truth_dir):
        if folder.exists() and not overwrite:
            raise ConfigError(f"{folder} already exists; pass --overwrite to replace it")
    seed = base.seed
    alignment = build_alignment(base)
    model = vehicle_model(base)
    equivalent = model.equivalent_quarter_bogie() if isinstance(model, BogieParameters) else model
    wheelbase = float(model.wheelbase_m)
    track = _day_track(base, day, alignment, wheelbase)
    track_seed, seed = seed, seed + int(seed_offset)  # the track is the line's; the rest is the vehicle's and the day's
    spec = base.accelerometers
    gains_by_name = channel_gains(spec, stream_rng(seed, "gains"))
    names = list(spec.channels)
    gains = np.array([gains_by_name[n] for n in names])
    chain = analog_chain(spec)
    fs = spec.sample_rate_hz
    placed, total = _timetable(base, day, track, model, chain, seed, template_cache)
    truth_passes = [_truth_pass(p, fs) for p in placed]

    motion = _DayMotion(placed, fs, total, wheelbase, day.antenna_from_axle1_m)
    gps_spec = base.gps.model_copy(update={"antenna_offset_m": 0.0})
    gps, gps_truth = simulate_gps(
        gps_spec, motion, alignment, base.line.crs, height_function(base), stream_rng(seed, "gps")
    )
    keep = np.ones(gps.time_s.size, dtype=bool)
    for outage in day.gps_outages:
        keep &= ~((gps.time_s >= outage.start_s) & (gps.time_s < outage.start_s + outage.duration_s))
    trolley = None
    if base.trolley.enabled:
        try:
            trolley, _ = simulate_trolley(
                base.trolley,
                track,
                alignment,
                base.speed.start_milepost_m,
                base.speed.end_milepost_m,
                stream_rng(track_seed, "trolley"),
            )
        except ValueError as error:
            raise ConfigError(f"trolley: {error}") from None
    metadata = simulated_run_metadata(
        base,
        alignment,
        equivalent,
        travel="both",
        started_utc=_utc(day.started_utc),
        antenna_from_axle1_m=day.antenna_from_axle1_m,
    )  # the axles numbered physically

    out_dir.mkdir(parents=True, exist_ok=True)
    staging_run = Path(tempfile.mkdtemp(dir=out_dir, prefix=".run.", suffix=".tmp"))
    staging_truth = Path(tempfile.mkdtemp(dir=out_dir, prefix=".truth.", suffix=".tmp"))
    try:
        _write_run_files(staging_run, metadata, gps, keep, trolley)
        _write_accel(
            staging_run,
            names,
            spec,
            placed,
            total,
            fs,
            day,
            gains,
            np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=(102,))),
            progress,
        )
        _write_truth(staging_truth, config, track, truth_passes, total, fs, gps, keep)
        for staging, final in ((staging_run, run_dir), (staging_truth, truth_dir)):
            if final.exists():
                shutil.rmtree(final)
            os.chmod(staging, 0o755)
            os.rename(staging, final)
    except BaseException:
        shutil.rmtree(staging_run, ignore_errors=True)
        shutil.rmtree(staging_truth, ignore_errors=True)
        raise
    return run_dir, truth_dir, truth_passes


def _day_track(base: SimulationConfig, day: DaySection, alignment, wheelbase_m: float) -> TrackProfile:
    """The line's track under the day: the termini, the bogie, the antenna's place, the trolley and a margin.

    Raises
    ------
    ConfigError
        The alignment does not cover it, or the track cannot be built.
    """
    speed = base.speed
    first = speed.start_milepost_m - wheelbase_m - _TRACK_MARGIN_M - abs(day.antenna_from_axle1_m)
    last = speed.end_milepost_m + wheelbase_m + _TRACK_MARGIN_M + abs(day.antenna_from_axle1_m)
    trolley_from, trolley_to = survey_stretch_m(base)
    first, last = min(first, trolley_from - _TRACK_MARGIN_M), max(last, trolley_to + _TRACK_MARGIN_M)
    return build_line_track(base, alignment, first, last, track_name="day's track", covers="termini, bogie, trolley")


def _timetable(
    base: SimulationConfig, day: DaySection, track: TrackProfile, model, chain, seed: int, template_cache: dict | None
) -> tuple[list[_Placed], int]:
    """Which traversal each pass runs (direction, drawn speed scale) and where it starts; the day's sample count."""
    fs = base.accelerometers.sample_rate_hz
    day_rng = np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=(101,)))
    count = 2 * day.round_trips
    directions = [
        day.first_direction if i % 2 == 0 else ("decreasing" if day.first_direction == "increasing" else "increasing")
        for i in range(count)
    ]
    scales = [float(day.speed_scales[int(day_rng.integers(len(day.speed_scales)))]) for _ in range(count)]
    # The vehicle and the analog chain are linear: a template is simulated with unit gains and each
    # channel scaled by its gain where it is placed, so that trams of a fleet share templates.
    templates: dict[tuple[str, float], _Template] = {} if template_cache is None else template_cache
    for key in dict.fromkeys(zip(directions, scales)):
        if key not in templates:
            templates[key] = _template(base, track, model, np.ones(len(base.accelerometers.channels)), chain, *key)
    placed: list[_Placed] = []
    index = int(round(day.start_standstill_s * fs))
    for number in range(1, count + 1):
        template = templates[(directions[number - 1], scales[number - 1])]
        placed.append(_Placed(number, template, index))
        index += template.samples
        if number == count:
            index += int(round(day.end_standstill_s * fs))
        elif day.depot is not None and number == day.depot.after_pass:
            index += int(round(day.depot.duration_s * fs))
        else:
            index += int(round(day.terminus_dwell_s * fs))
    return placed, index


def _truth_pass(placed: _Placed, fs: float) -> DayTruthPass:
    """passes.csv's row of one pass: from departure to arrival, the leading axle's mileposts."""
    t0 = placed.start_index / fs
    m0, _ = placed.template.leading_milepost(np.array([0.0]))
    m1, _ = placed.template.leading_milepost(np.array([placed.template.moving_s]))
    return DayTruthPass(
        placed.number,
        t0,
        t0 + placed.template.moving_s,
        placed.template.direction,
        float(m0[0]),
        float(m1[0]),
        placed.template.scale,
    )


def _write_run_files(folder: Path, metadata: RunMetadata, gps, keep: np.ndarray, trolley) -> None:
    """run.yaml, gps.csv (the fixes outside the outages) and trolley.csv (if surveyed) into the staging run folder."""
    write_utf8(folder / "run.yaml", run_yaml_text(metadata))
    write_utf8(
        folder / "gps.csv",
        csv_text(
            ("t", "lat", "lon", "alt"),
            [gps.time_s[keep], gps.latitude_deg[keep], gps.longitude_deg[keep], gps.altitude_m[keep]],
            finite=True,
        ),
    )
    if trolley is not None:
        header = ["x", "y", "z_left_mm", "z_right_mm"] + (["milepost_m"] if trolley.milepost_m is not None else [])
        columns = [trolley.x_m, trolley.y_m, trolley.z_left_mm, trolley.z_right_mm] + (
            [trolley.milepost_m] if trolley.milepost_m is not None else []
        )
        write_utf8(folder / "trolley.csv", csv_text(header, columns, finite=True))


def _write_accel(
    folder: Path, names, spec, placed: list[_Placed], total: int, fs: float, day: DaySection, gains, rng, progress: bool
) -> None:
    chunk = max(int(round(day.chunk_s * fs)), 1)
    scale = 1.0 if spec.units == "m/s^2" else 1.0 / STANDARD_GRAVITY_M_PER_S2
    writer = AccelWriter(folder / (ACCEL_PARQUET if day.accel_format == "parquet" else ACCEL_CSV), ["t"] + list(names))
    bar = None
    if progress:
        bar = tqdm(total=total, unit="sample", unit_scale=True, desc="accel")
    try:
        for start in range(0, total, chunk):
            stop = min(start + chunk, total)
            values = np.zeros((stop - start, len(names)))
            for p in placed:
                a, b = max(start, p.start_index), min(stop, p.start_index + p.template.samples)
                if a < b:
                    values[a - start : b - start] = p.template.acquired_m_per_s2[a - p.start_index : b - p.start_index]
            written = np.round(digitise(values * gains, spec, rng) * scale, spec.decimals)
            arrays = [pa.array(np.arange(start, stop) / fs)] + [pa.array(written[:, j]) for j in range(len(names))]
            writer.write(pa.record_batch(arrays, schema=writer.schema), row_group_size=chunk)
            if bar is not None:
                bar.update(stop - start)
    finally:
        writer.close()
        if bar is not None:
            bar.close()


def _write_truth(
    folder: Path, config: DayConfig, track: TrackProfile, passes: list[DayTruthPass], total: int, fs: float, gps, keep
) -> None:
    lines = ["pass,t_start_s,t_end_s,direction,milepost_start_m,milepost_end_m,speed_scale"]
    for p in passes:
        lines.append(
            f"{p.number},{p.t_start_s:.3f},{p.t_end_s:.3f},{p.direction},{p.milepost_start_m:.3f},{p.milepost_end_m:.3f},{p.speed_scale:g}"
        )
    write_utf8(folder / "passes.csv", "\n".join(lines) + "\n")
    step = config.base.truth.profile_step_m or config.base.irregularity.grid_step_m
    every = max(int(round(step / config.base.irregularity.grid_step_m)), 1)
    grid = slice(None, None, every)
    profile = ["milepost_m,z_left_mm,z_right_mm"] + [
        f"{m:.4f},{zl:.4f},{zr:.4f}"
        for m, zl, zr in zip(
            track.milepost_m[grid], track.geometry_left_m[grid] * 1e3, track.geometry_right_m[grid] * 1e3
        )
    ]
    write_utf8(folder / "profile.csv", "\n".join(profile) + "\n")
    summary: dict[str, Any] = {
        "generator": f"trackcal {trackcal.__version__} simulate (day)",
        "name": config.base.name,
        "seed": config.base.seed,
        "samples": int(total),
        "duration_s": (total - 1) / fs,
        "passes": len(passes),
        "reversals": len(passes) - 1,
        "km_travelled": round(sum(abs(p.milepost_end_m - p.milepost_start_m) for p in passes) / 1000.0, 3),
        "gps_fixes_written": int(np.count_nonzero(keep)),
        "gps_outages": [o.model_dump() for o in config.day.gps_outages],
    }
    write_utf8(folder / "summary.yaml", yaml.safe_dump(summary, sort_keys=False))
    resolved = yaml.safe_load(config_to_yaml(config.base))
    resolved["day"] = json.loads(config.day.model_dump_json())
    write_utf8(
        folder / "config.yaml",
        "# resolved day config: every default filled in\n" + yaml.safe_dump(resolved, sort_keys=False, width=100),
    )


def _utc(text: str):
    """``2026-03-14T05:00:00Z`` as a timezone-aware datetime (RunMetadata.started_utc)."""
    moment = datetime.datetime.fromisoformat(text.replace("Z", "+00:00"))
    return (
        moment.replace(tzinfo=datetime.timezone.utc)
        if moment.tzinfo is None
        else moment.astimezone(datetime.timezone.utc)
    )


def simulate_fleet(
    config: DayConfig, out_dir: str | Path, *, vehicles: int = 3, days: int = 2, overwrite: bool = False
) -> list[Path]:
    """A small fleet: ``vehicles`` x ``days`` day recordings of one line, into ``out_dir/<vehicle>-<day>/{run,truth}``.

    Each recording is :func:`simulate_day` of ``config`` with its own seed
    (``seed + 1000 * vehicle + day``: its own sensor gains, noise and GPS
    errors; the same track, which is built from the config's seed), its own
    name and ``started_utc`` (one day apart). Returns the run folders in
    order vehicle by vehicle.
    """
    out_dir = Path(out_dir)
    start = datetime.datetime.fromisoformat(config.day.started_utc.replace("Z", "+00:00"))
    runs = []
    templates: dict = {}  # one line, one vehicle type: the traversals are shared
    for vehicle in range(1, vehicles + 1):
        for number in range(1, days + 1):
            name = f"{config.base.name}-tram{vehicle}-day{number}"
            base = config.base.model_copy(update={"name": name})
            when = (start + datetime.timedelta(days=number - 1)).strftime("%Y-%m-%dT%H:%M:%SZ")
            day = config.day.model_copy(update={"started_utc": when})
            member = DayConfig(base=base, day=day)
            run_dir, _, _ = simulate_day(
                member,
                out_dir / f"tram{vehicle}-day{number}",
                overwrite=overwrite,
                seed_offset=1000 * vehicle + number,
                template_cache=templates,
            )
            runs.append(run_dir)
    return runs
