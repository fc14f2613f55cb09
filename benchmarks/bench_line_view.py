"""Benchmark of the interactive line view (prints; not a timed test).

Run: ``.venv/bin/python benchmarks/bench_line_view.py [--quick]``

For two maps built from a known track (tests/helpers/line_map.py: a German
low-disturbance track with dips, runs with position errors, degradation and
noise, 0.25 m grid) it prints, measured in this one run:

1. the size of the page as built (min-max decimated overview plus finer
   copies for zooming) and of the same page undecimated (every grid sample of
   every curve), and their ratio;
2. the time to build and write the page;
3. the first render in headless Chromium: from navigation start to Bokeh's
   document idle (everything drawn once), median of several loads, for both
   pages; beside it the CPU time of the page's main thread over the same
   load (Chromium's ThreadTime counter), which hardly grows when other
   processes compete for the cores, and the machine's load average.

Maps: the default line's shipped run processed for real (one run, on its
GPS positions), a map of the default line's size (37+642 to 40+038, 2396 m,
7 runs) and a 30 km line with 20 runs. Targets: 30 km / 20 runs, file <= 25 MB and first
render <= 5 s.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import os  # noqa: E402

from tests.helpers.browser import (  # noqa: E402
    browser_missing,
    console_errors,
    enable_cpu_metrics,
    open_page,
    page_cpu_metrics,
    start_chromium,
)
from tests.helpers.line_map import processed_default_line_snapshot, synthetic_snapshot  # noqa: E402
from trackcal.report.line_view import write_line_view  # noqa: E402

CASES = [
    ("default line processed, 1 run", processed_default_line_snapshot),
    ("default line size, 2.4 km, 7 runs", lambda: synthetic_snapshot(seed=11, length_m=2396.0, run_count=7)),
    ("30 km, 20 runs", lambda: synthetic_snapshot(seed=11, length_m=30000.0, run_count=20, dip_count=40)),
]
TARGET_SIZE_MB = 25.0
TARGET_RENDER_S = 5.0


def render_ms(driver, path: Path, repeats: int) -> tuple[float, float, list[str]]:
    """Median time to ready [ms], median main-thread CPU time [ms], console errors."""
    times, cpu, errors = [], [], []
    for _ in range(repeats):
        driver.get("about:blank")
        before = page_cpu_metrics(driver)["ThreadTime"]
        times.append(open_page(driver, path, timeout_s=120.0))
        cpu.append((page_cpu_metrics(driver)["ThreadTime"] - before) * 1e3)
        errors += console_errors(driver)
    return statistics.median(times), statistics.median(cpu), errors


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one load per page instead of three")
    args = parser.parse_args()
    repeats = 1 if args.quick else 3
    missing = browser_missing()
    if missing:
        print(f"note: no render times: {missing}")
    driver = None if missing else start_chromium(1400, 1000)
    if driver is not None:
        enable_cpu_metrics(driver)
    rows = []
    try:
        with tempfile.TemporaryDirectory() as folder:
            for label, make in CASES:
                snapshot = make()
                n = snapshot.milepost_m.size
                started = time.perf_counter()
                page = write_line_view(snapshot, Path(folder) / "line.html")
                build_s = time.perf_counter() - started
                started = time.perf_counter()
                # the baseline: every sample of every curve, no finer copies
                full = write_line_view(
                    snapshot, Path(folder) / "undecimated.html", overview_bins=n, detail_budget_bytes=0
                )
                full_build_s = time.perf_counter() - started
                row = dict(
                    label=label,
                    grid=n,
                    runs=len(snapshot.runs),
                    size=page.size_bytes / 1e6,
                    full_size=full.size_bytes / 1e6,
                    build=build_s,
                    full_build=full_build_s,
                )
                if driver is not None:
                    row["render"], row["cpu"], errors = render_ms(driver, page.path, repeats)
                    row["full_render"], row["full_cpu"], full_errors = render_ms(driver, full.path, repeats)
                    row["errors"] = len(errors) + len(full_errors)
                rows.append(row)
                print(
                    f"{label}: {n} grid points x {len(snapshot.runs)} runs x 2 rails; display bins "
                    f"{page.overview_bin_m:g} m; finer copies: fused {page.fused_detail_bin_m:g} m in views up to "
                    f"{page.fused_detail_span_m:.0f} m, runs {page.run_detail_bin_m:g} m in views up to "
                    f"{page.run_detail_span_m:.0f} m",
                    flush=True,
                )
    finally:
        if driver is not None:
            driver.quit()

    print()
    print(
        f"load average while measuring (1, 5, 15 min): "
        f"{', '.join(f'{v:.1f}' for v in os.getloadavg())} on {os.cpu_count()} cores"
    )
    print(
        "| map | page [MB] | undecimated [MB] | size ratio | build [s] | undecimated build "
        "[s] | first render [s] (main-thread CPU [s]) | undecimated render [s] (CPU [s]) | render ratio |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for row in rows:
        render = f"{row['render'] / 1e3:.2f} ({row['cpu'] / 1e3:.2f})" if "render" in row else "-"
        full_render = f"{row['full_render'] / 1e3:.2f} ({row['full_cpu'] / 1e3:.2f})" if "full_render" in row else "-"
        ratio = f"{row['full_render'] / row['render']:.1f}" if "render" in row else "-"
        print(
            f"| {row['label']} | {row['size']:.1f} | {row['full_size']:.1f} | {row['full_size'] / row['size']:.2f} | "
            f"{row['build']:.2f} | {row['full_build']:.2f} | {render} | {full_render} | {ratio} |"
        )
    long_line = rows[-1]
    print()
    print(
        f"target, 30 km / 20 runs: file <= {TARGET_SIZE_MB:g} MB: {long_line['size']:.1f} MB "
        f"({'met' if long_line['size'] <= TARGET_SIZE_MB else 'MISSED'})"
    )
    if "render" in long_line:
        print(
            f"target, 30 km / 20 runs: first render <= {TARGET_RENDER_S:g} s: {long_line['render'] / 1e3:.2f} s "
            f"({'met' if long_line['render'] / 1e3 <= TARGET_RENDER_S else 'MISSED'}; "
            f"main-thread CPU {long_line['cpu'] / 1e3:.2f} s); "
            f"console errors: {long_line['errors']}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
