"""Run every benchmark of benchmarks/ in turn (``make bench``); each prints its own figures.

Every ``bench_*.py`` here runs: bench_calibration (optimisers against the
baseline), bench_positioning (locate's speed and milepost accuracy),
bench_timing (the system delay from 1, 2 and 4 passes, positions with and
without it) and whatever else is added under that name.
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
