"""Several runs of one line from one config: other days, speeds, directions and GPS errors.

A config with a ``campaign`` section (:mod:`trackcal.simulate.config`)
describes runs of the same line, vehicle and sensors: the track, the
vehicle and the channel gains come from ``seed`` and are the same in every
run; each run has its own ``run_seed`` (GPS noise and bias, accelerometer
noise, trolley noise), direction of travel, speed and start time. The
system's timing (``gps.latency_s``, ``accelerometers.delay_s``, the
anti-alias filter) is the same in every run, as it would be on one tram.

Python API (what benchmarks and tests call)::

    from trackcal.simulate import load_config, simulate_campaign
    runs = simulate_campaign(load_config("campaign.yaml"), "out/campaign")
    for run in runs:
        run.name, run.run_dir, run.truth_dir     # DIR/<name>/run, DIR/<name>/truth
        run.truth.delay_s                        # the system delay processing must apply [s]
        run.truth.travel, run.truth.mean_speed_km_per_h, run.truth.run_seed
        run.truth.sample_time_s, run.truth.milepost_m   # true milepost of every accel sample
        run.truth.signal_milepost_m              # ... of the signal each sample holds
        run.truth.gps_time_s, run.truth.gps_bias_along_m  # the along-track GPS bias per fix [m]

:func:`campaign_configs` expands the section into one resolved
:class:`~trackcal.simulate.config.SimulationConfig` per run (no campaign
section; each simulates alone to the same bytes); :func:`simulate_campaign`
simulates and writes them, plus ``DIR/campaign.yaml`` listing the runs and
their truths. ``trackcal simulate CONFIG --out DIR`` does the same for a
campaign config.
"""

from __future__ import annotations

import datetime
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from tqdm import tqdm

import trackcal
from trackcal.errors import ConfigError
from trackcal.io.atomic import atomic_write_text
from trackcal.simulate.config import CampaignRun, SimulationConfig, SpeedTarget, parse_config
from trackcal.simulate.runner import Simulation, simulate, system_delay, track_extent, write_simulation

__all__ = ["CampaignTruth", "CampaignRunOutput", "campaign_configs", "simulate_campaign", "run_truth", "CAMPAIGN_FILE"]

CAMPAIGN_FILE = "campaign.yaml"


@dataclass
class CampaignTruth:
    """What is true about one simulated run (the same as its truth folder states).

    Attributes
    ----------
    delay_s
        System delay that processing must apply [s] (GPS latency minus the
        acquisition's delays, :func:`trackcal.simulate.runner.system_delay`).
    timing
        Its parts [s].
    travel
        ``increasing`` or ``decreasing``.
    run_seed
        Seed of the run's own random draws.
    mean_speed_km_per_h
        Mean speed while moving [km/h].
    started_utc
        Start of the recording, or None.
    sample_time_s, milepost_m
        Every accelerometer sample's time [s] and the leading axle's true milepost then [m].
    signal_milepost_m
        Where the leading axle was when the signal of each sample met it [m].
    speed_m_per_s
        True speed at every sample [m/s].
    gps_time_s, gps_bias_along_m
        Per GPS fix: its time [s] and the bias along the direction of growing mileposts [m].
    """

    delay_s: float
    timing: dict[str, float]
    travel: str
    run_seed: int
    mean_speed_km_per_h: float
    started_utc: datetime.datetime | None
    sample_time_s: np.ndarray
    milepost_m: np.ndarray
    signal_milepost_m: np.ndarray
    speed_m_per_s: np.ndarray
    gps_time_s: np.ndarray
    gps_bias_along_m: np.ndarray


@dataclass
class CampaignRunOutput:
    """One run of a campaign as written: its name, folders, config and truth."""

    name: str
    run_dir: Path
    truth_dir: Path
    config: SimulationConfig
    truth: CampaignTruth


def campaign_configs(config: SimulationConfig) -> list[SimulationConfig]:
    """One resolved config per run of ``config.campaign`` (listed runs first, then generated ones).

    Raises
    ------
    ConfigError
        No campaign section, or two runs with the same name.
    """
    if config.campaign is None:
        raise ConfigError("the config has no campaign section: it describes one run (trackcal.simulate.simulate)")
    entries = list(config.campaign.runs) + _generated(config)
    configs = [_run_config(config, entry, index) for index, entry in enumerate(entries)]
    names = [c.name for c in configs]
    duplicates = sorted({name for name in names if names.count(name) > 1})
    if duplicates:
        raise ConfigError(f"campaign: run names must differ; repeated: {', '.join(duplicates)}")
    return configs


def simulate_campaign(
    config: SimulationConfig, out_dir: str | Path, *, overwrite: bool = False, progress: bool = False
) -> list[CampaignRunOutput]:
    """Simulate every run of ``config.campaign`` into ``out_dir/<name>/{run,truth}`` and list them in ``campaign.yaml``.

    Parameters
    ----------
    config
        A config with a ``campaign`` section.
    out_dir
        Output folder.
    overwrite
        Replace runs already there (as :func:`write_simulation`).
    progress
        Show a progress bar on stderr.

    Returns
    -------
    list of CampaignRunOutput
        In the order of the campaign.
    """
    out_dir = Path(out_dir)
    configs = campaign_configs(config)
    outputs = []
    iterator = configs
    if progress:
        iterator = tqdm(configs, desc="simulating runs", unit="run", file=sys.stderr, leave=False)
    for run_config in iterator:
        simulation = simulate(run_config)
        run_dir, truth_dir = write_simulation(simulation, out_dir / run_config.name, overwrite=overwrite)
        outputs.append(CampaignRunOutput(run_config.name, run_dir, truth_dir, run_config, run_truth(simulation)))
    atomic_write_text(out_dir / CAMPAIGN_FILE, _campaign_text(config, outputs))
    return outputs


def run_truth(simulation: Simulation) -> CampaignTruth:
    """The :class:`CampaignTruth` of a simulation in memory."""
    config = simulation.config
    timing = system_delay(config)
    lag = timing["acquisition_delay_s"] + timing["anti_alias_group_delay_s"]
    signal_milepost, _ = simulation.motion.state(simulation.motion.recording_start_s + simulation.sample_time_s - lag)
    speed = simulation.leading_speed_m_per_s
    moving = speed > 0.3
    gps = simulation.gps_truth
    return CampaignTruth(
        delay_s=timing["delay_s"],
        timing=timing,
        travel=config.reference.travel,
        run_seed=config.streams_seed,
        mean_speed_km_per_h=float(np.mean(speed[moving]) * 3.6) if np.any(moving) else 0.0,
        started_utc=config.started_utc,
        sample_time_s=simulation.sample_time_s,
        milepost_m=simulation.leading_milepost_m,
        signal_milepost_m=signal_milepost,
        speed_m_per_s=speed,
        gps_time_s=gps.time_s,
        gps_bias_along_m=gps.bias_along_m,
    )


def _generated(config: SimulationConfig) -> list[CampaignRun]:
    generator = config.campaign.generator
    if generator is None:
        return []
    rng = np.random.default_rng(np.random.SeedSequence(entropy=generator.seed))
    speeds = rng.uniform(generator.speed_kmh[0], generator.speed_kmh[1], size=generator.count)
    seeds = rng.integers(0, 2**31 - 1, size=generator.count)
    listed = len(config.campaign.runs)
    runs = []
    for index in range(generator.count):
        if generator.trolley == "all":
            surveyed = True
        else:
            surveyed = generator.trolley == "first" and index == 0 and listed == 0
        runs.append(
            CampaignRun(
                seed=int(seeds[index]),
                travel=generator.travel[index % len(generator.travel)],
                speed_kmh=float(np.round(speeds[index], 1)),
                started_utc=generator.first_started_utc + datetime.timedelta(hours=generator.interval_hours * index),
                trolley=surveyed,
            )
        )
    return runs


def _run_config(config: SimulationConfig, entry: CampaignRun, index: int) -> SimulationConfig:
    name = entry.name or f"{config.name}-{index + 1:02d}"
    speed = config.speed
    if entry.speed_kmh is not None:
        speed = speed.model_copy(
            update={"targets": [SpeedTarget(from_m=speed.start_milepost_m, speed_kmh=entry.speed_kmh)]}
        )
    document = config.model_dump(mode="json")
    if config.track.extent_m is None:
        # one track for every run: the extent both directions and every speed need
        document["track"] = dict(document["track"], extent_m=list(track_extent(config)))
    document.update(
        name=name,
        run_seed=entry.seed,
        started_utc=None if entry.started_utc is None else entry.started_utc.strftime("%Y-%m-%dT%H:%M:%SZ"),
        speed=speed.model_dump(mode="json"),
        campaign=None,
    )
    document["reference"] = dict(document["reference"], travel=entry.travel)
    document["trolley"] = dict(document["trolley"], enabled=entry.trolley)
    return parse_config(document, source=f"campaign run {name!r}")


def _campaign_text(config: SimulationConfig, outputs: list[CampaignRunOutput]) -> str:
    runs = []
    for output in outputs:
        truth = output.truth
        runs.append(
            {
                "name": output.name,
                "run": f"{output.name}/run",
                "truth": f"{output.name}/truth",
                "run_seed": truth.run_seed,
                "travel": truth.travel,
                "mean_speed_kmh": round(truth.mean_speed_km_per_h, 3),
                "started_utc": None if truth.started_utc is None else truth.started_utc.strftime("%Y-%m-%dT%H:%M:%SZ"),
                "trolley": bool(output.config.trolley.enabled),
                "gps_bias_along_rms_m": round(float(np.sqrt(np.mean(truth.gps_bias_along_m**2))), 4)
                if truth.gps_bias_along_m.size
                else None,
            }
        )
    document = {
        "generator": f"trackcal {trackcal.__version__} simulate (campaign)",
        "line": config.name,
        "seed": config.seed,
        "timing": {name: round(value, 8) for name, value in system_delay(config).items()},
        "runs": runs,
    }
    return "# a simulated campaign: runs of one line; each run's truth is in <name>/truth\n" + yaml.safe_dump(
        document, sort_keys=False, width=100
    )
