"""Run every benchmark of benchmarks/ in turn (``make bench``); each prints its own figures.

Every ``bench_*.py`` here runs: bench_calibration (optimisers against the
baseline), bench_maintenance (defect tracks, growth and forecast on the simulator;
day passes with --map), bench_positioning (locate's speed and milepost accuracy),
bench_timing (the system delay from 1, 2 and 4 passes, positions with and
without it), bench_line_view (size, build time and first render in headless
Chromium of the interactive line view, against the undecimated page),
bench_day (a day of service of 1, 5 and 20 h: time, peak memory,
km per second, reading against pyarrow's CSV reader, a fleet on 1 and 2
workers; the 20 h day is simulated once into out/bench-day/ and reused), bench_stops (the chain and the
positions through station stops, on both simulators, against the paper's constant-speed form),
bench_any_stretch (the spread of a calibration over 11 stretches, four survey
extents and one or all passes on two lines, and calibrate's time against the
first release: about an hour on one core), bench_cli_startup (``trackcal --help`` with the commands' workflows
loaded lazily, against importing them all first) and whatever else is added under that name.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    status = 0
    for script in sorted(HERE.glob("bench_*.py")):
        print(f"==> {script.name}", flush=True)
        status |= subprocess.call([sys.executable, str(script)])
    return status


if __name__ == "__main__":
    sys.exit(main())
