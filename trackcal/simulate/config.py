"""The simulator's configuration: a YAML file validated by pydantic (v2).

Every key is checked; an unknown key is an error that suggests the nearest
known one, and all errors of a file are reported together, each with its
dotted path. Units are in the key names (``_m``, ``_s``, ``_hz``,
``_kmh``, ``_mm``, ``_g``, ``_deg``, ``_N_per_m`` ...).

Schema (defaults in brackets)
-----------------------------
``name`` [simulated-run]: free text, written to run.yaml.
``seed`` [0]: one integer that fixes every random draw; the same config and
seed give the same files, byte for byte.
``run_seed`` [null: ``seed``]: the seed of what differs from one run of the
line to the next (GPS noise and bias, accelerometer noise, the trolley's
noise); ``seed`` keeps fixing the track, the vehicle and the sensors.
``started_utc`` [null]: when the recording started (ISO 8601, UTC), written
to run.yaml.

``line``: the horizontal alignment.
  ``crs`` [EPSG:23030]: projected CRS of the alignment, the trolley and the
  reference point. ``start_milepost_m``: milepost of the first element.
  ``anchor``: ``milepost_m``, ``x``, ``y`` [m, in crs] and ``azimuth_deg``
  (direction of increasing mileposts there, clockwise from grid north).
  ``elements``: list of ``{type: straight, length_m}``,
  ``{type: arc, length_m, radius_m, turn: left|right}``,
  ``{type: clothoid, length_m, to_radius_m, turn}`` (curvature linear from
  that at the end of the previous element to ``1/to_radius_m`` turning
  ``turn``; ``to_radius_m`` omitted or null: back to straight).
  ``heights``: ``[{milepost_m, height_m}]`` design height of the rail level
  above the geoid [m], linear between points (GPS altitude only).

``irregularity``: background vertical irregularity of each rail.
  ``spectrum`` [german_low]: german_low, german_high, fra_1 ... fra_6, none
  (one-sided densities in m^2/(rad/m), :mod:`trackcal.model.irregularity`).
  ``scale`` [1]: amplitude multiplier. ``shortest_m`` [1], ``longest_m``
  [200]: wavelength band. ``coherence`` [0.8]: between the rails (cross- over
  auto-spectrum). ``grid_step_m`` [0.05]: spacing of the fine grid on
  which the profile is made and the truth written.
  ``roughness``: short-wave roughness per rail, independent between rails:
  ``rms_mm`` [0.02], ``shortest_m`` [0.1], ``longest_m`` [1.0],
  ``exponent`` [-3] (density ~ Omega^exponent); null for none.

``defects``: list of discrete defects (added to the background), each with
``rail`` (left, right, both), ``depth_mm`` (positive down) and an optional
``label``:
  ``{kind: cosine_dip, milepost_m (centre), length_m}``,
  ``{kind: dipped_joint, milepost_m (the joint), length_m (whole V)}``,
  ``{kind: step, milepost_m (start of the drop), ramp_m [0.3], runout_m [10]}``.

``track``: ``stiffness_sections: [{from_m, to_m, factor}]`` multiply the
track stiffness (the quarter-bogie's k1, the bogie's track stiffness) over
a stretch; ``stiffness_variation: {rms_fraction [0.1], segment_m [5]}``
adds a lognormal random factor, constant per segment. ``extent_m``
[null: what the run, its bogie and antenna, the trolley and the defects
touch, plus 5 m]: the stretch over which the track is made; the same
extent and ``seed`` give the same track, so a campaign sets it for all its
runs (both directions touch different ends).

``speed``: the motion of the leading axle.
  ``start_milepost_m``, ``end_milepost_m``; ``start_speed_kmh`` [0] and
  ``end_speed_kmh`` [0]; ``dwell_start_s`` [5] and ``dwell_end_s`` [5]
  standing still (when the speed there is 0); ``lead_in_s`` [20]: travel
  simulated before the start when ``start_speed_kmh`` > 0, not recorded;
  ``acceleration_m_per_s2`` [1.0], ``braking_m_per_s2`` [1.0];
  ``targets: [{from_m, speed_kmh}]`` the speed wanted from a milepost on
  (the train brakes before a lower target, accelerates after a higher
  one); ``stops: [{milepost_m, dwell_s}]`` intermediate stops.

``vehicle``: ``{model: quarter_bogie, m1_kg, m2_kg, k1_N_per_m, k2_N_per_m,
c2_N_s_per_m, wheelbase_m}`` (defaults: the paper's Table 3) or
``{model: bogie, ...}`` with the fields of :class:`trackcal.model.bogie.BogieParameters`.
``run_yaml_vehicle`` [equivalent]: what run.yaml states as vehicle priors:
``equivalent`` (the simulated quarter-bogie, or the bogie's equivalent
quarter-bogie), ``none``, or a mapping of quarter-bogie fields.

``simulation``: ``rate_hz`` [2000] internal rate, an integer multiple of
the sampling rate.

``accelerometers``: ``sample_rate_hz`` [100]; ``delay_s`` [0]: the
recorded accelerations lag the axle-box by this pure delay (a digital
filter's group delay, an offset of the acquisition clock): the sample
stamped t holds the signal of t - delay_s; ``units`` [m/s^2];
``channels`` [az_a1_left, az_a1_right, az_a2_left, az_a2_right]: name ->
``{axle, rail}``; ``sensor_highpass`` [{corner_hz: 0.5, order: 1}] and
``ac_coupling`` [{corner_hz: 0.1, order: 1}] Butterworth high-passes, null
for none; ``anti_alias`` [{order: 6, cutoff_hz: null = 0.4 sample_rate_hz}]
Butterworth low-pass, null for none; ``gain_error_rms`` [0.01] random
relative sensitivity error per channel, ``gains`` {name: factor} to fix
them; ``noise_rms_g`` [0.0005] white noise per sample; ``adc_bits`` [24],
``full_scale_g`` [500]: quantisation step ``2 full_scale / 2^bits`` and
clipping; ``decimals`` [5]: of the written values, in ``units``.

``gps``: ``rate_hz`` [5]; ``noise_m`` [1.5] white, per horizontal axis;
``bias_m`` [2.0] and ``bias_time_constant_s`` [60]: first-order
Gauss-Markov bias per horizontal axis; ``altitude_noise_m`` [3.0],
``altitude_bias_m`` [3.0]; ``latency_s`` [0.1] (a fix stamped t shows the
position at t - latency); ``dropout_rate_per_s`` [0.01] and
``dropout_mean_s`` [1.0]: random outages; ``gaps: [{from_m, to_m}]``
outages where the antenna is between two mileposts; ``antenna_offset_m``
[0]: the antenna's place from axle 1 towards axle 2, i.e. behind the
leading axle in either direction of travel, written to run.yaml as
``vehicle.antenna_from_axle1_m``; ``antenna_height_m`` [3.6] above the rail;
``geoid_undulation_m`` [49.5] (ellipsoidal = orthometric + this);
``lat_lon_decimals`` [7], ``altitude_decimals`` [2].

``trolley``: ``enabled`` [true]; ``from_m``, ``to_m`` [null: the whole
recorded stretch]; ``step_m`` [0.5] and ``step_jitter_m`` [0.05]: spacing
uniform in step +- jitter; ``noise_mm`` [0.3] per rail and point;
``position_noise_m`` [0.002] per axis; ``write_milepost`` [true];
``decimals_mm`` [2], ``position_decimals`` [3].

``reference``: ``milepost_m`` [null: the anchor's], ``travel``
[increasing]: the reference point written to run.yaml (its x, y come from
the alignment) and the direction of travel. ``increasing`` runs the train
from ``speed.start_milepost_m`` to ``speed.end_milepost_m``;
``decreasing`` from ``end_milepost_m`` back to ``start_milepost_m``, with
the same speed targets per stretch of line (a target holds on
``[from_m, next from_m)`` in both directions), the start and end speeds and
dwells of the ends where the train starts and stops (``start_*`` at
``end_milepost_m``). Axle 1 leads in the direction of travel either way;
trolley rows stay in the order of growing mileposts.

Timing: a GPS fix stamped t shows the antenna at t - ``gps.latency_s``, an
acceleration sample stamped t the axle-box at t - ``accelerometers.delay_s``
minus the low-frequency group delay of the anti-alias filter. The system
delay that processing must apply (``trackcal.io.paramfile`` timing block,
GPS positions shifted in time) is therefore latency - delay_s - group
delay; ``truth/summary.yaml`` states it under ``timing``.

``campaign`` [null]: several runs of this line (the same track, vehicle and
sensors; other days). ``runs``: a list of
``{name, seed, travel, speed_kmh, started_utc, trolley}`` (``seed`` is the
run's ``run_seed``; ``speed_kmh`` null keeps ``speed.targets``, a number
replaces them by one target speed; ``trolley`` [false] surveys the run);
``generator``: ``{count, seed [0], speed_kmh [[30, 80]] (uniform),
travel [[increasing, decreasing]] (cycled), first_started_utc,
interval_hours [24], trolley [first]: first, all or none}`` adds ``count``
runs drawn from ``seed``. ``trackcal simulate`` writes ``DIR/<run name>/run``
and ``DIR/<run name>/truth`` per run and ``DIR/campaign.yaml``
(:func:`trackcal.simulate.campaign.simulate_campaign`).

``truth``: ``positions`` [true]: write truth/positions.csv;
``profile_step_m`` [null: the grid step]: spacing of truth/profile.csv.
"""

from __future__ import annotations

import copy
import datetime
import types
import typing
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import yaml
from pydantic import BaseModel, Field, ValidationError, create_model, field_validator, model_validator

from trackcal.model.bogie import BogieParameters
from trackcal.model.irregularity import SPECTRUM_NAMES
from trackcal.model.names import did_you_mean
from trackcal.errors import ConfigError
from trackcal.io.documents import FrozenStrictModel, set_path
from trackcal.io.paramfile import table3_vehicle
from trackcal.io.text import read_utf8

__all__ = [
    "SimulationConfig",
    "Campaign",
    "CampaignRun",
    "CampaignGenerator",
    "load_config",
    "parse_config",
    "apply_overrides",
    "config_to_yaml",
    "validation_problems",
]


PositiveFloat = Annotated[float, Field(gt=0)]
NonNegativeFloat = Annotated[float, Field(ge=0)]
RailChoice = Literal["left", "right", "both"]


# -- line --------------------------------------------------------------------


class Anchor(FrozenStrictModel):
    milepost_m: float
    x: float
    y: float
    azimuth_deg: float = Field(description="direction of increasing mileposts, clockwise from grid north [deg]")


class Straight(FrozenStrictModel):
    type: Literal["straight"]
    length_m: PositiveFloat


class Arc(FrozenStrictModel):
    type: Literal["arc"]
    length_m: PositiveFloat
    radius_m: PositiveFloat
    turn: Literal["left", "right"]


class Clothoid(FrozenStrictModel):
    type: Literal["clothoid"]
    length_m: PositiveFloat
    to_radius_m: PositiveFloat | None = None
    turn: Literal["left", "right"] | None = None

    @model_validator(mode="after")
    def _turn_with_radius(self) -> "Clothoid":
        if self.to_radius_m is not None and self.turn is None:
            raise ValueError("a clothoid to a radius needs 'turn: left' or 'turn: right'")
        return self


Element = Annotated[Union[Straight, Arc, Clothoid], Field(discriminator="type")]


class HeightPoint(FrozenStrictModel):
    milepost_m: float
    height_m: float


class Line(FrozenStrictModel):
    crs: str = "EPSG:23030"
    start_milepost_m: float
    anchor: Anchor
    elements: list[Element] = Field(min_length=1)
    heights: list[HeightPoint] = Field(default_factory=list)

    @field_validator("heights")
    @classmethod
    def _increasing(cls, value: list[HeightPoint]) -> list[HeightPoint]:
        mileposts = [p.milepost_m for p in value]
        if any(b <= a for a, b in zip(mileposts, mileposts[1:])):
            raise ValueError("height points must have increasing milepost_m")
        return value

    @property
    def end_milepost_m(self) -> float:
        return self.start_milepost_m + sum(e.length_m for e in self.elements)


# -- irregularity and defects ------------------------------------------------


class Roughness(FrozenStrictModel):
    rms_mm: NonNegativeFloat = 0.02
    shortest_m: PositiveFloat = 0.1
    longest_m: PositiveFloat = 1.0
    exponent: float = -3.0

    @model_validator(mode="after")
    def _band(self) -> "Roughness":
        if not self.shortest_m < self.longest_m:
            raise ValueError("roughness needs shortest_m < longest_m")
        return self


class Irregularity(FrozenStrictModel):
    spectrum: Literal[SPECTRUM_NAMES + ("none",)] = "german_low"  # type: ignore[valid-type]
    scale: NonNegativeFloat = 1.0
    shortest_m: PositiveFloat = 1.0
    longest_m: PositiveFloat = 200.0
    coherence: Annotated[float, Field(ge=0, le=1)] = 0.8
    grid_step_m: PositiveFloat = 0.05
    roughness: Roughness | None = Field(default_factory=Roughness)

    @model_validator(mode="after")
    def _band(self) -> "Irregularity":
        if not self.shortest_m < self.longest_m:
            raise ValueError("irregularity needs shortest_m < longest_m")
        if self.shortest_m < 2 * self.grid_step_m:
            raise ValueError(f"shortest_m ({self.shortest_m}) must be at least two grid steps ({2 * self.grid_step_m})")
        if self.roughness is not None and self.roughness.shortest_m < 2 * self.grid_step_m:
            raise ValueError(
                f"roughness.shortest_m ({self.roughness.shortest_m}) "
                f"must be at least two grid steps ({2 * self.grid_step_m})"
            )
        return self


class CosineDip(FrozenStrictModel):
    kind: Literal["cosine_dip"]
    milepost_m: float = Field(description="centre")
    length_m: PositiveFloat
    depth_mm: float
    rail: RailChoice
    label: str | None = None


class DippedJoint(FrozenStrictModel):
    kind: Literal["dipped_joint"]
    milepost_m: float = Field(description="the joint")
    length_m: PositiveFloat
    depth_mm: float
    rail: RailChoice
    label: str | None = None


class Step(FrozenStrictModel):
    kind: Literal["step"]
    milepost_m: float = Field(description="start of the drop")
    depth_mm: float
    ramp_m: PositiveFloat = 0.3
    runout_m: PositiveFloat = 10.0
    rail: RailChoice
    label: str | None = None


Defect = Annotated[Union[CosineDip, DippedJoint, Step], Field(discriminator="kind")]


class StiffnessSection(FrozenStrictModel):
    from_m: float
    to_m: float
    factor: PositiveFloat

    @model_validator(mode="after")
    def _order(self) -> "StiffnessSection":
        if not self.from_m < self.to_m:
            raise ValueError("a stiffness section needs from_m < to_m")
        return self


class StiffnessVariation(FrozenStrictModel):
    rms_fraction: Annotated[float, Field(ge=0, le=1)] = 0.1
    segment_m: PositiveFloat = 5.0


class Track(FrozenStrictModel):
    stiffness_sections: list[StiffnessSection] = Field(default_factory=list)
    stiffness_variation: StiffnessVariation | None = None
    extent_m: tuple[float, float] | None = None

    @model_validator(mode="after")
    def _extent(self) -> "Track":
        if self.extent_m is not None and not self.extent_m[0] < self.extent_m[1]:
            raise ValueError("track.extent_m is [from, to] with from < to")
        return self


# -- motion ------------------------------------------------------------------


# The fields are the file's keys: speeds keep the config's spelling `_kmh` (docs/architecture.md, "Names of speeds").
class SpeedTarget(FrozenStrictModel):
    from_m: float
    speed_kmh: PositiveFloat


class Stop(FrozenStrictModel):
    milepost_m: float
    dwell_s: NonNegativeFloat = 20.0


class Speed(FrozenStrictModel):
    start_milepost_m: float
    end_milepost_m: float
    start_speed_kmh: NonNegativeFloat = 0.0
    end_speed_kmh: NonNegativeFloat = 0.0
    dwell_start_s: NonNegativeFloat = 5.0
    dwell_end_s: NonNegativeFloat = 5.0
    lead_in_s: NonNegativeFloat = 20.0
    acceleration_m_per_s2: PositiveFloat = 1.0
    braking_m_per_s2: PositiveFloat = 1.0
    targets: list[SpeedTarget] = Field(min_length=1)
    stops: list[Stop] = Field(default_factory=list)

    @model_validator(mode="after")
    def _consistent(self) -> "Speed":
        if not self.start_milepost_m < self.end_milepost_m:
            raise ValueError(
                "speed needs start_milepost_m < end_milepost_m "
                "(the stretch of line; reference.travel says which way it is run)"
            )
        starts = [t.from_m for t in self.targets]
        if any(b <= a for a, b in zip(starts, starts[1:])):
            raise ValueError("speed targets must have increasing from_m")
        if starts[0] > self.start_milepost_m:
            raise ValueError(f"the first speed target (from_m {starts[0]}) must start at or before start_milepost_m")
        for stop in self.stops:
            if not self.start_milepost_m < stop.milepost_m < self.end_milepost_m:
                raise ValueError(f"stop at {stop.milepost_m} is not between start_milepost_m and end_milepost_m")
        return self


# -- vehicle -----------------------------------------------------------------


def _table3(name: str) -> Any:
    """The paper's Table 3 value of ``name``, from the shipped file (a default of the simulated vehicle)."""
    return Field(default_factory=lambda: float(getattr(table3_vehicle(), name)), gt=0)


class QuarterBogieVehicle(FrozenStrictModel):
    model: Literal["quarter_bogie"]
    m1_kg: float = _table3("m1_kg")
    m2_kg: float = _table3("m2_kg")
    k1_N_per_m: float = _table3("k1_N_per_m")
    k2_N_per_m: float = _table3("k2_N_per_m")
    c2_N_s_per_m: float = _table3("c2_N_s_per_m")
    wheelbase_m: float = _table3("wheelbase_m")


def _bogie_model() -> type[BaseModel]:
    # One field per BogieParameters field, same defaults: the dataclass stays the single definition.
    definitions: dict[str, Any] = {"model": (Literal["bogie"], ...)}
    defaults = BogieParameters()
    for name, value in defaults.as_dict().items():
        if isinstance(value, bool):
            definitions[name] = (bool, value)
        elif value is None:
            definitions[name] = (float | None, None)
        else:
            definitions[name] = (NonNegativeFloat, value)
    return create_model("BogieVehicle", __base__=FrozenStrictModel, **definitions)


BogieVehicle = _bogie_model()
Vehicle = Annotated[Union[QuarterBogieVehicle, BogieVehicle], Field(discriminator="model")]  # type: ignore[valid-type]


class VehiclePriors(FrozenStrictModel):
    m1_kg: PositiveFloat | None = None
    m2_kg: PositiveFloat | None = None
    k1_N_per_m: PositiveFloat | None = None
    k2_N_per_m: PositiveFloat | None = None
    c2_N_s_per_m: PositiveFloat | None = None
    wheelbase_m: PositiveFloat | None = None


class SimulationRate(FrozenStrictModel):
    rate_hz: PositiveFloat = 2000.0


# -- acquisition -------------------------------------------------------------


class HighPass(FrozenStrictModel):
    corner_hz: PositiveFloat
    order: Annotated[int, Field(ge=1, le=8)] = 1


class AntiAlias(FrozenStrictModel):
    order: Annotated[int, Field(ge=1, le=12)] = 6
    cutoff_hz: PositiveFloat | None = None


class Channel(FrozenStrictModel):
    axle: Literal[1, 2]
    rail: Literal["left", "right"]


def _default_channels() -> dict[str, Channel]:
    return {
        "az_a1_left": Channel(axle=1, rail="left"),
        "az_a1_right": Channel(axle=1, rail="right"),
        "az_a2_left": Channel(axle=2, rail="left"),
        "az_a2_right": Channel(axle=2, rail="right"),
    }


class Accelerometers(FrozenStrictModel):
    sample_rate_hz: PositiveFloat = 100.0
    delay_s: NonNegativeFloat = 0.0
    units: Literal["m/s^2", "g"] = "m/s^2"
    channels: dict[str, Channel] = Field(default_factory=_default_channels, min_length=1)
    sensor_highpass: HighPass | None = Field(default_factory=lambda: HighPass(corner_hz=0.5, order=1))
    ac_coupling: HighPass | None = Field(default_factory=lambda: HighPass(corner_hz=0.1, order=1))
    anti_alias: AntiAlias | None = Field(default_factory=AntiAlias)
    gain_error_rms: Annotated[float, Field(ge=0, lt=0.5)] = 0.01
    gains: dict[str, PositiveFloat] = Field(default_factory=dict)
    noise_rms_g: NonNegativeFloat = 0.0005
    adc_bits: Annotated[int, Field(ge=8, le=32)] | None = 24
    full_scale_g: PositiveFloat = 500.0
    decimals: Annotated[int, Field(ge=0, le=12)] = 5

    @model_validator(mode="after")
    def _consistent(self) -> "Accelerometers":
        unknown = [name for name in self.gains if name not in self.channels]
        if unknown:
            raise ValueError(f"gains name channel(s) not in channels: {', '.join(unknown)}")
        places = [(c.axle, c.rail) for c in self.channels.values()]
        if len(set(places)) != len(places):
            raise ValueError("two channels sit on the same axle and rail")
        if self.anti_alias is not None and self.anti_alias.cutoff_hz is not None:
            if not self.anti_alias.cutoff_hz < 0.5 * self.sample_rate_hz:
                raise ValueError("anti_alias.cutoff_hz must lie below half the sampling rate")
        return self


class GpsGap(FrozenStrictModel):
    from_m: float
    to_m: float


class Gps(FrozenStrictModel):
    rate_hz: PositiveFloat = 5.0
    noise_m: NonNegativeFloat = 1.5
    bias_m: NonNegativeFloat = 2.0
    bias_time_constant_s: PositiveFloat = 60.0
    altitude_noise_m: NonNegativeFloat = 3.0
    altitude_bias_m: NonNegativeFloat = 3.0
    latency_s: NonNegativeFloat = 0.1
    dropout_rate_per_s: NonNegativeFloat = 0.01
    dropout_mean_s: PositiveFloat = 1.0
    gaps: list[GpsGap] = Field(default_factory=list)
    antenna_offset_m: NonNegativeFloat = 0.0
    antenna_height_m: float = 3.6
    geoid_undulation_m: float = 49.5
    lat_lon_decimals: Annotated[int, Field(ge=4, le=12)] = 7
    altitude_decimals: Annotated[int, Field(ge=0, le=6)] = 2


class Trolley(FrozenStrictModel):
    enabled: bool = True
    from_m: float | None = None
    to_m: float | None = None
    step_m: PositiveFloat = 0.5
    step_jitter_m: NonNegativeFloat = 0.05
    noise_mm: NonNegativeFloat = 0.3
    position_noise_m: NonNegativeFloat = 0.002
    write_milepost: bool = True
    decimals_mm: Annotated[int, Field(ge=0, le=9)] = 2
    position_decimals: Annotated[int, Field(ge=0, le=9)] = 3

    @model_validator(mode="after")
    def _jitter(self) -> "Trolley":
        if not self.step_jitter_m < self.step_m:
            raise ValueError("trolley.step_jitter_m must be smaller than step_m")
        return self


class Reference(FrozenStrictModel):
    milepost_m: float | None = None
    # the direction the simulated train runs in, written to run.yaml
    travel: Literal["increasing", "decreasing"] = "increasing"


class CampaignRun(FrozenStrictModel):
    name: str | None = None
    seed: Annotated[int, Field(ge=0)]
    travel: Literal["increasing", "decreasing"] = "increasing"
    speed_kmh: PositiveFloat | None = None
    started_utc: datetime.datetime | None = None
    trolley: bool = False

    @field_validator("started_utc")
    @classmethod
    def _utc(cls, value: datetime.datetime | None) -> datetime.datetime | None:
        return _check_utc(value)


class CampaignGenerator(FrozenStrictModel):
    count: Annotated[int, Field(ge=1, le=1000)]
    seed: Annotated[int, Field(ge=0)] = 0
    speed_kmh: tuple[PositiveFloat, PositiveFloat] = (30.0, 80.0)
    travel: list[Literal["increasing", "decreasing"]] = Field(
        default_factory=lambda: ["increasing", "decreasing"], min_length=1
    )
    first_started_utc: datetime.datetime = datetime.datetime(2026, 3, 14, 7, 0, tzinfo=datetime.timezone.utc)
    interval_hours: PositiveFloat = 24.0
    trolley: Literal["first", "all", "none"] = "first"

    @field_validator("first_started_utc")
    @classmethod
    def _utc(cls, value: datetime.datetime) -> datetime.datetime:
        return _check_utc(value)

    @model_validator(mode="after")
    def _range(self) -> "CampaignGenerator":
        if not self.speed_kmh[0] <= self.speed_kmh[1]:
            raise ValueError("campaign.generator.speed_kmh is [lowest, highest]")
        return self


class Campaign(FrozenStrictModel):
    runs: list[CampaignRun] = Field(default_factory=list)
    generator: CampaignGenerator | None = None

    @model_validator(mode="after")
    def _some(self) -> "Campaign":
        if not self.runs and self.generator is None:
            raise ValueError("a campaign needs runs, a generator, or both")
        return self


class Truth(FrozenStrictModel):
    positions: bool = True
    profile_step_m: PositiveFloat | None = None


class SimulationConfig(FrozenStrictModel):
    """The whole simulator configuration (see the module docstring)."""

    name: str = "simulated-run"
    seed: Annotated[int, Field(ge=0)] = 0
    run_seed: Annotated[int, Field(ge=0)] | None = None
    started_utc: datetime.datetime | None = None
    line: Line
    irregularity: Irregularity = Field(default_factory=Irregularity)
    defects: list[Defect] = Field(default_factory=list)
    track: Track = Field(default_factory=Track)
    speed: Speed
    vehicle: Vehicle = Field(default_factory=lambda: QuarterBogieVehicle(model="quarter_bogie"))  # type: ignore[valid-type]
    run_yaml_vehicle: Literal["equivalent", "none"] | VehiclePriors = "equivalent"
    simulation: SimulationRate = Field(default_factory=SimulationRate)
    accelerometers: Accelerometers = Field(default_factory=Accelerometers)
    gps: Gps = Field(default_factory=Gps)
    trolley: Trolley = Field(default_factory=Trolley)
    reference: Reference = Field(default_factory=Reference)
    truth: Truth = Field(default_factory=Truth)
    campaign: Campaign | None = None

    @field_validator("started_utc")
    @classmethod
    def _utc(cls, value: datetime.datetime | None) -> datetime.datetime | None:
        return _check_utc(value)

    @model_validator(mode="after")
    def _consistent(self) -> "SimulationConfig":
        ratio = self.simulation.rate_hz / self.accelerometers.sample_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 2:
            raise ValueError(
                f"simulation.rate_hz ({self.simulation.rate_hz}) must be an integer multiple (>= 2) of "
                f"accelerometers.sample_rate_hz ({self.accelerometers.sample_rate_hz})"
            )
        reference = self.reference.milepost_m if self.reference.milepost_m is not None else self.line.anchor.milepost_m
        if not self.line.start_milepost_m <= reference <= self.line.end_milepost_m:
            raise ValueError(f"reference milepost {reference} lies outside the alignment")
        line = f"the alignment ({self.line.start_milepost_m:g}..{self.line.end_milepost_m:g} m)"
        if (
            not self.line.start_milepost_m
            <= self.speed.start_milepost_m
            < self.speed.end_milepost_m
            <= self.line.end_milepost_m
        ):
            raise ValueError(
                f"speed.start_milepost_m..end_milepost_m "
                f"({self.speed.start_milepost_m:g}..{self.speed.end_milepost_m:g} m) "
                f"must lie inside {line}"
            )
        if self.truth.profile_step_m is not None:
            ratio = self.truth.profile_step_m / self.irregularity.grid_step_m
            if abs(ratio - round(ratio)) > 1e-9:
                raise ValueError("truth.profile_step_m must be an integer multiple of irregularity.grid_step_m")
        return self

    @property
    def reference_milepost_m(self) -> float:
        return self.reference.milepost_m if self.reference.milepost_m is not None else self.line.anchor.milepost_m

    @property
    def direction(self) -> int:
        """+1 when the train runs towards growing mileposts, -1 otherwise."""
        return 1 if self.reference.travel == "increasing" else -1

    @property
    def streams_seed(self) -> int:
        """Seed of what differs between runs of one line (GPS, accelerometer noise, trolley survey)."""
        return self.seed if self.run_seed is None else self.run_seed


def _check_utc(value: datetime.datetime | None) -> datetime.datetime | None:
    if value is None:
        return None
    if value.tzinfo is None:
        return value.replace(tzinfo=datetime.timezone.utc)  # YAML reads a timestamp without zone as UTC
    if value.utcoffset() != datetime.timedelta(0):
        raise ValueError("must be in UTC (end it with Z)")
    return value


# -- loading and errors ------------------------------------------------------


def load_config(
    path: str | Path, *, seed: int | None = None, overrides: dict[str, Any] | None = None
) -> SimulationConfig:
    """Read and validate a simulator config file.

    Parameters
    ----------
    path
        YAML file.
    seed
        Overrides the file's ``seed`` when given.
    overrides
        Dotted keys and their values, applied to the file's content before
        validation: ``{"speed.acceleration_m_per_s2": 1.2,
        "defects.0.depth_mm": 20, "vehicle": {"model": "quarter_bogie"}}``
        (an integer segment indexes a list; missing mappings are created).
        A misspelt key is reported like one in the file.

    Raises
    ------
    ConfigError
        Listing every problem with its dotted key path, unknown keys with
        the nearest known name.
    """
    path = Path(path)

    try:
        text = read_utf8(path, error=lambda message, line: ConfigError(f"{path}: {message}"))
    except OSError as error:
        raise ConfigError(f"{path}: cannot read the simulator config ({error.strerror or error})") from None
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise ConfigError(f"{path}: not valid YAML{where}: {getattr(error, 'problem', None) or error}") from None
    if not isinstance(document, dict):
        raise ConfigError(f"{path}: a simulator config is a mapping of keys (name, seed, line, speed, ...)")
    if overrides:
        try:
            document = apply_overrides(document, overrides)
        except (KeyError, IndexError, TypeError, ValueError) as error:
            raise ConfigError(f"{path}: cannot apply the overrides: {error}") from None
    if seed is not None:
        document = dict(document, seed=seed)
    return parse_config(document, source=str(path))


def apply_overrides(document: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """A deep copy of ``document`` with each dotted key of ``overrides`` set (see :func:`load_config`)."""
    result = copy.deepcopy(document)
    for key, value in overrides.items():
        result = set_path(result, str(key).split("."), value, key=str(key))
    return result


def parse_config(document: dict[str, Any], *, source: str = "config") -> SimulationConfig:
    """Validate a config given as a mapping (see :func:`load_config`)."""
    try:
        return SimulationConfig.model_validate(document)
    except ValidationError as error:
        lines = validation_problems(error, document)
        plural = "s" if len(lines) > 1 else ""
        raise ConfigError(
            f"{source}: {len(lines)} problem{plural} in the simulator config:\n  " + "\n  ".join(lines)
        ) from None


def config_to_yaml(config: SimulationConfig) -> str:
    """The resolved config (every default filled in) as YAML text, in a fixed order."""
    return yaml.safe_dump(config.model_dump(mode="json"), sort_keys=False, allow_unicode=True, width=100)


def validation_problems(
    error: ValidationError, document: Any, *, root: type[BaseModel] | None = None, prefix: str = ""
) -> list[str]:
    """One line per problem of a pydantic error on a simulator document: ``dotted.key: what is wrong``.

    Parameters
    ----------
    error
        The error of ``root.model_validate(document)``.
    document
        The document validated (to follow unions by their tag, and to name list items).
    root
        The model validated; default :class:`SimulationConfig`.
    prefix
        Dotted key under which ``document`` sits in its file (``"day"`` for a day block).

    Returns
    -------
    list of str
        An unknown key with the nearest known one (or the known keys there).
    """
    root = root or SimulationConfig
    lines = []
    for item in error.errors(include_url=False):
        location = tuple(item["loc"])
        where = _dotted(location, document, prefix)
        if item["type"] == "extra_forbidden":
            known = _known_keys(location[:-1], document, root)
            hint = did_you_mean(location[-1], known, cutoff=0.5) or (
                f"; known keys here: {', '.join(known)}" if known else ""
            )
            lines.append(f"{where}: unknown key{hint}")
        else:
            lines.append(f"{where or '(top level)'}: {item['msg']}")
    return lines


def _dotted(location: tuple[Any, ...], document: Any, prefix: str = "") -> str:
    """``a.b[2].c`` from a pydantic location, without the tags pydantic adds for discriminated unions."""
    parts: list[str] = [prefix] if prefix else []
    node = document
    for part in location:
        if isinstance(part, int):
            parts.append(f"[{part}]")
            node = node[part] if isinstance(node, list) and 0 <= part < len(node) else None
            continue
        if isinstance(node, dict) and part not in node and part in {node.get(tag) for tag in _UNION_TAGS}:
            continue  # the tag of the union member pydantic tried (e.g. 'cosine_dip')
        parts.append(("." if parts else "") + str(part))
        node = node.get(part) if isinstance(node, dict) else None
    return "".join(parts)


_UNION_TAGS = ("type", "kind", "model")


def _known_keys(location: tuple[Any, ...], document: Any, root: type[BaseModel]) -> list[str]:
    """Field names of the model at ``location`` (following unions by their tag in the document)."""
    model: Any = root
    node = document
    for part in location:
        if model is None:
            return []
        if isinstance(part, int):
            model = _item_type(model)
            node = node[part] if isinstance(node, list) and part < len(node) else None
            model = _resolve_union(model, node)
            continue
        if isinstance(model, type) and issubclass(model, BaseModel):
            if part in model.model_fields:
                model = model.model_fields[part].annotation
                node = node.get(part) if isinstance(node, dict) else None
                model = _resolve_union(model, node)
                continue
            # a discriminated union's tag in the location: already resolved from the document
            continue
        if _origin(model) is dict:
            model = _resolve_union(typing.get_args(model)[1], node.get(part) if isinstance(node, dict) else None)
            node = node.get(part) if isinstance(node, dict) else None
            continue
        return []
    model = _resolve_union(model, node)
    if isinstance(model, type) and issubclass(model, BaseModel):
        return list(model.model_fields)
    return []


def _origin(annotation: Any) -> Any:
    return typing.get_origin(annotation)


def _strip(annotation: Any) -> Any:
    while _origin(annotation) is Annotated:
        annotation = typing.get_args(annotation)[0]
    return annotation


def _item_type(annotation: Any) -> Any:
    annotation = _strip(annotation)
    if _origin(annotation) is list:
        return typing.get_args(annotation)[0]
    return None


def _resolve_union(annotation: Any, node: Any) -> Any:
    annotation = _strip(annotation)
    origin = _origin(annotation)
    if origin is Union or origin is types.UnionType:
        members = [_strip(a) for a in typing.get_args(annotation) if a is not type(None)]
        models = [m for m in members if isinstance(m, type) and issubclass(m, BaseModel)]
        if len(models) == 1:
            return models[0]
        for member in models:
            for tag in _UNION_TAGS:
                field = member.model_fields.get(tag)
                if field is not None and isinstance(node, dict) and node.get(tag) in typing.get_args(field.annotation):
                    return member
        return models[0] if models else None
    return annotation
