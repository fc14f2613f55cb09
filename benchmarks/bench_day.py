"""A day of service: time, peak memory and km/s for 1 h, 5 h and 20 h recordings; a fleet on 1 and 2 workers.

Run from the repository root::

    .venv/bin/python benchmarks/bench_day.py [--sizes 1,5,20] [--no-fleet]

The recordings are simulated from benchmarks/day-service.yaml (a 7 km line,
8 stations, round trips; ``day.round_trips`` 2, 10, 41 with an hour in the
depot for the longest) once into ``out/bench-day/`` and reused. Every
measurement runs in a child process on one core (BLAS threads 1) that reports
its own peak resident memory (``getrusage(RUSAGE_SELF).ru_maxrss``):

- generating the day (``trackcal simulate``: the memory bound holds there too);
- ``process_day`` from accel.csv: wall time, peak RSS, reading and processing
  time, km of track processed, km/s after reading (km / processing time);
- the baseline in the same run: ``pyarrow.csv.read_csv`` of the same accel.csv
  (multi-threaded, its default, and on one thread), and the ratio of its time
  to ours for reading (>= 0.5 is the target: at least half its speed);
- ``process_day`` from accel.parquet (converted once by ``trackcal convert``).

Growth: each figure of the longest recording over the shortest's, beside the
ratio of their lengths (linear growth: equal ratios; memory: flat).

Fleet: six 5 h days (seeds 1-6) processed by ``process_fleet`` with 1 and
with 2 worker processes; the speed-up (target about 2 on 2 cores).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
CONFIG = ROOT / "benchmarks" / "day-service.yaml"
CACHE = ROOT / "out" / "bench-day"
SIZES = {1: {"round_trips": 2}, 5: {"round_trips": 10}, 20: {"round_trips": 41, "depot": {"after_pass": 40, "duration_s": 3600.0}, "terminus_dwell_s": 80.0}}
FLEET_HOURS = 5  # six 5 h days: each run long enough that starting the worker pool does not dominate
ONE_THREAD = {name: "1" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")}


# -- children -------------------------------------------------------------------


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def child_generate(hours: int, out: str, seed: int | None) -> dict:
    import yaml

    from trackcal.simulate.day import DaySection, load_day_config, simulate_day

    config = load_day_config(CONFIG, seed=seed)
    day = DaySection.model_validate({**config.day.model_dump(), **SIZES[hours]})
    config = type(config)(base=config.base, day=day)
    started = time.perf_counter()
    _, _, passes = simulate_day(config, out, overwrite=True)
    (Path(out) / "truth" / "bench.yaml").write_text(yaml.safe_dump({"hours": hours, "seed": seed}), encoding="utf-8")
    return {"wall_s": time.perf_counter() - started, "peak_mb": _peak_mb(), "passes": len(passes), "hours": passes[-1].t_end_s / 3600.0}


def child_process(run: str, out: str) -> dict:
    from trackcal.workflows.day import DayOptions, process_day
    from trackcal.workflows.process import resolve_parameters

    started = time.perf_counter()
    day = process_day(run, resolve_parameters(None, None), DayOptions(), out)
    wall = time.perf_counter() - started
    summary = day.summary()
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return {"wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime, "peak_mb": _peak_mb(), "read_s": day.timings_s["read_s"],
            "read_cpu_s": day.timings_s["read_cpu_s"], "process_s": day.timings_s["process_s"], "process_cpu_s": day.timings_s["process_cpu_s"],
            "km": summary["km_processed"], "samples": day.samples, "passes": summary["passes"], "complete": summary["complete"]}


def child_pyarrow(path: str, threads: bool) -> dict:
    import pyarrow.csv as pacsv

    started, cpu = time.perf_counter(), time.process_time()
    table = pacsv.read_csv(path, read_options=pacsv.ReadOptions(use_threads=threads))
    return {"wall_s": time.perf_counter() - started, "cpu_s": time.process_time() - cpu, "peak_mb": _peak_mb(), "rows": table.num_rows}


def child_fleet(runs: list[str], out: str, jobs: int) -> dict:
    from trackcal.sweep.fleet import process_fleet

    started = time.perf_counter()
    result = process_fleet(runs, out, jobs=jobs, progress=False)
    return {"wall_s": time.perf_counter() - started, "failed": len(result.failed), "km": sum(float(r.get("km") or 0) for r in result.rows)}


def _child(*arguments: str, one_thread: bool = True) -> dict:
    env = dict(os.environ, **(ONE_THREAD if one_thread else {}))
    completed = subprocess.run([sys.executable, __file__, "--child", *arguments], capture_output=True, text=True, env=env, cwd=ROOT)
    if completed.returncode != 0:
        raise RuntimeError(f"child {arguments} failed:\n{completed.stderr[-3000:]}")
    return json.loads(completed.stdout.strip().splitlines()[-1])


# -- driver ---------------------------------------------------------------------


def _recording(hours: int, seed: int | None = None) -> tuple[Path, dict | None]:
    folder = CACHE / (f"{hours}h" if seed is None else f"fleet-{hours}h-seed{seed}")
    if (folder / "truth" / "bench.yaml").is_file():
        return folder, None
    return folder, _child("generate", str(hours), str(folder), "none" if seed is None else str(seed))


def _parquet(folder: Path) -> Path:
    target = folder / "run-parquet"
    if not target.is_dir():
        from trackcal.io.convert import convert_run

        convert_run(folder / "run", target, to="parquet")
    return target


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1,5,20", help="recording lengths in hours (of 1, 5, 20)")
    parser.add_argument("--no-fleet", action="store_true")
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} (wall times grow with it; CPU times much less)", flush=True)
    rows = []
    for hours in sizes:
        folder, generated = _recording(hours)
        if generated:
            print(f"generated {hours} h: {generated['passes']} passes, {generated['hours']:.2f} h, {generated['wall_s']:.1f} s, "
                  f"peak RSS {generated['peak_mb']:.0f} MB", flush=True)
        accel = folder / "run" / "accel.csv"
        ours = _child("process", str(folder / "run"), str(CACHE / "out" / f"{hours}h-csv"))
        arrow_mt = _child("pyarrow", str(accel), "1", one_thread=False)
        arrow_1 = _child("pyarrow", str(accel), "0")
        parquet = _child("process", str(_parquet(folder)), str(CACHE / "out" / f"{hours}h-parquet"))
        row = {"hours": hours, "size_mb": accel.stat().st_size / 1e6, "csv": ours, "parquet": parquet, "arrow_mt": arrow_mt, "arrow_1": arrow_1}
        rows.append(row)
        print(
            f"{hours:>3} h  {row['size_mb']:7.1f} MB  {ours['passes']:3d} passes ({ours['complete']} complete), {ours['km']:7.1f} km\n"
            f"      CSV: wall {ours['wall_s']:6.1f} s (CPU {ours['cpu_s']:6.1f} s), peak RSS {ours['peak_mb']:5.0f} MB; "
            f"read {ours['read_s']:5.1f} s (CPU {ours['read_cpu_s']:5.1f}), process {ours['process_s']:5.1f} s (CPU {ours['process_cpu_s']:5.1f}): "
            f"{ours['km'] / ours['process_s']:5.1f} km/s after reading ({ours['km'] / ours['process_cpu_s']:5.1f} km per CPU s), "
            f"{ours['km'] / ours['wall_s']:5.1f} km/s overall\n"
            f"      pyarrow.csv.read_csv of the same file: {arrow_mt['wall_s']:5.2f} s (CPU {arrow_mt['cpu_s']:5.2f}; one thread "
            f"{arrow_1['wall_s']:5.2f} s), peak {arrow_mt['peak_mb']:.0f} MB; our reading speed / its: {arrow_mt['wall_s'] / ours['read_s']:4.2f} "
            f"(one thread {arrow_1['wall_s'] / ours['read_s']:4.2f}; CPU {arrow_1['cpu_s'] / max(ours['read_cpu_s'], 1e-9):4.2f})\n"
            f"      Parquet: wall {parquet['wall_s']:6.1f} s (CPU {parquet['cpu_s']:6.1f} s), peak RSS {parquet['peak_mb']:5.0f} MB, "
            f"read {parquet['read_s']:5.1f} s, process {parquet['process_s']:5.1f} s",
            flush=True,
        )
    if len(rows) > 1:
        first, last = rows[0], rows[-1]
        print(f"growth {last['hours']} h / {first['hours']} h (length ratio {last['csv']['samples'] / first['csv']['samples']:.1f}): "
              f"wall {last['csv']['wall_s'] / first['csv']['wall_s']:.1f}x, CPU {last['csv']['cpu_s'] / first['csv']['cpu_s']:.1f}x, "
              f"processing CPU {last['csv']['process_cpu_s'] / first['csv']['process_cpu_s']:.1f}x, read {last['csv']['read_s'] / first['csv']['read_s']:.1f}x, "
              f"process {last['csv']['process_s'] / first['csv']['process_s']:.1f}x, km {last['csv']['km'] / first['csv']['km']:.1f}x, "
              f"peak RSS {last['csv']['peak_mb'] / first['csv']['peak_mb']:.2f}x (Parquet {last['parquet']['peak_mb'] / first['parquet']['peak_mb']:.2f}x)")
    if not args.no_fleet:
        runs = []
        for seed in range(1, 7):
            folder, _ = _recording(FLEET_HOURS, seed)
            runs.append(str(folder / "run"))
        import shutil

        timings = {}
        for jobs in (1, 2):
            out = CACHE / "out" / f"fleet-{jobs}"
            shutil.rmtree(out, ignore_errors=True)
            timings[jobs] = _child("fleet", str(out), str(jobs), *runs)
        print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; fleet of 6 days of {FLEET_HOURS} h: 1 worker {timings[1]['wall_s']:.1f} s, 2 workers {timings[2]['wall_s']:.1f} s: "
              f"speed-up {timings[1]['wall_s'] / timings[2]['wall_s']:.2f}x (target about 2); failed {timings[1]['failed']}/{timings[2]['failed']}")
    return 0


if __name__ == "__main__":
    if len(sys.argv) > 2 and sys.argv[1] == "--child":
        kind, rest = sys.argv[2], sys.argv[3:]
        if kind == "generate":
            result = child_generate(int(rest[0]), rest[1], None if rest[2] == "none" else int(rest[2]))
        elif kind == "process":
            result = child_process(rest[0], rest[1])
        elif kind == "pyarrow":
            result = child_pyarrow(rest[0], rest[1] == "1")
        else:
            result = child_fleet(rest[2:], rest[0], int(rest[1]))
        print(json.dumps(result))
        sys.exit(0)
    sys.exit(main())
