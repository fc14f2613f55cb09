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
with 2 worker processes; the speed-up (target about 2 on 2 cores). Beside
it, measured in the same run just before and after: the load average and
the speed-up that this machine gives two copies of a pure-Python CPU loop
(two processes at once against one after the other) -- the most any two
workers can get from it right now (a shared machine that schedules by
session, ``kernel.sched_autogroup_enabled = 1``, gives a second process of
the same session no more CPU than the first). Per fleet run it prints how
many runs were in progress on average (the runs' own wall times summed over
the fleet's wall time: 2 when both workers are busy throughout), a run's
mean wall time (it doubles when two workers share one core's worth), and
the CPU the runs spent reading and processing (from their day summaries)
over the fleet's wall time: the cores the fleet obtained. And, from the
kernel's schedstat of the fleet's processes, the time on a CPU, the time
runnable but waiting for a core (the machine is busy) and the rest of
workers x wall (asleep: a lock or a serial step would show there).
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
SIZES = {
    1: {"round_trips": 2},
    5: {"round_trips": 10},
    20: {"round_trips": 41, "depot": {"after_pass": 40, "duration_s": 3600.0}, "terminus_dwell_s": 80.0},
}
FLEET_HOURS = 5  # six 5 h days: each run long enough that starting the worker pool does not dominate
ONE_THREAD = {
    name: "1" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")
}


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
    return {
        "wall_s": time.perf_counter() - started,
        "peak_mb": _peak_mb(),
        "passes": len(passes),
        "hours": passes[-1].t_end_s / 3600.0,
    }


def child_process(run: str, out: str) -> dict:
    from trackcal.workflows.day import DayOptions, process_day
    from trackcal.workflows.process import resolve_parameters

    started = time.perf_counter()
    day = process_day(run, resolve_parameters(None, None), DayOptions(), out)
    wall = time.perf_counter() - started
    summary = day.summary()
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return {
        "wall_s": wall,
        "cpu_s": usage.ru_utime + usage.ru_stime,
        "peak_mb": _peak_mb(),
        "read_s": day.timings_s["read_s"],
        "read_cpu_s": day.timings_s["read_cpu_s"],
        "process_s": day.timings_s["process_s"],
        "process_cpu_s": day.timings_s["process_cpu_s"],
        "km": summary["km_processed"],
        "samples": day.samples,
        "passes": summary["passes"],
        "complete": summary["complete"],
    }


def child_pyarrow(path: str, threads: bool) -> dict:
    import pyarrow.csv as pacsv

    started, cpu = time.perf_counter(), time.process_time()
    table = pacsv.read_csv(path, read_options=pacsv.ReadOptions(use_threads=threads))
    return {
        "wall_s": time.perf_counter() - started,
        "cpu_s": time.process_time() - cpu,
        "peak_mb": _peak_mb(),
        "rows": table.num_rows,
    }


def _tree_schedstat(root: int) -> dict[int, tuple[int, int]]:
    """pid -> (ns on a CPU, ns runnable but waiting for one)
    of every process under ``root`` (all threads; Linux schedstat)."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                parent = int(Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(parent, []).append(int(entry))
    times, stack = {}, [root]
    while stack:
        pid = stack.pop()
        on_cpu = waiting = 0
        try:
            for task in os.listdir(f"/proc/{pid}/task"):
                fields = Path(f"/proc/{pid}/task/{task}/schedstat").read_text().split()
                on_cpu, waiting = on_cpu + int(fields[0]), waiting + int(fields[1])
        except (OSError, IndexError, ValueError):
            pass
        times[pid] = (on_cpu, waiting)
        stack.extend(children.get(pid, []))
    return times


def child_fleet(runs: list[str], out: str, jobs: int) -> dict:
    import threading

    from trackcal.sweep.fleet import process_fleet

    # Where the fleet's time goes, from the kernel: on a CPU, runnable but waiting for a core (the machine
    # is busy), or neither (asleep: waiting for a lock, a pipe or the disk). Sampled every 0.2 s, so that
    # workers that exit are counted up to their last sample.
    me = os.getpid()
    baseline = _tree_schedstat(me).get(me, (0, 0))
    seen: dict[int, tuple[int, int]] = {}
    stop = threading.Event()

    def sample() -> None:
        while True:
            for pid, value in _tree_schedstat(me).items():
                seen[pid] = max(seen.get(pid, (0, 0)), value)
            if stop.wait(0.2):
                return

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    started = time.perf_counter()
    result = process_fleet(runs, out, jobs=jobs, progress=False)
    wall = time.perf_counter() - started
    stop.set()
    sampler.join()
    seen[me] = tuple(a - b for a, b in zip(_tree_schedstat(me)[me], baseline))
    on_cpu = sum(v[0] for v in seen.values()) / 1e9
    waiting = sum(v[1] for v in seen.values()) / 1e9
    run_walls = [float(r.get("wall_time_s") or 0.0) for r in result.rows]
    # CPU each run spent reading and processing (its workers' process_time, from its day summary)
    cpu = 0.0
    for row in result.rows:
        timings = json.loads((Path(out) / row["run"] / "day-summary.json").read_text(encoding="utf-8"))["timings_s"]
        cpu += timings["read_cpu_s"] + timings["process_cpu_s"]
    return {
        "wall_s": wall,
        "failed": len(result.failed),
        "km": sum(float(r.get("km") or 0) for r in result.rows),
        "run_wall_mean_s": sum(run_walls) / max(len(run_walls), 1),
        "in_progress": sum(run_walls) / wall,
        "cpu_s": cpu,
        "cores_obtained": cpu / wall,
        "on_cpu_s": on_cpu,
        "waiting_s": waiting,
        "asleep_s": max(jobs * wall - on_cpu - waiting, 0.0),
    }


def child_spin(iterations: int) -> dict:
    """A pure-Python CPU loop (no I/O, no memory traffic, nothing shared): the ideal parallel task."""
    started, cpu = time.perf_counter(), time.process_time()
    total = 0
    for i in range(iterations):
        total += i & 7
    return {"wall_s": time.perf_counter() - started, "cpu_s": time.process_time() - cpu, "total": total}


SPIN_ITERATIONS = 40_000_000  # about 2 s of one core


def _parallel_capacity() -> dict:
    """Two spin children one after the other, then two at once: wall ratio = the parallel speed-up available now."""
    command = [sys.executable, __file__, "--child", "spin", str(SPIN_ITERATIONS)]
    env = dict(os.environ, **ONE_THREAD)
    started = time.perf_counter()
    for _ in range(2):
        subprocess.run(command, check=True, capture_output=True, env=env, cwd=ROOT)
    sequential = time.perf_counter() - started
    started = time.perf_counter()
    children = [subprocess.Popen(command, stdout=subprocess.DEVNULL, env=env, cwd=ROOT) for _ in range(2)]
    for child in children:
        if child.wait() != 0:
            raise RuntimeError("spin child failed")
    concurrent = time.perf_counter() - started
    return {
        "sequential_s": sequential,
        "concurrent_s": concurrent,
        "speed_up": sequential / concurrent,
        "load": os.getloadavg()[0],
    }


def _child(*arguments: str, one_thread: bool = True) -> dict:
    env = dict(os.environ, **(ONE_THREAD if one_thread else {}))
    completed = subprocess.run(
        [sys.executable, __file__, "--child", *arguments], capture_output=True, text=True, env=env, cwd=ROOT
    )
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
    print(
        f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} "
        f"(wall times grow with it; CPU times much less)",
        flush=True,
    )
    rows = []
    for hours in sizes:
        folder, generated = _recording(hours)
        if generated:
            print(
                f"generated {hours} h: {generated['passes']} passes, "
                f"{generated['hours']:.2f} h, {generated['wall_s']:.1f} s, "
                f"peak RSS {generated['peak_mb']:.0f} MB",
                flush=True,
            )
        accel = folder / "run" / "accel.csv"
        ours = _child("process", str(folder / "run"), str(CACHE / "out" / f"{hours}h-csv"))
        arrow_mt = _child("pyarrow", str(accel), "1", one_thread=False)
        arrow_1 = _child("pyarrow", str(accel), "0")
        parquet = _child("process", str(_parquet(folder)), str(CACHE / "out" / f"{hours}h-parquet"))
        row = {
            "hours": hours,
            "size_mb": accel.stat().st_size / 1e6,
            "csv": ours,
            "parquet": parquet,
            "arrow_mt": arrow_mt,
            "arrow_1": arrow_1,
        }
        rows.append(row)
        print(
            f"{hours:>3} h  {row['size_mb']:7.1f} MB  {ours['passes']:3d} passes "
            f"({ours['complete']} complete), {ours['km']:7.1f} km\n"
            f"      CSV: wall {ours['wall_s']:6.1f} s "
            f"(CPU {ours['cpu_s']:6.1f} s), peak RSS {ours['peak_mb']:5.0f} MB; "
            f"read {ours['read_s']:5.1f} s (CPU {ours['read_cpu_s']:5.1f}), "
            f"process {ours['process_s']:5.1f} s (CPU {ours['process_cpu_s']:5.1f}): "
            f"{ours['km'] / ours['process_s']:5.1f} km/s after reading "
            f"({ours['km'] / ours['process_cpu_s']:5.1f} km per CPU s), "
            f"{ours['km'] / ours['wall_s']:5.1f} km/s overall\n"
            f"      pyarrow.csv.read_csv of the same file: "
            f"{arrow_mt['wall_s']:5.2f} s (CPU {arrow_mt['cpu_s']:5.2f}; one thread "
            f"{arrow_1['wall_s']:5.2f} s), peak {arrow_mt['peak_mb']:.0f} MB; "
            f"our reading speed / its: {arrow_mt['wall_s'] / ours['read_s']:4.2f} "
            f"(one thread {arrow_1['wall_s'] / ours['read_s']:4.2f}; "
            f"CPU {arrow_1['cpu_s'] / max(ours['read_cpu_s'], 1e-9):4.2f})\n"
            f"      Parquet: wall {parquet['wall_s']:6.1f} s "
            f"(CPU {parquet['cpu_s']:6.1f} s), peak RSS {parquet['peak_mb']:5.0f} MB, "
            f"read {parquet['read_s']:5.1f} s, process {parquet['process_s']:5.1f} s",
            flush=True,
        )
    if len(rows) > 1:
        first, last = rows[0], rows[-1]
        print(
            f"growth {last['hours']} h / {first['hours']} h "
            f"(length ratio {last['csv']['samples'] / first['csv']['samples']:.1f}): "
            f"wall {last['csv']['wall_s'] / first['csv']['wall_s']:.1f}x, "
            f"CPU {last['csv']['cpu_s'] / first['csv']['cpu_s']:.1f}x, "
            f"processing CPU {last['csv']['process_cpu_s'] / first['csv']['process_cpu_s']:.1f}x, "
            f"read {last['csv']['read_s'] / first['csv']['read_s']:.1f}x, "
            f"process {last['csv']['process_s'] / first['csv']['process_s']:.1f}x, "
            f"km {last['csv']['km'] / first['csv']['km']:.1f}x, "
            f"peak RSS {last['csv']['peak_mb'] / first['csv']['peak_mb']:.2f}x "
            f"(Parquet {last['parquet']['peak_mb'] / first['parquet']['peak_mb']:.2f}x)"
        )
    if not args.no_fleet:
        runs = []
        for seed in range(1, 7):
            folder, _ = _recording(FLEET_HOURS, seed)
            runs.append(str(folder / "run"))
        import shutil

        timings = {}
        capacity_before = _parallel_capacity()
        for jobs in (1, 2):
            out = CACHE / "out" / f"fleet-{jobs}"
            shutil.rmtree(out, ignore_errors=True)
            load = os.getloadavg()[0]
            timings[jobs] = _child("fleet", str(out), str(jobs), *runs)
            timings[jobs]["load_before"], timings[jobs]["load_after"] = load, os.getloadavg()[0]
        capacity_after = _parallel_capacity()
        autogroup = Path("/proc/sys/kernel/sched_autogroup_enabled")
        print(
            f"fleet of 6 days of {FLEET_HOURS} h on {os.cpu_count()} cores (kernel.sched_autogroup_enabled = "
            f"{autogroup.read_text().strip() if autogroup.is_file() else 'n/a'}):"
        )
        for jobs in (1, 2):
            t = timings[jobs]
            print(
                f"  {jobs} worker{'s' if jobs > 1 else ' '}: "
                f"wall {t['wall_s']:5.1f} s, runs in progress on average {t['in_progress']:.2f}, "
                f"a run's mean wall {t['run_wall_mean_s']:.1f} s; reading and processing CPU {t['cpu_s']:.1f} s, "
                f"{t['cores_obtained']:.2f} cores obtained on average; failed {t['failed']}; "
                f"load average {t['load_before']:.1f} before, {t['load_after']:.1f} after\n"
                f"             its processes (kernel schedstat): {t['on_cpu_s']:.1f} s on a CPU, "
                f"{t['waiting_s']:.1f} s runnable but waiting for a core, "
                f"{t['asleep_s']:.1f} s of {jobs} x wall neither (asleep: a lock, a pipe, the disk)"
            )
        speed_up = timings[1]["wall_s"] / timings[2]["wall_s"]
        available = 0.5 * (capacity_before["speed_up"] + capacity_after["speed_up"])
        print(
            f"  speed-up {speed_up:.2f}x (target about 2); "
            f"two pure-Python CPU loops at once against one after the other, same run: "
            f"{capacity_before['speed_up']:.2f}x before "
            f"(load {capacity_before['load']:.1f}), {capacity_after['speed_up']:.2f}x after "
            f"(load {capacity_after['load']:.1f}): "
            f"the fleet reaches {speed_up / available:.2f} of the speed-up the machine gives now"
        )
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
        elif kind == "spin":
            result = child_spin(int(rest[0]))
        else:
            result = child_fleet(rest[2:], rest[0], int(rest[1]))
        print(json.dumps(result))
        sys.exit(0)
    sys.exit(main())
