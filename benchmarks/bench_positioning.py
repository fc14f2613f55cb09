"""Positioning: timings and milepost accuracy against the GPS bias level.

Run from the repository root::

    .venv/bin/python benchmarks/bench_positioning.py [--seeds N]

Prints the time of trackcal.model.positioning.locate on a 250 s run (1250 fixes,
25000 samples, with and without a survey) and the milepost error on the
simulated run of tests/helpers/positioning_sim.py for several levels of the
slowly varying GPS bias (first-order Gauss-Markov, 100 s, rms per axis):
(a) with a 300 m survey on a curve (error on the stretch), (b) from the
reference point alone (error over the whole run).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from trackcal.model import positioning as mp  # noqa: E402
from tests.helpers.positioning_sim import simulate_run  # noqa: E402

SURVEY_STRETCH_M = (950.0, 1250.0)


def timing(repeats: int = 5) -> dict[str, float]:
    rng = np.random.default_rng(0)
    fix_t = np.arange(0, 250, 0.2)
    x = 15.0 * fix_t + rng.normal(0, 1.5, fix_t.size)
    y = 0.0002 * (15.0 * fix_t) ** 2 + rng.normal(0, 1.5, fix_t.size)
    sample_t = np.arange(0, 250, 0.01)
    chainage = np.linspace(0, 15.0 * 250, 7500)
    survey = dict(survey_x_m=chainage, survey_y_m=0.0002 * chainage**2)
    common = dict(reference_x_m=1500.0, reference_y_m=0.0002 * 1500.0**2, reference_milepost_m=1000.0, noise_m=1.5)
    result = {}
    for name, extra in (("reference only", {}), ("survey of 7500 rows", survey)):
        mp.locate(fix_t, x, y, sample_t, **common, **extra)  # warm-up (imports, caches)
        start = time.perf_counter()
        for _ in range(repeats):
            mp.locate(fix_t, x, y, sample_t, **common, **extra)
        result[name] = (time.perf_counter() - start) / repeats
    start = time.perf_counter()
    for _ in range(repeats):
        mp.smooth_track(fix_t, x, y, noise_m=1.5)
    result["smooth_track alone"] = (time.perf_counter() - start) / repeats
    return result


def accuracy(bias_levels=(0.0, 0.5, 0.707, 1.0), seeds=range(900, 912)) -> list[tuple[float, float, float, float]]:
    rows = []
    for bias in bias_levels:
        with_survey, without, speed = [], [], []
        for seed in seeds:
            sim = simulate_run(seed, bias_m=bias)
            sx, sy, sm = sim.survey(*SURVEY_STRETCH_M)
            common = dict(
                reference_x_m=sim.reference_x_m,
                reference_y_m=sim.reference_y_m,
                reference_milepost_m=sim.reference_milepost_m,
                travel=sim.travel,
                noise_m=1.5,
            )
            a = mp.locate(
                sim.fix_time_s,
                sim.fix_x_m,
                sim.fix_y_m,
                sim.sample_time_s,
                survey_x_m=sx,
                survey_y_m=sy,
                survey_milepost_m=sm,
                **common,
            )
            b = mp.locate(sim.fix_time_s, sim.fix_x_m, sim.fix_y_m, sim.sample_time_s, **common)
            on = (sim.true_path_s_m >= SURVEY_STRETCH_M[0]) & (sim.true_path_s_m <= SURVEY_STRETCH_M[1])
            with_survey.append(np.mean((a.milepost_m - sim.true_milepost_m)[on] ** 2))
            without.append(np.mean((b.milepost_m - sim.true_milepost_m) ** 2))
            moving = sim.true_speed_m_per_s > 1
            speed.append(np.mean((b.speed_m_per_s - sim.true_speed_m_per_s)[moving] ** 2))
        rows.append(
            (
                bias,
                float(np.sqrt(np.mean(with_survey))),
                float(np.sqrt(np.mean(without))),
                float(np.sqrt(np.mean(speed))),
            )
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=12, help="simulated runs per bias level (default 12)")
    args = parser.parse_args(argv)
    for name, seconds in timing().items():
        print(f"locate, 250 s run, 1250 fixes, 25000 samples, {name}: {1000 * seconds:.0f} ms")
    print(f"\nmilepost error, {args.seeds} seeds per row (white noise 1.5 m per axis, 5 Hz, dropouts)")
    print(
        "bias rms per axis [m] | (a) 300 m curved survey, on the stretch "
        "[m] | (b) reference only, whole run [m] | speed rms [m/s]"
    )
    for bias, a, b, v in accuracy(seeds=range(900, 900 + args.seeds)):
        print(f"{bias:21.3f} | {a:44.2f} | {b:33.2f} | {v:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
