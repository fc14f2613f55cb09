"""Every writer under faults: kill -9 at random moments, a full disk, a read-only folder, two writers at once.

The writers: process, calibrate, validate, sweep, simulate, params
convert and demo. For each the output after the fault must be the old state
(what the folder held before, byte for byte, or nothing) or the new one
(byte for byte what an undisturbed run writes, parameter files, logs and
maps aside from their dates: tests/helpers/outputs.py), never a mix; where
the command fails it exits with status 2 and one line on stderr (no
traceback).

The demo (20-35 s) is killed at moments keyed to its progress lines, beside
the one finished demo of the session that test_demo.py checks
(tests/helpers/demo_runs.py).

The full disk and the read-only folder are real: a 256 KiB tmpfs mounted
for the test (and remounted read-only), which needs root; where mounting
is impossible those tests skip and say so, and the injected-ENOSPC tests
(no mount needed) still run.
"""

from __future__ import annotations

import errno
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from tests.helpers.demo_runs import DEMO_ARGV, DEMO_KILLS, seed_earlier_demo
from tests.helpers.outputs import snapshot, without_dates

ROOT = Path(__file__).resolve().parents[2]
HANDMADE = ROOT / "tests" / "data" / "runs" / "handmade"
UNITY = ROOT / "tests" / "data" / "params" / "unity_filter.yaml"
SMALL_CONFIG = ROOT / "tests" / "data" / "configs" / "small-line.yaml"
TABLE2 = ROOT / "data" / "parameters" / "real_vibroengineering_table2_filter.yaml"

STRETCH = "39990:40070"  # 80 m inside the handmade run's 100 m survey (39978-40078)
WINDOW = "39990:40070"
CALIBRATE = ["--stretch", STRETCH, "--method", "scipy", "--no-identifiability", "--holdout", "0", "--no-progress"]


# Reports say when they were generated (to the minute): one fixed time for every run here.
ENVIRONMENT = dict(os.environ, SOURCE_DATE_EPOCH="1781000000")


def trackcal(*argv: str | Path, check: bool = True, timeout: float = 300) -> subprocess.CompletedProcess:
    """``trackcal ARGV`` in a subprocess (a real process: it can be killed)."""
    result = subprocess.run(
        [sys.executable, "-m", "trackcal.cli", *map(str, argv)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
        env=ENVIRONMENT,
    )
    if check:
        assert result.returncode == 0, result.stderr
    return result


def leftovers(folder: Path, name: str) -> list[str]:
    """Temporary siblings a writer left beside its output."""
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(f".{name}.") and not p.name.endswith(".lock"))


def assert_one_line_error(result: subprocess.CompletedProcess, *words: str) -> None:
    assert result.returncode == 2, (result.returncode, result.stderr)
    lines = [line for line in result.stderr.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])


# ---------------------------------------------------------------------------
# The writers: how to write an old state and a new one
# ---------------------------------------------------------------------------

WRITERS = {
    # name: (argv for the new state with {out}, argv for a distinct old state or None: copy a file)
    "process": (["process", HANDMADE, "--out", "{out}"], ["process", HANDMADE, "--params", UNITY, "--out", "{out}"]),
    "calibrate": (["calibrate", HANDMADE, *CALIBRATE, "--out", "{out}"], None),
    "validate": (
        ["validate", HANDMADE, "--window", WINDOW, "--out", "{out}"],
        ["validate", HANDMADE, "--window", WINDOW, "--params", UNITY, "--out", "{out}"],
    ),
    "simulate": (
        ["simulate", SMALL_CONFIG, "--overwrite", "--out", "{out}"],
        ["simulate", SMALL_CONFIG, "--seed", "5", "--out", "{out}"],
    ),
    "params convert": (["params", "convert", TABLE2, "--to", "json", "--out", "{out}"], None),
    # the old state: an earlier demo's output and a file of the user's (tests/helpers/demo_runs.py)
    "demo": ([*DEMO_ARGV, "--out", "{out}"], None),
}
OUTPUT_NAME = {
    "process": "out",
    "calibrate": "parameters.yaml",
    "validate": "out",
    "simulate": "sim",
    "params convert": "table2.json",
    "demo": "demo",
}


def argv_for(template: list, out: Path) -> list[str]:
    return [str(out) if item == "{out}" else str(item) for item in template]


def write_old(name: str, out: Path) -> None:
    old = WRITERS[name][1]
    if old is None:
        shutil.copyfile(UNITY, out)  # a valid, different file where the output goes
    else:
        trackcal(*argv_for(old, out))


class References:
    """Per writer, computed when first asked:
    the old state (kept as a template to copy), the new state, its duration [s].

    The old and the new state are independent (but for simulate, whose new
    run overwrites the old pair), so their commands run at the same time.
    """

    def __init__(self, folder: Path):
        self.folder = folder
        self.found: dict[str, tuple] = {}

    def __getitem__(self, name: str) -> tuple:
        if name not in self.found:
            folder = self.folder / name.replace(" ", "-")
            old_out, new_out = folder / "old" / OUTPUT_NAME[name], folder / "new" / OUTPUT_NAME[name]
            old_out.parent.mkdir(parents=True)
            new_out.parent.mkdir()
            beside = None
            if WRITERS[name][1] is None or name == "simulate":
                write_old(name, old_out)
                if name == "simulate":
                    copy_state(old_out, new_out)  # --overwrite replaces an existing pair
            else:
                beside = subprocess.Popen(
                    [sys.executable, "-m", "trackcal.cli", *argv_for(WRITERS[name][1], old_out)],
                    cwd=ROOT,
                    env=ENVIRONMENT,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.PIPE,
                    text=True,
                )
            started = time.perf_counter()
            trackcal(*argv_for(WRITERS[name][0], new_out))
            duration = time.perf_counter() - started
            if beside is not None:
                assert beside.wait(timeout=300) == 0, beside.stderr.read()
                beside.stderr.close()
            self.found[name] = (snapshot(old_out), snapshot(new_out), duration, old_out)
        return self.found[name]


def copy_state(source: Path, target: Path) -> None:
    if source.is_dir():
        shutil.copytree(source, target, symlinks=True)
    elif source.exists():
        shutil.copyfile(source, target)


@pytest.fixture(scope="module")
def references(tmp_path_factory):
    return References(tmp_path_factory.mktemp("references"))


def same_state(state, reference) -> bool:
    return without_dates(state) == without_dates(reference)


# ---------------------------------------------------------------------------
# kill -9 at random moments
# ---------------------------------------------------------------------------

KILLS = {"process": 3, "calibrate": 3, "validate": 2, "simulate": 4, "params convert": 3, "demo": len(DEMO_KILLS)}
PARALLEL_KILLS = 2
SLOW = {"validate", "demo"}  # 5 s and 25 s a run (the demo's runs are shared with test_demo.py)


def killed_states(
    name: str, references, folder: Path, request
) -> tuple[dict | None, dict | None, list[tuple[str, dict | None]]]:
    """The old state, the new one and, per kill, when it came and the state it left."""
    if name == "demo":
        runs = request.getfixturevalue("demo_runs")
        assert runs.returncode == 0, runs.stderr
        assert runs.killed[0].killed, "the demo ended before its first kill"  # long before the end: it must land
        return (
            runs.old,
            runs.new,
            [
                (f"{k.delay_s:.2f} s after its line {k.trigger}" + ("" if k.killed else " (it had ended)"), k.state)
                for k in runs.killed
            ],
        )
    old, new, duration, template = references[name]
    rng = random.Random(f"kill/{name}")
    delays = [rng.uniform(0.2, 1.1 * duration) for _ in range(KILLS[name])]
    outs = []
    for attempt in range(KILLS[name]):
        outs.append(folder / f"attempt-{attempt}" / OUTPUT_NAME[name])
        outs[-1].parent.mkdir()
        copy_state(template, outs[-1])
    # two at a time, each in its own folder:
    # on two cores each runs as fast as alone (the references ran two at a time too)
    for batch in range(0, len(outs), PARALLEL_KILLS):
        indices = range(batch, min(batch + PARALLEL_KILLS, len(outs)))
        started = time.perf_counter()
        processes = {
            i: subprocess.Popen(
                [sys.executable, "-m", "trackcal.cli", *argv_for(WRITERS[name][0], outs[i])],
                cwd=ROOT,
                env=ENVIRONMENT,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            for i in indices
        }
        for i in sorted(indices, key=lambda i: delays[i]):
            time.sleep(max(0.0, started + delays[i] - time.perf_counter()))
            processes[i].send_signal(signal.SIGKILL)
        for process in processes.values():
            process.wait()
    return old, new, [(f"{delay:.2f} s after its start", snapshot(out)) for delay, out in zip(delays, outs)]


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in sorted(WRITERS)])
def test_kill_minus_9_at_a_random_moment_leaves_the_old_or_the_new_output(name, references, tmp_path, request):
    old, new, attempts = killed_states(name, references, tmp_path, request)
    assert len(attempts) == KILLS[name] and without_dates(old) != without_dates(new)
    for when, state in attempts:
        if not (same_state(state, old) or same_state(state, new)):
            differing = sorted(set(state or {}) ^ set(new or {})) or [k for k in new if (state or {}).get(k) != new[k]]
            pytest.fail(f"{name}, killed {when}: the output is neither the old nor the new state ({differing[:5]})")


# ---------------------------------------------------------------------------
# Two writers of the same output at once
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name", ["process", pytest.param("validate", marks=pytest.mark.slow), "calibrate", "params convert"]
)
def test_two_writers_at_once_leave_one_whole_result(name, references, tmp_path):
    """The new-state command and the old-state command race on one output: one of them wins whole.

    Whichever wins wrote, byte for byte, what the same command wrote alone:
    for validate this is also its reproducibility test (the report's time
    from SOURCE_DATE_EPOCH).
    """
    old, new, _, _ = references[name]
    out = tmp_path / OUTPUT_NAME[name]
    first = argv_for(WRITERS[name][0], out)
    second = (
        argv_for(WRITERS[name][1], out)
        if WRITERS[name][1]
        else ["params", "convert", UNITY, "--to", "json", "--out", str(out)]
        if name == "params convert"
        else ["calibrate", HANDMADE, *CALIBRATE, "--variant", "paper", "--out", str(out)]
    )
    if WRITERS[name][1] is None:  # the second writer's own result, alone, at the same path (the path enters provenance)
        trackcal(*second)
        old = snapshot(out)
        out.unlink()
    processes = [
        subprocess.Popen(
            [sys.executable, "-m", "trackcal.cli", *argv],
            cwd=ROOT,
            env=ENVIRONMENT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        for argv in (first, second)
    ]
    errors = [process.communicate(timeout=300)[1] for process in processes]
    assert all(process.returncode == 0 for process in processes), errors
    state = snapshot(out)
    assert same_state(state, new) or same_state(state, old), f"{name}: a mix of two writers"
    assert leftovers(tmp_path, OUTPUT_NAME[name]) == []
    if name == "validate":
        assert state in (new, old)
        assert {"metrics.json", "report.html", "report.pdf", "figures/profiles.png"} <= set(state)
        assert b"generated 2026-06-09 10:13 UTC by trackcal" in state["report.html"]


def test_two_sweeps_of_one_output_one_runs_the_other_says_why_not(tmp_path):
    experiment = synthetic_experiment(tmp_path, trials=15)
    out = tmp_path / "sweep"
    argv = [
        "sweep",
        experiment,
        "--out",
        out,
        "--runner",
        "trackcal.sweep:synthetic_case_runner",
        "--no-plots",
        "--quiet",
    ]
    processes = [
        subprocess.Popen(
            [sys.executable, "-m", "trackcal.cli", *map(str, argv)],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    results = [process.communicate(timeout=300) for process in processes]
    codes = sorted(process.returncode for process in processes)
    assert codes[0] == 0, results
    for process, (_, error) in zip(processes, results):
        assert "Traceback" not in error, error
        if process.returncode != 0:
            assert process.returncode == 2 and len(error.strip().splitlines()) == 1, error
    import pandas as pd

    table = pd.read_csv(out / "results.csv")
    assert len(table) == 3 and table["case_index"].tolist() == [0, 1, 2]


# ---------------------------------------------------------------------------
# The sweep: killed, then run again
# ---------------------------------------------------------------------------


def synthetic_experiment(folder: Path, *, trials: int) -> Path:
    path = folder / "tiny.yaml"
    document = {
        "name": "tiny",
        "runs": {"l1": "alicante-l1"},
        "calibration": {"start_m": 37750, "length_m": 100},
        "validation": {"start_m": 38300, "end_m": 39800},
        "trials": trials,
        "seed": 0,
        "sweep": {"grid": {"calibration.length_m": [50, 100, 200]}},
    }
    path.write_text(yaml.safe_dump(document, sort_keys=False), encoding="utf-8")
    return path


def test_sweep_killed_at_random_moments_then_rerun_gives_the_undisturbed_results(tmp_path):
    import pandas as pd

    experiment = synthetic_experiment(tmp_path, trials=8)
    base = ["sweep", experiment, "--runner", "trackcal.sweep:synthetic_case_runner", "--no-plots", "--quiet"]
    reference = tmp_path / "reference"
    started = time.perf_counter()
    trackcal(*base, "--out", reference)
    duration = time.perf_counter() - started
    out = tmp_path / "killed"
    rng = random.Random("kill/sweep")
    for _ in range(2):
        process = subprocess.Popen(
            [sys.executable, "-m", "trackcal.cli", *map(str, base), "--out", str(out)],
            cwd=ROOT,
            env=ENVIRONMENT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        time.sleep(rng.uniform(0.3, duration))
        process.send_signal(signal.SIGKILL)
        process.wait()
        if (out / "results.csv").exists():  # whatever the moment: a results table that reads whole
            pd.read_csv(out / "results.csv")
    trackcal(*base, "--out", out)
    expected = pd.read_csv(reference / "results.csv")
    got = pd.read_csv(out / "results.csv")
    varying = [c for c in expected.columns if c in ("wall_time_s", "host", "pid") or c.endswith("_s")]
    assert len(expected) == 3
    pd.testing.assert_frame_equal(got.drop(columns=varying), expected.drop(columns=varying))


# ---------------------------------------------------------------------------
# A full disk and a read-only folder (a real tmpfs), and an injected ENOSPC
# ---------------------------------------------------------------------------


def _mount(target: Path, *options: str) -> str | None:
    """Mount a tmpfs (or remount); None on success, else why not."""
    if shutil.which("mount") is None:
        return "no mount command"
    result = subprocess.run(["mount", *options, str(target)], capture_output=True, text=True)
    return None if result.returncode == 0 else (result.stderr.strip() or f"mount exited {result.returncode}")


@pytest.fixture
def small_disk(tmp_path):
    """A 256 KiB tmpfs (real ENOSPC, real EROFS after remounting), unmounted afterwards."""
    target = tmp_path / "disk"
    target.mkdir()
    problem = _mount(target, "-t", "tmpfs", "-o", "size=256k,mode=0777", "tmpfs")
    if problem:
        pytest.skip(f"cannot mount a small tmpfs here ({problem}); the injected-ENOSPC tests cover the full disk")
    yield target
    subprocess.run(["umount", "-l", str(target)], capture_output=True)


def fill(disk: Path, leave_bytes: int) -> None:
    """Fill the file system to within ``leave_bytes`` of full."""
    total, free = shutil.disk_usage(disk).total, shutil.disk_usage(disk).free
    size = max(0, free - leave_bytes)
    with open(disk / "filler", "wb") as stream:
        try:
            stream.write(b"\0" * size)
        except OSError as error:
            assert error.errno == errno.ENOSPC
    assert shutil.disk_usage(disk).free <= leave_bytes + 4096, total


# the demo writes first (into its staging folder) after calibrating the sensor model: a small search here
FULL_DISK_ARGV = {"demo": ["demo", "--window", "38100:38900", "--trials", "2", "--no-progress", "--out", "{out}"]}


def place_old(name: str, out: Path, references) -> None:
    """The old state of a writer at ``out``: a copy of its reference
    (its own earlier output) or, for the demo, an earlier demo's."""
    if name == "demo":
        seed_earlier_demo(out)
    else:
        copy_state(references[name][3], out)


@pytest.mark.parametrize("name", ["process", "validate", "calibrate", "simulate", "params convert", "demo"])
def test_full_disk_fails_with_one_line_and_keeps_the_old_output(name, small_disk, references):
    out = small_disk / OUTPUT_NAME[name]
    old_exists = name in ("process", "calibrate", "params convert", "demo")  # small enough to hold on the disk first
    if old_exists:
        place_old(name, out, references)
    before = snapshot(out)
    fill(small_disk, 8192 if name in ("process", "validate", "simulate") else 0)  # parameter files are a few kB
    result = trackcal(*argv_for(FULL_DISK_ARGV.get(name, WRITERS[name][0]), out), check=False)
    assert_one_line_error(result, "No space left on device")
    assert snapshot(out) == before
    assert leftovers(small_disk, OUTPUT_NAME[name]) == []


@pytest.mark.parametrize("name", ["process", "validate", "calibrate", "simulate", "params convert", "demo"])
def test_read_only_folder_fails_with_one_line_and_keeps_the_old_output(name, small_disk, references):
    out = small_disk / OUTPUT_NAME[name]
    if name not in ("validate", "simulate"):  # their outputs do not fit the small disk beside the rest
        place_old(name, out, references)
    before = snapshot(out)
    problem = _mount(small_disk, "-o", "remount,ro")
    if problem:
        pytest.skip(f"cannot remount the tmpfs read-only ({problem})")
    result = trackcal(*argv_for(WRITERS[name][0], out), check=False)
    assert_one_line_error(result, "Read-only file system")
    assert snapshot(out) == before


def test_sweep_on_a_full_disk_fails_with_one_line(small_disk, tmp_path):
    experiment = synthetic_experiment(tmp_path, trials=5)
    fill(small_disk, 0)
    result = trackcal(
        "sweep",
        experiment,
        "--out",
        small_disk / "sweep",
        "--runner",
        "trackcal.sweep:synthetic_case_runner",
        "--no-plots",
        "--quiet",
        check=False,
    )
    assert_one_line_error(result, "No space left on device")


def test_injected_enospc_in_every_atomic_write_leaves_old_outputs(tmp_path, monkeypatch, capsys):
    """Without a mount: the file writes of process (staged), calibrate and params convert fail with ENOSPC."""
    import trackcal.io.atomic as atomic
    from trackcal.cli import main

    out_dir = tmp_path / "out"
    assert main(["process", str(HANDMADE), "--params", str(UNITY), "--out", str(out_dir)]) == 0
    params = tmp_path / "parameters.yaml"
    shutil.copyfile(UNITY, params)
    converted = tmp_path / "table2.json"
    converted.write_text("{}\n")
    before = {path: snapshot(path) for path in (out_dir, params, converted)}
    capsys.readouterr()

    def full_fsync(descriptor):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(atomic.os, "fsync", full_fsync)
    for argv in (
        ["process", str(HANDMADE), "--out", str(out_dir)],
        ["calibrate", str(HANDMADE), *CALIBRATE, "--out", str(params)],
        ["params", "convert", str(TABLE2), "--out", str(converted)],
    ):
        assert main(argv) == 2, argv
        error = capsys.readouterr().err.strip().splitlines()
        assert len(error) == 1 and "No space left on device" in error[0], error
    monkeypatch.undo()
    assert {path: snapshot(path) for path in (out_dir, params, converted)} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "parameters.yaml", "table2.json"]


def test_sweep_on_a_read_only_folder_fails_with_one_line(small_disk, tmp_path):
    experiment = synthetic_experiment(tmp_path, trials=5)
    problem = _mount(small_disk, "-o", "remount,ro")
    if problem:
        pytest.skip(f"cannot remount the tmpfs read-only ({problem})")
    result = trackcal(
        "sweep",
        experiment,
        "--out",
        small_disk / "sweep",
        "--runner",
        "trackcal.sweep:synthetic_case_runner",
        "--no-plots",
        "--quiet",
        check=False,
    )
    assert_one_line_error(result, "Read-only file system")
    assert not (small_disk / "sweep").exists()
