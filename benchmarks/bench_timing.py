"""System timing: the delay recovered from 1, 2 and 4 passes, and what applying it does to positions.

Run from the repository root::

    .venv/bin/python benchmarks/bench_timing.py [--seed S] [--delay S]

Against the simulator's truth, on the default line (Alicante line 1,
37+642 to 40+038) with the GPS of issue 9 (1.2 m white noise, a 0.9 m
Gauss-Markov bias over 100 s per axis) and a system delay of 0.15 s (GPS
latency minus the anti-alias filter's group delay):

1. four calibration passes over the trolley stretch 37+800 to 37+956.5
   (35 and 65 km/h increasing, 50 and 75 km/h decreasing; only the first
   carries its own survey, the others borrow it); the chain is calibrated
   on the first (``trackcal calibrate`` with its defaults, fewer trials),
   the delay on the first 1, 2 and 4 passes;
2. four other runs (40 and 70 km/h, both directions, other GPS biases, no
   survey) processed with the 4-pass delay and without any delay: the
   milepost error of every moving sample against the true milepost of
   its signal, mean and rms, side by side (the baseline is the same run,
   same processing, delay 0).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from trackcal.io.run_reader import read_run  # noqa: E402
from trackcal.simulate import default_line_config, parse_config, simulate_campaign, system_delay  # noqa: E402
from trackcal.workflows.calibrate import calibrate_runs  # noqa: E402
from trackcal.calib.optimise import SearchOptions  # noqa: E402
from trackcal.workflows.calibration_options import CalibrationOptions  # noqa: E402
from trackcal.workflows.process import ProcessingOptions, process_run  # noqa: E402
from trackcal.workflows.timing import calibrate_timing  # noqa: E402

STRETCH_M = (37800.0, 37956.5)


def campaign_document(delay_s: float, seed: int) -> dict:
    document = yaml.safe_load(default_line_config().read_text())
    document["gps"] = dict(document["gps"], noise_m=1.2, bias_m=0.9, bias_time_constant_s=100.0)
    document["reference"] = {"milepost_m": 38900.0}  # passed by every run, in either direction
    config = parse_config(document)
    timing = system_delay(config)
    document["gps"]["latency_s"] = delay_s + timing["acquisition_delay_s"] + timing["anti_alias_group_delay_s"]
    runs = [
        {"name": "cal-35-up", "seed": seed + 1, "speed_kmh": 35, "trolley": True},
        {"name": "cal-50-down", "seed": seed + 2, "speed_kmh": 50, "travel": "decreasing"},
        {"name": "cal-65-up", "seed": seed + 3, "speed_kmh": 65},
        {"name": "cal-75-down", "seed": seed + 4, "speed_kmh": 75, "travel": "decreasing"},
    ]
    for number, (speed, travel) in enumerate(
        [(40, "increasing"), (40, "decreasing"), (70, "increasing"), (70, "decreasing")]
    ):
        runs.append(
            {"name": f"run-{speed}-{travel[:4]}", "seed": seed + 10 + number, "speed_kmh": speed, "travel": travel}
        )
    document["campaign"] = {"runs": runs}
    return document


def milepost_error(output, parameters, delay_s: float | None) -> tuple[float, float]:
    run = read_run(output.run_dir)
    result = process_run(run, parameters, ProcessingOptions(delay_s=delay_s))
    truth = output.truth
    moving = truth.speed_m_per_s > 3.0
    error = result.positions.milepost_m[moving] - truth.signal_milepost_m[moving]
    return float(np.mean(error)), float(np.sqrt(np.mean(error**2)))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=900)
    parser.add_argument("--delay", type=float, default=0.15, help="true system delay [s]")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        started = time.perf_counter()
        outputs = simulate_campaign(parse_config(campaign_document(args.delay, args.seed)), folder)
        print(
            f"simulated {len(outputs)} runs in {time.perf_counter() - started:.1f} s; "
            f"true system delay {outputs[0].truth.delay_s:.4f} s"
        )
        calibration, evaluation = outputs[:4], outputs[4:]
        runs = [read_run(o.run_dir) for o in calibration]
        started = time.perf_counter()
        options = CalibrationOptions(
            search=SearchOptions(trials=40), identifiability=False, holdout_fraction=0.0, progress=False
        )
        outcome = calibrate_runs(runs, STRETCH_M, options, echo=lambda line: None)
        print(
            f"chain calibrated on {calibration[0].name} and the delay "
            f"on 4 passes in {time.perf_counter() - started:.1f} s"
        )

        print("\ndelay recovered (true {:.4f} s)".format(args.delay))
        print(f"{'passes':<40} {'delay [s]':>10} {'SE [s]':>8} {'error [s]':>10}  method, verdict")
        chain = outcome.parameters
        for count in (1, 2, 4):
            timing = calibrate_timing(runs[:count], chain, STRETCH_M, options, say=lambda line: None).estimate
            label = f"{count}: " + ", ".join(o.name.removeprefix("cal-") for o in calibration[:count])
            error = "-" if timing.delay_standard_error_s is None else f"{timing.delay_standard_error_s:.4f}"
            print(
                f"{label:<40} {timing.delay_s:>10.4f} {error:>8} "
                f"{timing.delay_s - args.delay:>+10.4f}  {timing.method}, "
                f"{'separable' if timing.separable else 'not separable'}"
            )
            across = (
                "-"
                if timing.across_delay_s is None
                else f"{timing.across_delay_s:.4f} +- {timing.across_standard_error_s:.4f} s"
            )
            print(
                f"{'':<40} across passes {across}; "
                f"within passes SE {timing.within_standard_error_s:.3f} s, condition number "
                f"{timing.within_condition_number:.3g}; bias spread {timing.bias_prior_m:.2f} m; "
                f"with every bias 0: {timing.bias_zero_delay_s:.4f} s"
            )
        delay = chain.timing.delay_s

        print(
            f"\nmilepost error of other runs [m] against the true "
            f"milepost of each sample's signal: with the 4-pass delay "
            f"({delay:.4f} s), without (0 s), and with the true delay (what the run's GPS bias alone leaves)"
        )
        print(
            f"{'run':<18} {'mean with':>10} {'mean without':>13} "
            f"{'mean true':>10} {'rms with':>9} {'rms without':>12} {'rms true':>9}"
        )
        totals = np.zeros(3)
        for output in evaluation:
            with_delay = milepost_error(output, chain, None)
            without = milepost_error(output, chain, 0.0)
            true = milepost_error(output, chain, args.delay)
            totals += np.array([with_delay[1], without[1], true[1]]) ** 2
            print(
                f"{output.name:<18} {with_delay[0]:>+10.2f} "
                f"{without[0]:>+13.2f} {true[0]:>+10.2f} {with_delay[1]:>9.2f} "
                f"{without[1]:>12.2f} {true[1]:>9.2f}"
            )
        totals = np.sqrt(totals / len(evaluation))
        print(
            f"{'rms over the runs':<18} {'':>10} {'':>13} {'':>10} "
            f"{totals[0]:>9.2f} {totals[1]:>12.2f} {totals[2]:>9.2f}  "
            f"(ratio without / with: {totals[1] / totals[0]:.2f})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
