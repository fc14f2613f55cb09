"""One finished `trackcal demo` and the same demo killed with SIGKILL part-way, run side by side.

The demo takes 20-35 s, the longest command of the suite, so it runs once a
session (the fixture ``demo_runs`` of tests/integration/conftest.py): one run
to its end, whose outputs tests/integration/test_demo.py checks, and beside
it (at the same time, in folders of their own) the runs that
tests/integration/test_writer_faults.py kills and then compares with the
finished one. Each output folder first holds the output of an "earlier demo"
(:func:`seed_earlier_demo`) plus a file of the user's, so that "old" and
"new" differ in every file the demo writes.

A kill is keyed to the demo's progress lines (``[3/6] ... (4.1 s)``): the
process is killed a random time after a given line appears, at most a given
fraction of the time the line reports; what the demo has written by then is
known from the line, whatever the speed of the machine.
"""

from __future__ import annotations

import os
import random
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from tests.helpers.outputs import snapshot

ROOT = Path(__file__).resolve().parents[2]
UNITY = ROOT / "tests" / "data" / "params" / "unity_filter.yaml"

#: The demo as the suite runs it: a shortened validation window and a small search budget.
DEMO_ARGV = ["demo", "--window", "38100:38900", "--trials", "20", "--no-progress"]

#: A fixed report time (SOURCE_DATE_EPOCH) and unbuffered output, so that progress lines arrive as printed.
ENVIRONMENT = dict(os.environ, SOURCE_DATE_EPOCH="1781000000", PYTHONUNBUFFERED="1")

#: Where the demo is killed: after which progress line, and at most which fraction of the time that line reports
#: after it. "[3/6]": the sensor model's parameter file is done, the rest not; "[5/6]": the
#: parameters, process/ and the line map are done and the report is being written (or swapped in).
DEMO_KILLS = (("[3/6]", 0.5), ("[5/6]", 0.5))

#: A file of the user's in the output folder: the demo keeps it.
USER_FILE = "notes.txt"
#: Files of the earlier demo in the folders the demo replaces whole: they must go.
STALE_FILES = ("process/profile-of-an-older-version.csv", "validation/figures/a-figure-no-longer-made.png")


def seed_earlier_demo(folder: Path) -> None:
    """An earlier demo's output (small, distinct from a new one in every file) and a file of the user's."""
    folder.mkdir(parents=True)
    (folder / USER_FILE).write_text("what I noted about the earlier demo\n", encoding="utf-8")
    for name in ("parameters-sensor.yaml", "parameters-paper.yaml"):
        shutil.copyfile(UNITY, folder / name)
    (folder / "line-map.sqlite").write_bytes(b"the map of an earlier demo\n")
    for name, text in (
        ("process/profile.csv", "milepost_m,z_left_mm,z_right_mm\n0.0,0.0,0.0\n"),
        ("process/processing-log.txt", "an earlier demo\n"),
        ("validation/metrics.json", "{}\n"),
        ("validation/report.html", "<html>an earlier demo</html>\n"),
        ("validation/figures/profiles.png", "not a png\n"),
    ) + tuple((name, "stale\n") for name in STALE_FILES):
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(text, encoding="utf-8")


@dataclass
class KilledDemo:
    """A demo killed ``delay_s`` after its progress line ``trigger``; ``killed`` False where it ended first."""

    trigger: str
    delay_s: float = float("nan")
    killed: bool = False
    returncode: int | None = None
    state: dict[str, bytes] | None = None


@dataclass
class DemoRuns:
    """The finished demo (its folder, stdout, stderr, exit status and wall time),
    its state before and after, and the killed ones."""

    out: Path
    stdout: str
    stderr: str
    returncode: int
    duration_s: float
    old: dict[str, bytes] | None
    new: dict[str, bytes] | None
    killed: list[KilledDemo] = field(default_factory=list)


def _start(out: Path, **streams) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "trackcal.cli", *DEMO_ARGV, "--out", str(out)],
        cwd=ROOT,
        env=ENVIRONMENT,
        text=True,
        **streams,
    )


def _kill_after(process: subprocess.Popen, record: KilledDemo, fraction: float, rng: random.Random) -> None:
    for line in process.stdout:
        if line.startswith(record.trigger):
            reported = re.search(r"\(([0-9.]+) s\)\s*$", line)
            record.delay_s = rng.uniform(0.0, fraction * max(float(reported.group(1)) if reported else 1.0, 1.0))
            time.sleep(record.delay_s)
            process.send_signal(signal.SIGKILL)  # no signal where the demo has ended meanwhile
            break
    process.communicate()
    record.returncode = process.returncode
    record.killed = process.returncode == -signal.SIGKILL


def run_demos(folder: Path, kills=DEMO_KILLS, *, seed: str = "kill/demo") -> DemoRuns:
    """The finished demo and the killed ones, all started at once, each in its own copy of the earlier output."""
    template = folder / "earlier"
    seed_earlier_demo(template)
    old = snapshot(template)
    out = folder / "finished" / "demo"
    out.parent.mkdir()
    shutil.copytree(template, out)
    records, threads = [], []
    for number, (trigger, fraction) in enumerate(kills):
        target = folder / f"killed-{number}" / "demo"
        target.parent.mkdir()
        shutil.copytree(template, target)
        record = KilledDemo(trigger)
        process = _start(target, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        thread = threading.Thread(
            target=_kill_after, args=(process, record, fraction, random.Random(f"{seed}/{number}"))
        )
        thread.start()
        records.append((record, target))
        threads.append(thread)
    started = time.perf_counter()
    finished = _start(out, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    stdout, stderr = finished.communicate(timeout=900)
    duration = time.perf_counter() - started
    for thread in threads:
        thread.join(timeout=900)
    for record, target in records:
        record.state = snapshot(target)
    return DemoRuns(
        out, stdout, stderr, finished.returncode, duration, old, snapshot(out), [record for record, _ in records]
    )
