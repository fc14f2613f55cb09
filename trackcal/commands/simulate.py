"""``trackcal simulate CONFIG.yaml --out DIR [--seed S] [--overwrite]``: a simulated run and its ground truth."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "simulate",
        help="simulate a recording (run folder plus ground truth) from a YAML config",
        description=(
            "Simulate axle-box accelerations, GPS fixes and a trolley survey over a track described in "
            "CONFIG.yaml. Writes DIR/run/ (a run folder, format run/1) and DIR/truth/ (the true profile, the "
            "inserted defects, the true positions, the resolved config). A config with a campaign section "
            "(several runs of the line) writes DIR/<run name>/run "
            "and DIR/<run name>/truth per run and DIR/campaign.yaml. "
            "A config with a 'day' block simulates a day of service (round trips, dwell, depot, GPS outages; see "
            "trackcal.simulate.day)."
        ),
    )
    parser.add_argument("config", type=Path, help="simulator config (YAML); see trackcal.simulate.config")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder (gets run/ and truth/)")
    parser.add_argument("--seed", type=int, default=None, help="override the config's seed")
    parser.add_argument("--overwrite", action="store_true", help="replace DIR/run and DIR/truth if they exist")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from trackcal.simulate import load_config, simulate, write_simulation
    from trackcal.simulate.day import is_day_config, load_day_config, simulate_day

    started = time.perf_counter()
    if is_day_config(args.config):  # a config with a 'day' block: a day of service (trackcal.simulate.day)
        day_config = load_day_config(args.config, seed=args.seed)
        run_dir, truth_dir, passes = simulate_day(day_config, args.out, overwrite=args.overwrite, progress=True)
        print(
            f"simulated a day of service {day_config.base.name!r} (seed {day_config.base.seed}): {len(passes)} passes, "
            f"{len(passes) - 1} reversals, {passes[-1].t_end_s / 3600:.2f} h"
        )
        print(f"run folder: {run_dir}")
        print(f"ground truth: {truth_dir}")
        print(f"took {time.perf_counter() - started:.1f} s")
        return 0
    from trackcal.errors import ConfigError

    config = load_config(args.config, seed=args.seed)
    if config.campaign is not None:
        return _run_campaign(config, args, started)
    try:
        simulation = simulate(config)
    except ConfigError as error:  # what the config's values make impossible: name the file
        raise ConfigError(f"{args.config}: {error}") from None
    except (OverflowError, MemoryError) as error:
        raise ConfigError(
            f"{args.config}: the config's values are too large to simulate ({type(error).__name__}: {error})"
        ) from None
    run_dir, truth_dir = write_simulation(simulation, args.out, overwrite=args.overwrite)
    summary = simulation.summary["recording"]
    print(
        f"simulated {config.name!r} (seed {config.seed}): "
        f"{summary['start_milepost_m']:g}-{summary['end_milepost_m']:g} m, "
        f"{summary['duration_s']:.1f} s, {summary['samples']} samples, max {summary['max_speed_kmh']:.0f} km/h, "
        f"{len(simulation.track.defects)} defects "
        f"({simulation.summary['track']['defects_exceeding_nrv']} beyond NRV limits)"
    )
    print(f"run folder: {run_dir}")
    print(f"ground truth: {truth_dir}")
    print(f"took {time.perf_counter() - started:.1f} s")
    return 0


def _run_campaign(config, args: argparse.Namespace, started: float) -> int:
    from trackcal.simulate import simulate_campaign

    outputs = simulate_campaign(config, args.out, overwrite=args.overwrite, progress=True)
    delay = outputs[0].truth.timing if outputs else {}
    print(
        f"simulated a campaign of {len(outputs)} runs of {config.name!r} (seed {config.seed}); "
        f"system delay {delay.get('delay_s', 0.0):.4f} s (GPS latency {delay.get('gps_latency_s', 0.0):g} s)"
    )
    for output in outputs:
        truth = output.truth
        print(
            f"  {output.name}: {truth.travel}, {truth.mean_speed_km_per_h:.1f} km/h mean, run seed {truth.run_seed}"
            + (", trolley" if output.config.trolley.enabled else "")
            + f" -> {output.run_dir}"
        )
    print(f"campaign list: {args.out / 'campaign.yaml'}")
    print(f"took {time.perf_counter() - started:.1f} s")
    return 0
