"""Put the simulator together: config -> run folder plus ground truth.

:func:`simulate` computes everything in memory (a :class:`Simulation`);
:func:`write_simulation` writes ``DIR/run/`` (the run folder, format
``run/1``, through :func:`trackcal.io.run_writer.write_run`) and ``DIR/truth/``
beside it:

``truth/profile.csv``
    ``milepost_m``, ``z_left_mm``, ``z_right_mm`` (the true geometry: what
    the trolley measures without its noise and what the toolkit should
    estimate), ``roughness_left_mm``, ``roughness_right_mm`` (short-wave
    roughness the wheels also ran over), ``stiffness_factor`` (track
    stiffness multiplier), on the fine grid.
``truth/defects.csv``
    the inserted defects, with the largest NRV difference and variation of
    the true profile around each and whether they exceed the limits
    (25 mm, 8 mm over 3 m).
``truth/positions.csv``
    ``t`` (as in accel.csv), ``milepost_m`` of the leading axle, its ``x``,
    ``y`` and ``speed_m_per_s`` at that instant, and ``signal_milepost_m``:
    where the leading axle was when the signal recorded at ``t`` met it
    (earlier by the acquisition delay and the anti-alias group delay).
``truth/channels.csv``
    per channel: axle, rail and the sensitivity factor applied.
``truth/gps.csv``
    per written fix: the true antenna position, the errors added, the
    antenna's true milepost and ``bias_along_m``, the bias along the
    direction of growing mileposts (the time series of the along-track GPS
    bias).
``truth/summary.yaml``
    figures of the simulation (lengths, durations, spectra, vehicle modes,
    sensor chain, GPS statistics, the transformation used), the direction
    of travel, the run seed and ``timing`` (:func:`system_delay`: GPS
    latency, acquisition delay, anti-alias group delay and the system delay
    ``delay_s`` that processing must apply).
``truth/config.yaml``
    the resolved config, every default filled in; simulating it again
    gives the same bytes.

Random streams: one :class:`numpy.random.SeedSequence` per seed, with a
fixed child per component, so that changing one part of a config does not
change the random draws of the others: ``seed`` drives what belongs to the
line and the vehicle (background, roughness, stiffness, gains), ``run_seed``
(default ``seed``) what differs from run to run (sensor noise, GPS,
trolley).
"""

from __future__ import annotations

import datetime
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

import trackcal
from trackcal.model.bogie import WHEELS, BogieParameters, bogie_system
from trackcal.model.irregularity import band_standard_deviation
from trackcal.model.parameters import VEHICLE_FIELDS, VehicleParameters
from trackcal.model.rails import RAILS
from trackcal.errors import ConfigError
from trackcal.io.run import (
    AccelerometerSpec,
    AccelRecording,
    ChannelSpec,
    ReferencePoint,
    Run,
    RunMetadata,
    TravelOfRun,
    TrolleySurvey,
)
from trackcal.io.paramfile import table3_vehicle
from trackcal.io.atomic import atomic_output_dir
from trackcal.io.csv_table import csv_text
from trackcal.io.text import write_utf8
from trackcal.io.run_writer import write_run
from trackcal.simulate.alignment import Alignment, AlignmentElement
from trackcal.simulate.config import (
    Arc,
    BogieVehicle,
    Clothoid,
    QuarterBogieVehicle,
    SimulationConfig,
    VehiclePriors,
    config_to_yaml,
)
from trackcal.simulate.gps import GpsTruth, simulate_gps
from trackcal.simulate.motion import Motion, plan_motion
from trackcal.simulate.sensor import analog_chain, channel_gains, digitise, quantisation_step_m_per_s2
from trackcal.simulate.track import (
    NRV_DIFFERENCE_LIMIT_MM,
    NRV_VARIATION_LIMIT_MM,
    TrackProfile,
    build_track,
)
from trackcal.simulate.trolley import TrolleyTruth, simulate_trolley
from trackcal.simulate.vehicle import simulate_vehicle, wheel_offsets_m
from trackcal.model.vehicle import natural_frequencies_hz

__all__ = [
    "Simulation",
    "simulate",
    "system_delay",
    "track_extent",
    "write_simulation",
    "build_alignment",
    "vehicle_model",
    "simulated_run_metadata",
    "survey_stretch_m",
    "build_line_track",
    "RUN_FOLDER",
    "TRUTH_FOLDER",
]

RUN_FOLDER = "run"
TRUTH_FOLDER = "truth"
_STREAMS = ("background", "roughness", "stiffness", "gains", "noise", "gps", "trolley")
_TRACK_MARGIN_M = 5.0
#: Memory of the simulation per internal sample and per track grid point [bytes]:
#: about 300 measured on the default line (373 k internal samples, 51 k points,
#: 115 MB), rounded up.
_BYTES_PER_SAMPLE = 400


def _check_size(config: SimulationConfig, motion: Motion) -> None:
    """Refuse a config whose simulation would not fit in half the machine's memory (before allocating it)."""
    duration_s = float(motion.duration_s) + float(motion.recording_start_s)
    samples = duration_s * float(config.simulation.rate_hz)
    points = (config.line.end_milepost_m - config.line.start_milepost_m) / float(config.irregularity.grid_step_m)
    needed = _BYTES_PER_SAMPLE * (samples + points)
    try:
        available = 0.5 * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        available = 8e9
    if not needed <= available:  # also catches NaN
        raise ConfigError(
            f"the simulation would need about {needed / 1e9:.3g} GB ({duration_s:.4g} s at simulation.rate_hz "
            f"{config.simulation.rate_hz:g} = {samples:.3g} samples, "
            f"{points:.3g} track points at irregularity.grid_step_m "
            f"{config.irregularity.grid_step_m:g}); at most {available / 1e9:.3g} GB (half this machine's memory): "
            "shorten the run (speed.*, dwell and stop times), lower the rate or coarsen the grid"
        )


@dataclass
class Simulation:
    """Everything :func:`simulate` made, in memory."""

    config: SimulationConfig
    run: Run
    alignment: Alignment
    track: TrackProfile
    motion: Motion
    model: VehicleParameters | BogieParameters
    equivalent_vehicle: VehicleParameters
    gains: dict[str, float]
    sample_time_s: np.ndarray  # accel.csv's t
    leading_milepost_m: np.ndarray  # at sample_time_s
    leading_speed_m_per_s: np.ndarray
    leading_x_m: np.ndarray
    leading_y_m: np.ndarray
    # the continuous axle-box acceleration sampled at the recording's instants, unfiltered: it holds
    # content far above the Nyquist frequency (wheel-rail contact modes near 900 Hz), aliased
    axle_box_m_per_s2: dict[str, np.ndarray]
    # the channels after gain and analog chain (anti-alias filter included), before noise and quantisation
    filtered_m_per_s2: dict[str, np.ndarray]
    gps_truth: GpsTruth
    trolley_truth: TrolleyTruth | None
    distinct_systems: int
    summary: dict[str, Any] = field(default_factory=dict)


def stream_rng(seed: int, stream: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=(_STREAMS.index(stream),)))


def build_alignment(config: SimulationConfig) -> Alignment:
    """The :class:`Alignment` of ``config.line``."""
    elements = []
    curvature = 0.0
    for element in config.line.elements:
        if isinstance(element, Arc):
            k = (1.0 if element.turn == "left" else -1.0) / element.radius_m
            elements.append(AlignmentElement("arc", element.length_m, k, k))
            curvature = k
        elif isinstance(element, Clothoid):
            target = (
                0.0 if element.to_radius_m is None else (1.0 if element.turn == "left" else -1.0) / element.to_radius_m
            )
            elements.append(AlignmentElement("clothoid", element.length_m, curvature, target))
            curvature = target
        else:
            elements.append(AlignmentElement("straight", element.length_m, 0.0, 0.0))
            curvature = 0.0
    anchor = config.line.anchor
    return Alignment(elements, config.line.start_milepost_m, anchor.milepost_m, anchor.x, anchor.y, anchor.azimuth_deg)


def vehicle_model(config: SimulationConfig) -> VehicleParameters | BogieParameters:
    """The simulated vehicle as a model dataclass."""
    values = config.vehicle.model_dump()
    values.pop("model")
    if isinstance(config.vehicle, QuarterBogieVehicle):
        return VehicleParameters(**values).check()
    assert isinstance(config.vehicle, BogieVehicle)
    return BogieParameters(**values).check()


def height_function(config: SimulationConfig):
    points = config.line.heights
    if not points:
        return lambda s: np.zeros_like(np.asarray(s, dtype=float))
    mileposts = np.array([p.milepost_m for p in points])
    heights = np.array([p.height_m for p in points])
    return lambda s: np.interp(np.asarray(s, dtype=float), mileposts, heights)


def simulate(config: SimulationConfig) -> Simulation:
    """Simulate the recording described by ``config`` (deterministic given ``config.seed`` and ``config.run_seed``).

    A config with a ``campaign`` section describes several runs:
    :func:`trackcal.simulate.campaign.simulate_campaign` simulates them.
    """
    if config.campaign is not None:
        raise ConfigError(
            "this config describes a campaign of several runs; simulate it with trackcal.simulate.simulate_campaign"
        )
    alignment = build_alignment(config)
    model = vehicle_model(config)
    equivalent = model.equivalent_quarter_bogie() if isinstance(model, BogieParameters) else model
    motion = _plan(config)
    _check_size(config, motion)
    track = _build_track(config, alignment, motion, wheel_offsets_m(model))
    acquisition = _acquire(config, model, track, motion)
    sample_milepost, sample_speed = motion.state(motion.recording_start_s + acquisition.sample_time_s)
    sample_x, sample_y = alignment.position(sample_milepost)
    gps, gps_truth = simulate_gps(
        config.gps, motion, alignment, config.line.crs, height_function(config), stream_rng(config.streams_seed, "gps")
    )
    trolley, trolley_truth = _survey(config, track, alignment)
    run = Run(
        metadata=simulated_run_metadata(
            config,
            alignment,
            equivalent,
            travel=config.reference.travel,
            started_utc=config.started_utc,
            antenna_from_axle1_m=float(config.gps.antenna_offset_m),
        ),
        accel=AccelRecording(
            time_s=acquisition.sample_time_s,
            channels={name: acquisition.digitised[:, j] for j, name in enumerate(acquisition.names)},
        ),
        gps=gps,
        trolley=trolley,
    )
    simulation = Simulation(
        config=config,
        run=run,
        alignment=alignment,
        track=track,
        motion=motion,
        model=model,
        equivalent_vehicle=equivalent,
        gains=acquisition.gains,
        sample_time_s=acquisition.sample_time_s,
        leading_milepost_m=sample_milepost,
        leading_speed_m_per_s=sample_speed,
        leading_x_m=sample_x,
        leading_y_m=sample_y,
        axle_box_m_per_s2={name: acquisition.true_sampled[:, j] for j, name in enumerate(acquisition.names)},
        filtered_m_per_s2={name: acquisition.sampled[:, j] for j, name in enumerate(acquisition.names)},
        gps_truth=gps_truth,
        trolley_truth=trolley_truth,
        distinct_systems=acquisition.distinct_systems,
    )
    simulation.summary = _summary(simulation, chain_poles=acquisition.chain.poles)
    return simulation


def system_delay(config: SimulationConfig) -> dict[str, float]:
    """The true timing of a simulated recording [s] (see :mod:`trackcal.simulate.config`, *Timing*).

    ``delay_s`` is what processing must shift the GPS fixes by (positive:
    the GPS positions come late relative to the accelerations): the GPS
    latency minus the acquisition's pure delay minus the anti-alias
    filter's group delay at 1 Hz (where the tram's track signal lies; it is
    within 0.1 % of its value at 0 Hz for the corners used here).
    """
    group_delay = 0.0
    spec = config.accelerometers
    if spec.anti_alias is not None:
        from scipy import signal  # scipy is a dependency; only this helper needs signal here

        cutoff = spec.anti_alias.cutoff_hz if spec.anti_alias.cutoff_hz is not None else 0.4 * spec.sample_rate_hz
        _, poles, _ = signal.butter(spec.anti_alias.order, 2 * np.pi * cutoff, "lowpass", analog=True, output="zpk")
        omega = 2 * np.pi * 1.0
        # -d arg H / d omega of H = K / prod (s - p) at s = i omega is sum Re(1 / (i omega - p))
        group_delay = float(np.sum(np.real(1.0 / (1j * omega - poles))))
    return {
        "gps_latency_s": float(config.gps.latency_s),
        "acquisition_delay_s": float(spec.delay_s),
        "anti_alias_group_delay_s": group_delay,
        "delay_s": float(config.gps.latency_s - spec.delay_s - group_delay),
    }


def _plan(config: SimulationConfig) -> Motion:
    try:
        return plan_motion(config.speed, config.direction)
    except ValueError as error:
        raise ConfigError(f"speed: {error}") from None


def track_extent(config: SimulationConfig) -> tuple[float, float]:
    """The stretch a run of ``config`` needs in either direction of travel [m] (what a campaign gives every run)."""
    model = vehicle_model(config)
    behind = float(wheel_offsets_m(model).max()) + config.gps.antenna_offset_m
    lead_in = config.speed.start_speed_kmh / 3.6 * config.speed.lead_in_s if config.speed.start_speed_kmh > 0 else 0.0
    first = config.speed.start_milepost_m - behind - lead_in
    last = config.speed.end_milepost_m + behind + lead_in
    trolley_from, trolley_to = survey_stretch_m(config)
    first, last = min(first, trolley_from) - _TRACK_MARGIN_M, max(last, trolley_to) + _TRACK_MARGIN_M
    first, last = _with_defects(config, first, last)
    return float(first), float(last)


def survey_stretch_m(config: SimulationConfig) -> tuple[float, float]:
    """Where the trolley surveys [m]: its ``from_m`` and ``to_m``, the run's start and end mileposts where not given.

    Parameters
    ----------
    config : SimulationConfig
        The simulator config (for a day, its base config).

    Returns
    -------
    (from_m, to_m) : tuple of float
        The first and the last milepost of the survey [m].
    """
    trolley_from = config.trolley.from_m if config.trolley.from_m is not None else config.speed.start_milepost_m
    trolley_to = config.trolley.to_m if config.trolley.to_m is not None else config.speed.end_milepost_m
    return trolley_from, trolley_to


def _with_defects(config: SimulationConfig, first: float, last: float) -> tuple[float, float]:
    """``first`` and ``last`` [m] widened over every inserted defect, its run-out and a margin."""
    for defect in config.defects:
        first = min(first, defect.milepost_m - getattr(defect, "length_m", 0.0) - _TRACK_MARGIN_M)
        last = max(
            last,
            defect.milepost_m + getattr(defect, "length_m", 0.0) + getattr(defect, "runout_m", 0.0) + _TRACK_MARGIN_M,
        )
    return first, last


def build_line_track(
    config: SimulationConfig, alignment: Alignment, first_m: float, last_m: float, *, track_name: str, covers: str
) -> TrackProfile:
    """The rail profiles of ``config`` from ``first_m`` to ``last_m``, from the config's seed's track streams.

    Parameters
    ----------
    config : SimulationConfig
        The simulator config (for a day, its base config): irregularity, defects, track and seed.
    alignment : Alignment
        The line's alignment; it must cover ``first_m`` to ``last_m``.
    first_m, last_m : float
        The track's first and last milepost [m].
    track_name, covers : str
        For the message when the alignment falls short: which track (``"simulated track"``) and what it covers
        (``"run, bogie, trolley, defects"``), before the margin.

    Returns
    -------
    TrackProfile
        :func:`trackcal.simulate.track.build_track` of the config.

    Raises
    ------
    ConfigError
        The alignment does not cover the track, or the track cannot be built.
    """
    if first_m < alignment.start_milepost_m or last_m > alignment.end_milepost_m:
        raise ConfigError(
            f"the alignment ({alignment.start_milepost_m:g}..{alignment.end_milepost_m:g} m) "
            f"must cover the {track_name} "
            f"{first_m:g}..{last_m:g} m ({covers} and a {_TRACK_MARGIN_M:g} m margin)"
        )
    seed = config.seed
    try:
        return build_track(
            config.irregularity,
            list(config.defects),
            config.track,
            first_m,
            last_m,
            stream_rng(seed, "background"),
            stream_rng(seed, "roughness"),
            stream_rng(seed, "stiffness"),
        )
    except ValueError as error:
        raise ConfigError(f"irregularity/defects/track: {error}") from None


def _build_track(config: SimulationConfig, alignment: Alignment, motion: Motion, offsets: np.ndarray) -> TrackProfile:
    """The rail profiles over everything the run, its bogie, antenna, trolley and defects touch."""
    trolley_from, trolley_to = survey_stretch_m(config)
    behind = offsets.max() + config.gps.antenna_offset_m  # the bogie and the antenna trail the leading axle
    run_first = float(np.min(motion.milepost_m)) - (behind if config.direction > 0 else 0.0)
    run_last = float(np.max(motion.milepost_m)) + (behind if config.direction < 0 else 0.0)
    first = min(run_first, trolley_from) - _TRACK_MARGIN_M
    last = max(run_last, trolley_to) + _TRACK_MARGIN_M
    first, last = _with_defects(config, first, last)
    if config.track.extent_m is not None:
        needed = (first + _TRACK_MARGIN_M, last - _TRACK_MARGIN_M)
        first, last = config.track.extent_m
        if first > needed[0] or last < needed[1]:
            raise ConfigError(
                f"track.extent_m {first:g}..{last:g} m must cover what the run touches, {needed[0]:g}..{needed[1]:g} m"
            )
    return build_line_track(
        config, alignment, first, last, track_name="simulated track", covers="run, bogie, trolley, defects"
    )


@dataclass
class _Acquisition:
    names: list[str]
    gains: dict[str, float]
    chain: Any
    sample_time_s: np.ndarray
    sampled: np.ndarray  # after gain and analog chain
    true_sampled: np.ndarray  # the axle-box acceleration at the sampling instants
    digitised: np.ndarray
    distinct_systems: int


def _acquire(
    config: SimulationConfig, model: VehicleParameters | BogieParameters, track: TrackProfile, motion: Motion
) -> _Acquisition:
    """Vehicle and acquisition simulated as one system at the internal rate, sampled after the anti-alias filter."""
    spec = config.accelerometers
    fs = spec.sample_rate_hz
    ratio = int(round(config.simulation.rate_hz / fs))
    fi = fs * ratio
    lead = int(round(motion.recording_start_s * fi))
    sample_count = int(np.floor(motion.duration_s * fs + 1e-9)) + 1
    internal_count = lead + ratio * (sample_count - 1) + 1
    internal_time = motion.recording_start_s + (np.arange(internal_count) - lead) / fi
    # the recorded stream lags the axle-box by the acquisition's pure delay
    leading, _ = motion.state(internal_time - spec.delay_s) if spec.delay_s else motion.state(internal_time)
    gains = channel_gains(spec, stream_rng(config.seed, "gains"))
    names = list(spec.channels)
    selection = np.zeros((len(names), len(WHEELS)))
    for row, channel in enumerate(spec.channels.values()):
        selection[row, WHEELS.index((channel.axle, channel.rail))] = 1.0
    chain = analog_chain(spec)
    first_output = lead % ratio
    response = simulate_vehicle(
        model,
        track,
        internal_time[first_output:],
        leading[first_output:],
        acquisition=(selection, np.array([gains[name] for name in names]), chain),
        output_stride=ratio,
        direction=config.direction,
    )
    skip = (lead - first_output) // ratio  # output samples of the lead-in
    sampled = response.acquired_m_per_s2[skip:]
    assert sampled.shape[0] == sample_count
    return _Acquisition(
        names=names,
        gains=gains,
        chain=chain,
        sample_time_s=np.arange(sample_count) / fs,
        sampled=sampled,
        true_sampled=response.acceleration_m_per_s2[skip:] @ selection.T,
        digitised=digitise(sampled, spec, stream_rng(config.streams_seed, "noise")),
        distinct_systems=response.distinct_systems,
    )


def _survey(
    config: SimulationConfig, track: TrackProfile, alignment: Alignment
) -> tuple[TrolleySurvey | None, TrolleyTruth | None]:
    if not config.trolley.enabled:
        return None, None
    try:
        return simulate_trolley(
            config.trolley,
            track,
            alignment,
            config.speed.start_milepost_m,
            config.speed.end_milepost_m,
            stream_rng(config.streams_seed, "trolley"),
        )
    except ValueError as error:
        raise ConfigError(f"trolley: {error}") from None


def simulated_run_metadata(
    config: SimulationConfig,
    alignment: Alignment,
    equivalent: VehicleParameters,
    *,
    travel: TravelOfRun,
    started_utc: datetime.datetime | None,
    antenna_from_axle1_m: float | None,
) -> RunMetadata:
    """run.yaml of a simulated recording (one run, or a whole day of service: :mod:`trackcal.simulate.day`).

    The accelerometers and the survey CRS are the config's, the reference point is the alignment's position at
    ``config.reference_milepost_m`` (rounded to the mm), the vehicle priors are :func:`run_yaml_vehicle_priors`.

    Parameters
    ----------
    config : SimulationConfig
        The simulator config (for a day, its base config).
    alignment : Alignment
        The line's alignment, where the reference point is placed.
    equivalent : VehicleParameters
        The quarter-bogie equivalent to the simulated vehicle (run.yaml's priors when the config asks for them).
    travel : {'increasing', 'decreasing', 'both'}
        run.yaml's ``reference.travel`` (given, ``travel_given`` True).
    started_utc : datetime.datetime or None
        When the recording started (timezone-aware UTC), or None.
    antenna_from_axle1_m : float or None
        The GPS antenna's place from axle 1 towards axle 2 [m].

    Returns
    -------
    RunMetadata
        The run.yaml of the recording, named ``config.name``.
    """
    spec = config.accelerometers
    reference_milepost = config.reference_milepost_m
    ref_x, ref_y = alignment.position(np.array([reference_milepost]))
    vehicle_prior, defaulted = run_yaml_vehicle_priors(config, equivalent)
    return RunMetadata(
        name=config.name,
        vehicle=vehicle_prior,
        vehicle_defaulted=defaulted,
        accelerometers=AccelerometerSpec(
            sample_rate_hz=spec.sample_rate_hz,
            units=spec.units,
            channels=tuple(ChannelSpec(name, c.axle, c.rail) for name, c in spec.channels.items()),
        ),
        survey_crs=config.line.crs,
        reference=ReferencePoint(
            milepost_m=reference_milepost,
            x=float(np.round(ref_x[0], 3)),
            y=float(np.round(ref_y[0], 3)),
            travel=travel,
            travel_given=True,
        ),
        antenna_from_axle1_m=antenna_from_axle1_m,
        started_utc=started_utc,
    )


def run_yaml_vehicle_priors(
    config: SimulationConfig, equivalent: VehicleParameters
) -> tuple[VehicleParameters, tuple[str, ...]]:
    choice = config.run_yaml_vehicle
    if choice == "equivalent":
        return equivalent, ()
    if choice == "none":
        return table3_vehicle(), VEHICLE_FIELDS
    assert isinstance(choice, VehiclePriors)
    given = {name: value for name, value in choice.model_dump().items() if value is not None}
    return VehicleParameters.from_dict(given, defaults=table3_vehicle()), tuple(
        name for name in VEHICLE_FIELDS if name not in given
    )


# ---------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------


def write_simulation(simulation: Simulation, out_dir: str | Path, *, overwrite: bool = False) -> tuple[Path, Path]:
    """Write ``out_dir/run/`` and ``out_dir/truth/``.

    Both folders are written into one temporary sibling of ``out_dir``,
    which is exchanged with ``out_dir`` in one step (see
    :func:`trackcal.io.atomic.atomic_output_dir`): neither appears
    half-written and the pair always belongs together. ``overwrite`` replaces
    existing ones (only folders this function would have written: a run
    folder, and a truth folder holding summary.yaml).

    Returns
    -------
    run_dir, truth_dir
    """
    out_dir = Path(out_dir)
    run_dir = out_dir / RUN_FOLDER
    truth_dir = out_dir / TRUTH_FOLDER
    if truth_dir.exists():
        if not overwrite:
            raise ConfigError(f"{truth_dir} already exists; pass --overwrite to replace it")
        if not truth_dir.is_dir() or not (truth_dir / "summary.yaml").is_file():
            raise ConfigError(f"{truth_dir} exists and is not a simulator truth folder; it is not replaced")
    if run_dir.exists() or run_dir.is_symlink():
        if not overwrite:
            raise ConfigError(f"{run_dir} already exists; pass --overwrite to replace it")
        if (
            not run_dir.is_dir()
            or run_dir.is_symlink()
            or not ((run_dir / "run.yaml").is_file() or not any(run_dir.iterdir()))
        ):
            raise ConfigError(f"{run_dir} exists and is not a run folder (no run.yaml); it is not replaced")
    files = _truth_files(simulation)  # everything that can fail on the data fails before touching the disk
    # run/ and truth/ are staged together and swapped in by one exchange of out_dir: a kill at any
    # moment leaves the old pair or the new one, never a new run beside an old truth
    with atomic_output_dir(out_dir, replaced=(RUN_FOLDER, TRUTH_FOLDER)) as staging:
        write_run(simulation.run, staging / RUN_FOLDER)
        (staging / TRUTH_FOLDER).mkdir()
        for name, text in files.items():
            # the staging folder is swapped in whole, so plain writes are atomic enough here
            write_utf8(staging / TRUTH_FOLDER / name, text, sync=True)
    return run_dir, truth_dir


def _truth_files(simulation: Simulation) -> dict[str, str]:
    config = simulation.config
    track = simulation.track
    every, offset = 1, 0
    if config.truth.profile_step_m is not None:
        every = int(round(config.truth.profile_step_m / config.irregularity.grid_step_m))
        # rows on whole multiples of the truth step
        index = np.rint(track.milepost_m[:every] / config.irregularity.grid_step_m).astype(np.int64)
        offset = int(np.flatnonzero(index % every == 0)[0])
    grid = slice(offset, None, every)
    profile = csv_text(
        ["milepost_m", "z_left_mm", "z_right_mm", "roughness_left_mm", "roughness_right_mm", "stiffness_factor"],
        [
            np.round(track.milepost_m[grid], 4),
            np.round(track.geometry_left_m[grid] * 1e3, 4),
            np.round(track.geometry_right_m[grid] * 1e3, 4),
            np.round(track.roughness_left_m[grid] * 1e3, 5),
            np.round(track.roughness_right_m[grid] * 1e3, 5),
            np.round(track.stiffness_factor(track.milepost_m[grid]), 6),
        ],
    )
    defects = track.defects
    defect_csv = csv_text(
        [
            "number",
            "label",
            "kind",
            "rail",
            "milepost_m",
            "start_m",
            "end_m",
            "length_m",
            "depth_mm",
            "max_difference_mm",
            "max_variation_mm",
            "exceeds_difference",
            "exceeds_variation",
        ],
        [
            [d.number for d in defects],
            [d.label for d in defects],
            [d.kind for d in defects],
            [d.rail for d in defects],
            [round(d.milepost_m, 4) for d in defects],
            [round(d.start_m, 4) for d in defects],
            [round(d.end_m, 4) for d in defects],
            [round(d.length_m, 4) for d in defects],
            [round(d.depth_mm, 4) for d in defects],
            [round(d.max_difference_mm, 3) for d in defects],
            [round(d.max_variation_mm, 3) for d in defects],
            [d.exceeds_difference for d in defects],
            [d.exceeds_variation for d in defects],
        ],
    )
    spec = config.accelerometers
    channels = csv_text(
        ["channel", "axle", "rail", "gain"],
        [
            list(spec.channels),
            [c.axle for c in spec.channels.values()],
            [c.rail for c in spec.channels.values()],
            [round(simulation.gains[n], 9) for n in spec.channels],
        ],
    )
    gps = simulation.gps_truth
    gps_csv = csv_text(
        [
            "t",
            "true_x",
            "true_y",
            "true_alt",
            "bias_x_m",
            "bias_y_m",
            "noise_x_m",
            "noise_y_m",
            "altitude_error_m",
            "antenna_milepost_m",
            "bias_along_m",
        ],
        [
            gps.time_s,
            np.round(gps.true_x_m, 4),
            np.round(gps.true_y_m, 4),
            np.round(gps.true_height_m, 4),
            np.round(gps.bias_x_m, 4),
            np.round(gps.bias_y_m, 4),
            np.round(gps.noise_x_m, 4),
            np.round(gps.noise_y_m, 4),
            np.round(gps.altitude_error_m, 4),
            np.round(gps.antenna_milepost_m, 4),
            np.round(gps.bias_along_m, 4),
        ],
    )
    files = {
        "profile.csv": profile,
        "defects.csv": defect_csv,
        "channels.csv": channels,
        "gps.csv": gps_csv,
        "summary.yaml": yaml.safe_dump(simulation.summary, sort_keys=False, width=100),
        "config.yaml": "# resolved simulator config: every default filled in\n" + config_to_yaml(config),
    }
    if config.truth.positions:
        timing = system_delay(config)
        lag = timing["acquisition_delay_s"] + timing["anti_alias_group_delay_s"]
        signal_milepost, _ = simulation.motion.state(
            simulation.motion.recording_start_s + simulation.sample_time_s - lag
        )
        files["positions.csv"] = csv_text(
            ["t", "milepost_m", "x", "y", "speed_m_per_s", "signal_milepost_m"],
            [
                simulation.sample_time_s,
                np.round(simulation.leading_milepost_m, 4),
                np.round(simulation.leading_x_m, 4),
                np.round(simulation.leading_y_m, 4),
                np.round(simulation.leading_speed_m_per_s, 4),
                np.round(signal_milepost, 4),
            ],
        )
    return files


def _round(value: float, digits: int = 6) -> float:
    return float(f"{float(value):.{digits}g}")


def _summary(simulation: Simulation, chain_poles: np.ndarray) -> dict[str, Any]:
    config = simulation.config
    track = simulation.track
    motion = simulation.motion
    recorded = (track.milepost_m >= config.speed.start_milepost_m) & (track.milepost_m <= config.speed.end_milepost_m)
    profile_stats = {}
    for rail in RAILS:
        z = track.geometry(rail)[recorded] * 1e3
        profile_stats[rail] = {"std_mm": _round(np.std(z), 4), "max_abs_mm": _round(np.max(np.abs(z)), 4)}
    spectrum = config.irregularity.spectrum
    expected = {}
    if spectrum != "none":
        for band, (short, long) in {"D1": (3, 25), "D2": (25, 70), "D3": (70, 150)}.items():
            lo, hi = max(short, config.irregularity.shortest_m), min(long, config.irregularity.longest_m)
            expected[band] = (
                _round(band_standard_deviation(spectrum, lo, hi) * 1e3 * config.irregularity.scale, 4)
                if lo < hi
                else 0.0
            )
    model = simulation.model
    if isinstance(model, BogieParameters):
        system, _ = bogie_system(model)
        vehicle = {
            "model": "bogie",
            "contact_stiffness_N_per_m": _round(model.contact_stiffness(), 6),
            "static_wheel_load_N": _round(model.static_wheel_load_N(), 6),
            "undamped_frequencies_hz": [_round(f, 4) for f in system.natural_frequencies_hz()],
        }
    else:
        vehicle = {
            "model": "quarter_bogie",
            "undamped_frequencies_hz": [_round(f, 4) for f in natural_frequencies_hz(model)],
        }
    vehicle["equivalent_quarter_bogie"] = {k: _round(v, 8) for k, v in simulation.equivalent_vehicle.as_dict().items()}
    speed = simulation.leading_speed_m_per_s * 3.6
    gps = simulation.gps_truth
    step = quantisation_step_m_per_s2(config.accelerometers)
    summary = {
        "generator": f"trackcal {trackcal.__version__} simulate",
        "name": config.name,
        "seed": config.seed,
        "run_seed": config.streams_seed,
        "travel": config.reference.travel,
        "started_utc": None if config.started_utc is None else config.started_utc.strftime("%Y-%m-%dT%H:%M:%SZ"),
        "timing": {name: _round(value, 8) for name, value in system_delay(config).items()},
        "recording": {
            "start_milepost_m": config.speed.start_milepost_m,
            "end_milepost_m": config.speed.end_milepost_m,
            "duration_s": _round(motion.duration_s, 8),
            "samples": int(simulation.sample_time_s.size),
            "max_speed_kmh": _round(float(np.max(speed)), 5),
            "mean_moving_speed_kmh": _round(float(np.mean(speed[speed > 1.0])), 5),
        },
        "track": {
            "grid_step_m": config.irregularity.grid_step_m,
            "grid_first_m": _round(track.milepost_m[0], 10),
            "grid_last_m": _round(track.milepost_m[-1], 10),
            "spectrum": spectrum,
            "expected_std_mm_per_band": expected,
            "profile_over_recording": profile_stats,
            "defects": len(track.defects),
            "defects_exceeding_nrv": sum(1 for d in track.defects if d.exceeds_difference or d.exceeds_variation),
            "nrv_limits_mm": {"difference": NRV_DIFFERENCE_LIMIT_MM, "variation_3m": NRV_VARIATION_LIMIT_MM},
            "distinct_track_stiffness_systems": int(simulation.distinct_systems),
        },
        "vehicle": vehicle,
        "accelerometers": {
            "channel_gains": {name: _round(g, 8) for name, g in simulation.gains.items()},
            "analog_poles_hz": [_round(abs(p) / (2 * np.pi), 5) for p in chain_poles],
            "quantisation_step_m_per_s2": None if step is None else _round(step, 6),
            "noise_rms_m_per_s2": _round(config.accelerometers.noise_rms_g * 9.80665, 6),
        },
        "gps": {
            "fixes_written": int(gps.time_s.size),
            "fixes_dropped": int(gps.fixes_expected - gps.time_s.size),
            "horizontal_error_rms_m": _round(
                float(np.sqrt(np.mean((gps.bias_x_m + gps.noise_x_m) ** 2 + (gps.bias_y_m + gps.noise_y_m) ** 2))), 5
            )
            if gps.time_s.size
            else None,
            "transformation": gps.transform,
            "bias_along_rms_m": _round(float(np.sqrt(np.mean(gps.bias_along_m**2))), 5) if gps.time_s.size else None,
        },
        "trolley": None
        if simulation.trolley_truth is None
        else {
            "points": int(simulation.trolley_truth.milepost_m.size),
            "first_m": _round(simulation.trolley_truth.milepost_m[0], 10),
            "last_m": _round(simulation.trolley_truth.milepost_m[-1], 10),
        },
    }
    return summary
