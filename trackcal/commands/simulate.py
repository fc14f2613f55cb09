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
            "inserted defects, the true positions, the resolved config)."
        ),
    )
    parser.add_argument("config", type=Path, help="simulator config (YAML); see trackcal.simulate.config")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder (gets run/ and truth/)")
    parser.add_argument("--seed", type=int, default=None, help="override the config's seed")
    parser.add_argument("--overwrite", action="store_true", help="replace DIR/run and DIR/truth if they exist")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from trackcal.simulate import load_config, simulate, write_simulation

    started = time.perf_counter()
    from trackcal.errors import ConfigError

    config = load_config(args.config, seed=args.seed)
    try:
        simulation = simulate(config)
    except ConfigError as error:  # what the config's values make impossible: name the file
        raise ConfigError(f"{args.config}: {error}") from None
    except (OverflowError, MemoryError) as error:
        raise ConfigError(f"{args.config}: the config's values are too large to simulate ({type(error).__name__}: {error})") from None
    run_dir, truth_dir = write_simulation(simulation, args.out, overwrite=args.overwrite)
    summary = simulation.summary["recording"]
    print(
        f"simulated {config.name!r} (seed {config.seed}): {summary['start_milepost_m']:g}-{summary['end_milepost_m']:g} m, "
        f"{summary['duration_s']:.1f} s, {summary['samples']} samples, max {summary['max_speed_kmh']:.0f} km/h, "
        f"{len(simulation.track.defects)} defects ({simulation.summary['track']['defects_exceeding_nrv']} beyond NRV limits)"
    )
    print(f"run folder: {run_dir}")
    print(f"ground truth: {truth_dir}")
    print(f"took {time.perf_counter() - started:.1f} s")
    return 0
