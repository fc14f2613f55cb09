"""Corrupt valid inputs at random and check what the commands make of them.

Shared by the property-based tests (tests/unit/test_fuzz_inputs.py, a few
examples per input kind) and the long campaign (benchmarks/bench_fuzz.py,
thousands). A case is: an input kind (a run folder's run.yaml, accel.csv,
gps.csv, trolley.csv, a parameter file, an experiment file, a simulator
config), a valid source, one to three random corruptions of one file, and a
command run in-process on the corrupted copy. The verdict:

- ``clean``: the command succeeded and its output is complete (every file it
  promises exists and reads back);
- ``error``: it raised :class:`trackcal.errors.TrackcalError` (InputError,
  ConfigError) whose message names the corrupted file (or, for the run
  folder, one of its files), and left no output;
- ``traceback``: any other exception (what a user would see as a traceback);
- ``partial``: an output appeared although the command failed, or a
  successful command's output is incomplete;
- ``unnamed``: a TrackcalError that does not name the file (for a line map:
  not an InputError naming it by its full path, or a registration's refusal);
- ``altered``: the input was changed by a command that failed or only reads
  it, or something was left beside it (a map's ``-wal``, ``-shm``, a
  temporary file); for ``process --map``, the one command that appends to
  its input: a successful add that rewrote earlier rows or left a map that
  does not read.

The line maps (``MAP_KINDS``) are corrupted by tests/helpers/map_fuzzing.py.

Corruptions: bytes (flip, insert, delete), truncation, an empty file, CSV
cells, rows and columns, YAML values and keys, encodings (latin-1, UTF-16 with
and without a BOM, UTF-8 with a BOM), line endings (CRLF, CR), huge and tiny
values (1e308, 1e309, 1e-308, 5e-324, -0, NaN and infinity spelt as text).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import random
import re
import shutil
import traceback
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[2]
HANDMADE = ROOT / "tests" / "data" / "runs" / "handmade"
VALID_BASE = ROOT / "tests" / "data" / "bad_runs" / "valid_base"
SMALL_CONFIG = ROOT / "tests" / "data" / "configs" / "small-line.yaml"
LINE_CONFIG = ROOT / "data" / "lines" / "alicante-l1" / "config.yaml"
PARAMETER_FILES = sorted((ROOT / "data" / "parameters").glob("*.yaml")) + sorted(
    (ROOT / "tests" / "data" / "params").glob("*.yaml")
)
EXPERIMENT_FILES = sorted((ROOT / "experiments").glob("*.yaml"))

RUN_FILES = ("run.yaml", "accel.csv", "gps.csv", "trolley.csv")

# Values nobody thought of, for CSV cells and YAML scalars.
NASTY = [
    "",
    " ",
    "nan",
    "NaN",
    "-nan",
    "inf",
    "-inf",
    "Infinity",
    "1e308",
    "-1e308",
    "1e309",
    "-1e309",
    "1e-308",
    "4.9e-324",
    "-0",
    "-0.0",
    "0",
    "+1",
    "1e5",
    "-1e5",
    "1e12",
    "-1",
    "abc",
    "0x1A",
    "1_000",
    "1,5",
    "\u0661\u0662",
    "True",
    "false",
    "null",
    "~",
    ".nan",
    ".inf",
    "-.inf",
    "'1'",
    '"',
    "[1, 2]",
    "{a: 1}",
    "9" * 400,
    "1e",
    "--1",
    "\x00",
    "\t",
    "é",
    "2147483648",
    "-9223372036854775809",
    "1/0",
    "0.1O3",
]


# ---------------------------------------------------------------------------
# Corruptions: bytes -> bytes, drawn with a random.Random
# ---------------------------------------------------------------------------


def _text(data: bytes) -> str:
    return data.decode("utf-8", errors="replace")


def flip_bytes(data: bytes, rng: random.Random) -> bytes:
    if not data:
        return bytes([rng.randrange(256)])
    array = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        array[rng.randrange(len(array))] = rng.randrange(256)
    return bytes(array)


def insert_bytes(data: bytes, rng: random.Random) -> bytes:
    position = rng.randint(0, len(data))
    chunk = bytes(rng.randrange(256) for _ in range(rng.randint(1, 8)))
    return data[:position] + chunk + data[position:]


def delete_bytes(data: bytes, rng: random.Random) -> bytes:
    if not data:
        return data
    start = rng.randrange(len(data))
    return data[:start] + data[start + rng.randint(1, 64) :]


def truncate(data: bytes, rng: random.Random) -> bytes:
    return data[: rng.randint(0, max(0, len(data) - 1))]


def empty(data: bytes, rng: random.Random) -> bytes:
    return b"" if rng.random() < 0.5 else b"\n"


def _lines(data: bytes) -> list[str]:
    return _text(data).split("\n")


def _join(lines: list[str]) -> bytes:
    return "\n".join(lines).encode("utf-8")


def csv_cell(data: bytes, rng: random.Random) -> bytes:
    lines = _lines(data)
    rows = [i for i, line in enumerate(lines) if line.strip()]
    if not rows:
        return data
    index = rng.choice(rows[1:] or rows)
    cells = lines[index].split(",")
    cells[rng.randrange(len(cells))] = rng.choice(NASTY)
    lines[index] = ",".join(cells)
    return _join(lines)


def csv_column_scale(data: bytes, rng: random.Random) -> bytes:
    """A whole column made huge, tiny, negative zero or constant."""
    lines = _lines(data)
    if len(lines) < 2:
        return data
    column = rng.randrange(max(1, len(lines[0].split(","))))
    mode = rng.choice(["huge", "tiny", "negzero", "constant", "negate"])
    for i in range(1, len(lines)):
        cells = lines[i].split(",")
        if column >= len(cells) or not cells[column].strip():
            continue
        try:
            value = float(cells[column])
        except ValueError:
            continue
        cells[column] = {
            "huge": repr(value * 1e300),
            "tiny": repr(value * 1e-300),
            "negzero": "-0",
            "constant": "1e308",
            "negate": repr(-value),
        }[mode]
        lines[i] = ",".join(cells)
    return _join(lines)


def csv_rows(data: bytes, rng: random.Random) -> bytes:
    lines = _lines(data)
    if len(lines) < 3:
        return data
    i, j = rng.randrange(1, len(lines)), rng.randrange(1, len(lines))
    action = rng.choice(["delete", "duplicate", "swap", "blank", "reverse", "keep_header", "keep_one"])
    if action == "delete":
        del lines[i : i + rng.randint(1, 20)]
    elif action == "duplicate":
        lines.insert(i, lines[i])
    elif action == "swap":
        lines[i], lines[j] = lines[j], lines[i]
    elif action == "blank":
        lines.insert(i, "")
    elif action == "reverse":
        lines = lines[:1] + lines[1:][::-1]
    elif action == "keep_header":
        lines = lines[:1]
    else:
        lines = lines[:2]
    return _join(lines)


def csv_columns(data: bytes, rng: random.Random) -> bytes:
    lines = _lines(data)
    header = lines[0].split(",") if lines else []
    if not header:
        return data
    column = rng.randrange(len(header))
    action = rng.choice(["delete", "rename", "extra", "duplicate_name", "case", "space"])
    out = []
    for number, line in enumerate(lines):
        cells = line.split(",") if line else []
        if action == "delete" and column < len(cells):
            del cells[column]
        elif action == "extra" and cells:
            cells.append("extra" if number == 0 else "1")
        elif number == 0 and cells:
            name = cells[column]
            if action == "rename" and name:
                position = rng.randrange(len(name))
                name = name[:position] + rng.choice("xyz_1") + name[position + 1 :]
            elif action == "duplicate_name":
                name = cells[(column + 1) % len(cells)]
            elif action == "case":
                name = name.upper()
            elif action == "space":
                name = f" {name} "
            cells[column] = name
        out.append(",".join(cells))
    return _join(out)


_YAML_VALUE = re.compile(r"^(\s*-?\s*)([A-Za-z_][\w.]*)(\s*:\s*)(.+?)\s*(#.*)?$")
_YAML_FLOW = re.compile(r"([A-Za-z_]\w*)(\s*:\s*)([^,{}\[\]#]+)")


def yaml_value(data: bytes, rng: random.Random) -> bytes:
    lines = _lines(data)
    candidates = [i for i, line in enumerate(lines) if _YAML_VALUE.match(line) or _YAML_FLOW.search(line)]
    if not candidates:
        return data
    index = rng.choice(candidates)
    line = lines[index]
    flows = list(_YAML_FLOW.finditer(line))
    if flows and rng.random() < 0.6:
        match = rng.choice(flows)
        value = rng.choice(NASTY + ["[]", "{}", "-1", "0", "1e-308", "1e308"])
        if value in ("", '"', "'1'") or any(ch in value for ch in ",{}[]"):
            value = repr(value) if value else "''"
        line = line[: match.start(3)] + value + " " + line[match.end(3) :]
    else:
        match = _YAML_VALUE.match(line)
        if match is None:
            return data
        value = rng.choice(
            NASTY + ["[]", "{}", "-1", "0", "1e-308", "1e308", "!!binary aGk=", "*anchor", "!!python/none"]
        )
        line = f"{match.group(1)}{match.group(2)}{match.group(3)}{value}"
    lines[index] = line
    return _join(lines)


def yaml_key(data: bytes, rng: random.Random) -> bytes:
    lines = _lines(data)
    candidates = [
        i for i, line in enumerate(lines) if _YAML_VALUE.match(line) or re.match(r"^\s*[A-Za-z_]\w*\s*:\s*$", line)
    ]
    if not candidates:
        return data
    index = rng.choice(candidates)
    action = rng.choice(["rename", "delete", "duplicate", "indent", "dedent", "upper"])
    line = lines[index]
    if action == "rename":
        match = re.match(r"^(\s*-?\s*)([A-Za-z_][\w.]*)", line)
        if match:
            name = match.group(2)
            position = rng.randrange(len(name))
            lines[index] = (
                line[: match.start(2)] + name[:position] + rng.choice("xqs_") + name[position:] + line[match.end(2) :]
            )
    elif action == "delete":
        del lines[index]
    elif action == "duplicate":
        lines.insert(index, line)
    elif action == "indent":
        lines[index] = "  " + line
    elif action == "dedent":
        lines[index] = line.lstrip()
    else:
        lines[index] = line.upper()
    return _join(lines)


def encoding(data: bytes, rng: random.Random) -> bytes:
    text = _text(data)
    choice = rng.choice(["latin-1", "utf-16", "utf-16-le", "utf-8-sig", "utf-32", "cp1252"])
    if choice in ("latin-1", "cp1252"):
        position = rng.randint(0, len(text))
        text = text[:position] + rng.choice(["é", "ñ", "ü", "°"]) + text[position:]
    return text.encode(choice, errors="replace")


def line_endings(data: bytes, rng: random.Random) -> bytes:
    choice = rng.choice(["crlf", "cr", "mixed", "none_at_end", "trailing_spaces", "tabs"])
    if choice == "crlf":
        return data.replace(b"\n", b"\r\n")
    if choice == "cr":
        return data.replace(b"\n", b"\r")
    if choice == "mixed":
        lines = data.split(b"\n")
        return b"".join(line + rng.choice([b"\n", b"\r\n", b"\r"]) for line in lines)
    if choice == "none_at_end":
        return data.rstrip(b"\n")
    if choice == "trailing_spaces":
        return data.replace(b"\n", b"  \n")
    return data.replace(b",", b",\t") if rng.random() < 0.5 else data.replace(b"  ", b"\t")


CSV_CORRUPTIONS: dict[str, Callable[[bytes, random.Random], bytes]] = {
    "flip_bytes": flip_bytes,
    "insert_bytes": insert_bytes,
    "delete_bytes": delete_bytes,
    "truncate": truncate,
    "empty": empty,
    "cell": csv_cell,
    "column_scale": csv_column_scale,
    "rows": csv_rows,
    "columns": csv_columns,
    "encoding": encoding,
    "line_endings": line_endings,
}
YAML_CORRUPTIONS: dict[str, Callable[[bytes, random.Random], bytes]] = {
    "flip_bytes": flip_bytes,
    "insert_bytes": insert_bytes,
    "delete_bytes": delete_bytes,
    "truncate": truncate,
    "empty": empty,
    "value": yaml_value,
    "key": yaml_key,
    "encoding": encoding,
    "line_endings": line_endings,
}


def corrupt(data: bytes, rng: random.Random, *, yaml_file: bool) -> tuple[bytes, list[str]]:
    """One to three random corruptions of a file's bytes; returns the bytes and their names."""
    table = YAML_CORRUPTIONS if yaml_file else CSV_CORRUPTIONS
    names = []
    for _ in range(rng.choice([1, 1, 1, 2, 3])):
        name = rng.choice(sorted(table))
        data = table[name](data, rng)
        names.append(name)
    return data, names


# ---------------------------------------------------------------------------
# Input kinds: a source, the file corrupted, a command, the output it promises
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class InputKind:
    """One kind of input and the command that consumes it.

    ``prepare(workdir, rng)`` copies a valid source into ``workdir`` and
    returns ``(file_to_corrupt, argv, output, promised)``: the command line
    (without ``trackcal``), the output path it writes (or None) and the
    files that output must hold on success.
    """

    name: str
    yaml_file: bool
    prepare: Callable[[Path, random.Random], tuple[Path, list[str], Path | None, tuple[str, ...]]]
    names: tuple[str, ...] = ()  # file names an error may name instead of the corrupted one
    #: corrupts the file in place and says how (binary files); None: :func:`corrupt` on its bytes
    corrupt_file: Callable[[Path, random.Random], list[str]] | None = None
    #: the command appends to the input on success (a line map): only a failure must leave it as it was
    appends: bool = False
    #: the error must name the file by its full path and be an InputError (or a registration's refusal);
    #: else any TrackcalError naming the file (or one of ``names``) will do
    strict_errors: bool = False


def _copy_run(source: Path, workdir: Path) -> Path:
    folder = workdir / "run"
    shutil.copytree(source, folder)
    return folder


def _run_kind(file_name: str, command: str) -> Callable:
    def prepare(workdir: Path, rng: random.Random):
        source = HANDMADE if command != "read" else VALID_BASE
        folder = _copy_run(source, workdir)
        out = workdir / "out"
        if command == "process":
            return (
                folder / file_name,
                ["process", str(folder), "--out", str(out)],
                out,
                ("profile.csv", "defects.csv", "processing-log.json", "processing-log.txt"),
            )
        if command == "calibrate-checks":
            return folder / file_name, ["__calibrate_checks__", str(folder)], None, ()
        return folder / file_name, ["__read_run__", str(folder)], None, ()

    return prepare


def _parameter_kind(command: str) -> Callable:
    def prepare(workdir: Path, rng: random.Random):
        source = rng.choice(PARAMETER_FILES)
        path = workdir / source.name
        shutil.copyfile(source, path)
        if command == "convert":
            out = workdir / "converted.json"
            return (
                path,
                ["params", "convert", str(path), "--to", rng.choice(["json", "yaml"]), "--out", str(out)],
                out,
                (),
            )
        if command == "process":
            out = workdir / "out"
            run = _copy_run(HANDMADE, workdir)
            return (
                path,
                ["process", str(run), "--params", str(path), "--out", str(out)],
                out,
                ("profile.csv", "defects.csv"),
            )
        other = PARAMETER_FILES[(PARAMETER_FILES.index(source) + 1) % len(PARAMETER_FILES)]
        if command == "diff":
            return path, ["params", "diff", str(path), str(other)], None, ()
        return path, ["params", "show", str(path)], None, ()

    return prepare


def _experiment_prepare(workdir: Path, rng: random.Random):
    source = rng.choice(EXPERIMENT_FILES)
    path = workdir / source.name
    shutil.copyfile(source, path)
    return path, ["sweep", str(path), "--list"], None, ()


def _config_kind(simulate: bool) -> Callable:
    def prepare(workdir: Path, rng: random.Random):
        source = SMALL_CONFIG if simulate else rng.choice([SMALL_CONFIG, LINE_CONFIG])
        path = workdir / "config.yaml"
        shutil.copyfile(source, path)
        if simulate:
            out = workdir / "sim"
            return (
                path,
                ["simulate", str(path), "--out", str(out)],
                out,
                ("run/run.yaml", "run/accel.csv", "truth/summary.yaml"),
            )
        return path, ["__load_config__", str(path)], None, ()

    return prepare


def _map_kind(action: str) -> Callable:
    def prepare(workdir: Path, rng: random.Random):
        from tests.helpers.map_fuzzing import map_sources

        sources = map_sources()
        path = workdir / "line.map"
        if action == "process":
            shutil.copyfile(sources.one_run_map, path)
            out = workdir / "out"
            return (
                path,
                ["process", str(sources.second_run), "--map", str(path), "--out", str(out), "--no-progress"],
                out,
                PROCESS_OUTPUTS,
            )
        shutil.copyfile(sources.two_run_map, path)
        if action == "show":
            return path, ["map", "show", str(path)], None, ()
        if action == "view":
            out = workdir / "line.html"
            return (
                path,
                ["map", "view", str(path), "--out", str(out), "--overview-bins", "500", "--detail-budget", "1"],
                out,
                (),
            )
        out = workdir / action
        return path, ["map", action, str(path), "--out", str(out)], out, MAP_OUTPUTS[action]

    return prepare


PROCESS_OUTPUTS = ("profile.csv", "defects.csv", "processing-log.json", "processing-log.txt")
MAP_OUTPUTS = {
    "export": ("profile.csv", "defects.csv", "fused-uncertainty.csv", "provenance.json"),
    "trend": (
        "trend.csv",
        "trend-summary.csv",
        "defect-growth.csv",
        "provenance.json",
        "trend-per-200m.png",
        "corrections.png",
        "runs-registered.png",
    ),
}


def _map_errors() -> tuple[type, ...]:
    from trackcal.errors import InputError
    from trackcal.positioning.registration import RegistrationRejected

    return (InputError, RegistrationRejected)  # a sound map the run does not match refuses it, naming the map


def _corrupt_map(path: Path, rng: random.Random) -> list[str]:
    from tests.helpers.map_fuzzing import corrupt_map

    return corrupt_map(path, rng)


#: The line map commands (tests/helpers/map_fuzzing.py: the valid maps and their corruptions).
MAP_KINDS: dict[str, InputKind] = {
    kind.name: kind
    for kind in [
        InputKind(
            f"line map ({action})",
            False,
            _map_kind(action),
            corrupt_file=_corrupt_map,
            appends=action == "process",
            strict_errors=True,
        )
        for action in ("show", "export", "trend", "view", "process")
    ]
}

KINDS: dict[str, InputKind] = {
    kind.name: kind
    for kind in [
        InputKind("run.yaml (read)", True, _run_kind("run.yaml", "read"), RUN_FILES),
        InputKind("accel.csv (read)", False, _run_kind("accel.csv", "read"), RUN_FILES),
        InputKind("gps.csv (read)", False, _run_kind("gps.csv", "read"), RUN_FILES),
        InputKind("trolley.csv (read)", False, _run_kind("trolley.csv", "read"), RUN_FILES),
        InputKind("run.yaml (process)", True, _run_kind("run.yaml", "process"), RUN_FILES),
        InputKind("accel.csv (process)", False, _run_kind("accel.csv", "process"), RUN_FILES),
        InputKind("gps.csv (process)", False, _run_kind("gps.csv", "process"), RUN_FILES),
        InputKind("trolley.csv (calibrate checks)", False, _run_kind("trolley.csv", "calibrate-checks"), RUN_FILES),
        InputKind("parameter file (show)", True, _parameter_kind("show")),
        InputKind("parameter file (diff)", True, _parameter_kind("diff")),
        InputKind("parameter file (convert)", True, _parameter_kind("convert")),
        InputKind("parameter file (process)", True, _parameter_kind("process")),
        InputKind("experiment file (sweep --list)", True, _experiment_prepare),
        InputKind("simulator config (load)", True, _config_kind(False)),
        InputKind("simulator config (simulate)", True, _config_kind(True)),
    ]
}


#: Every input kind: the files of the run format and the configs (KINDS), and the line maps (MAP_KINDS).
ALL_KINDS: dict[str, InputKind] = {**KINDS, **MAP_KINDS}


@dataclass
class Verdict:
    """What one case gave."""

    kind: str
    outcome: str  # clean, error, traceback, partial, unnamed, altered
    corruptions: list[str]
    message: str = ""
    warnings: list[str] = field(default_factory=list)


def _internal(argv: list[str]) -> None:
    """The pseudo-commands: a reader alone, or calibrate's checks and problem building."""
    from trackcal.io.run_reader import read_run

    if argv[0] == "__read_run__":
        read_run(argv[1])
    elif argv[0] == "__calibrate_checks__":
        from trackcal.workflows.calibrate import build_problems
        from trackcal.workflows.checks import survey_extent_m

        run = read_run(argv[1], require_trolley=True)
        start, end = survey_extent_m(run)
        middle = 0.5 * (start + end)
        build_problems(run, ("left", "right"), (middle - 35.0, middle + 35.0), variant="sensor", window_margin_m=10.0)
    elif argv[0] == "__load_config__":
        from trackcal.simulate import load_config

        load_config(argv[1])
    else:
        raise ValueError(argv[0])


def run_command(argv: list[str]) -> None:
    """``trackcal ARGV`` in-process, raising what the command raises
    (the CLI would print a TrackcalError as one line)."""
    from trackcal.cli import _expand_user, build_parser

    if argv[0].startswith("__"):
        _internal(argv)
        return
    args: argparse.Namespace = build_parser().parse_args(argv)
    _expand_user(args)
    args.func(args)


def run_case(kind: InputKind, workdir: Path, rng: random.Random) -> Verdict:
    """Prepare a valid input, corrupt one file, run the command, judge the outcome."""
    from trackcal.errors import TrackcalError

    target, argv, out, promised = kind.prepare(workdir, rng)
    if kind.corrupt_file is not None:
        corruptions = kind.corrupt_file(target, rng)
    else:
        data, corruptions = corrupt(target.read_bytes(), rng, yaml_file=kind.yaml_file)
        target.write_bytes(data)
    before = _snapshot(out)
    given = _given(target)
    with (
        warnings.catch_warnings(record=True) as caught,
        contextlib.redirect_stdout(io.StringIO()),
        contextlib.redirect_stderr(io.StringIO()),
    ):
        warnings.simplefilter("always")
        try:
            run_command(argv)
        except TrackcalError as error:
            message = str(error)
            if _snapshot(out) != before or _staging(out):
                return Verdict(kind.name, "partial", corruptions, f"output changed by a failing command: {message}")
            if _given(target) != given:
                return Verdict(
                    kind.name, "altered", corruptions, f"the input was changed by a failing command: {message}"
                )
            if kind.strict_errors:
                if str(target) not in message or not isinstance(error, _map_errors()):
                    return Verdict(kind.name, "unnamed", corruptions, f"{type(error).__name__}: {message}")
            elif not any(name in message for name in (target.name, *kind.names)):
                return Verdict(kind.name, "unnamed", corruptions, message)
            return Verdict(kind.name, "error", corruptions, message, [str(w.message) for w in caught])
        except Exception:  # noqa: BLE001 - anything else is what the fuzzing looks for
            return Verdict(kind.name, "traceback", corruptions, traceback.format_exc())
    if not kind.appends and _given(target) != given:
        return Verdict(kind.name, "altered", corruptions, "the input was changed by a command that only reads it")
    if out is not None:
        missing = [name for name in promised if not (out / name).is_file()]
        if missing or not out.exists():
            return Verdict(kind.name, "partial", corruptions, f"command succeeded but {out} lacks {missing}")
        problem = _check_output(argv, out)
        if problem:
            return Verdict(kind.name, "partial", corruptions, problem)
    if kind.appends:
        problem = _check_appended(target, given)
        if problem:
            return Verdict(kind.name, "altered", corruptions, problem)
    return Verdict(kind.name, "clean", corruptions, "", [str(w.message) for w in caught])


def _given(target: Path) -> tuple:
    """The input's bytes and the names of what lies beside it under its name (``-wal``, ``-shm``, temporary files)."""
    beside = sorted(
        p.name
        for p in target.parent.iterdir()
        if p.name != target.name and (p.name.startswith(target.name) or p.name.startswith(f".{target.name}"))
    )
    return (target.read_bytes() if target.is_file() else None, beside)


def _staging(out: Path | None) -> list[str]:
    """Temporary siblings an output's writer left (``.NAME.*``)."""
    if out is None or not out.parent.is_dir():
        return []
    return sorted(p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}."))


def _check_appended(target: Path, given: tuple) -> str:
    """After a successful add: the map reads whole, its earlier rows are as they were and the new run follows them."""
    import sqlite3
    from contextlib import closing

    from trackcal.linemap.store import load_snapshot

    left = sorted(set(_given(target)[1]) - set(given[1]))
    if left:
        return f"files left beside the map: {left}"
    try:
        snapshot = load_snapshot(target)
    except Exception as error:  # noqa: BLE001
        return f"the map does not read after a successful add: {error!r}"
    before = target.parent / ".before.map"
    before.write_bytes(given[0])
    try:
        with closing(sqlite3.connect(before)) as old, closing(sqlite3.connect(target)) as new:
            old_rows = old.execute("SELECT * FROM runs ORDER BY seq").fetchall()
            new_rows = new.execute("SELECT * FROM runs ORDER BY seq").fetchall()
    finally:
        for suffix in ("", "-wal", "-shm"):
            Path(str(before) + suffix).unlink(missing_ok=True)
    if new_rows[: len(old_rows)] != old_rows or len(new_rows) != len(old_rows) + 1:
        return (
            f"the add rewrote the map: {len(old_rows)} rows before, {len(new_rows)} after, "
            f"earlier rows changed: {new_rows[: len(old_rows)] != old_rows}"
        )
    if snapshot.runs[-1].name != "second":
        return f"the last run of the map is {snapshot.runs[-1].name!r}, not the one added"
    return ""


def _snapshot(out: Path | None) -> object:
    if out is None or not out.exists():
        return None
    if out.is_file():
        return out.read_bytes()
    return sorted((str(p.relative_to(out)), p.read_bytes() if p.is_file() else b"") for p in out.rglob("*"))


def _check_output(argv: list[str], out: Path) -> str:
    """An output that reads back, or what is wrong with it."""
    import json

    if argv[0] == "process":
        from trackcal.io.outputs import read_defects_csv, read_profile_csv

        try:
            read_profile_csv(out / "profile.csv")
            read_defects_csv(out / "defects.csv")
            json.loads((out / "processing-log.json").read_text(encoding="utf-8"))
        except Exception as error:  # noqa: BLE001
            return f"output does not read back: {error!r}"
    if argv[0] == "map" and argv[1] == "view":
        text = out.read_text(encoding="utf-8")
        if not text.rstrip().endswith("</html>"):
            return f"the page does not end with </html> ({len(text)} characters)"
    if argv[0] == "map" and argv[1] == "export":
        from trackcal.io.outputs import read_defects_csv, read_profile_csv

        try:
            read_profile_csv(out / "profile.csv")
            read_defects_csv(out / "defects.csv")
            json.loads((out / "provenance.json").read_text(encoding="utf-8"))
        except Exception as error:  # noqa: BLE001
            return f"export does not read back: {error!r}"
    if argv[0] == "map" and argv[1] == "trend":
        import csv

        try:
            for name in ("trend.csv", "trend-summary.csv", "defect-growth.csv"):
                list(csv.reader((out / name).read_text(encoding="utf-8").splitlines()))
            json.loads((out / "provenance.json").read_text(encoding="utf-8"))
        except Exception as error:  # noqa: BLE001
            return f"trend does not read back: {error!r}"
    if argv[0] == "simulate":
        from trackcal.io.run_reader import read_run

        try:
            read_run(out / "run")
        except Exception as error:  # noqa: BLE001
            return f"simulated run does not read back: {error!r}"
    return ""


def check_kind_with_hypothesis(kind, examples: int) -> None:
    """``examples`` seeded cases of ``kind`` (derandomised):
    each a clean result or one error naming the file, never worse."""
    import tempfile

    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    @settings(
        max_examples=examples,
        derandomize=True,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow],
    )
    @given(seed=st.integers(min_value=0, max_value=2**32 - 1))
    def check(seed):
        with tempfile.TemporaryDirectory() as folder:
            verdict = run_case(kind, Path(folder), random.Random(seed))
        assert verdict.outcome in ("clean", "error"), (
            f"{verdict.outcome} after {verdict.corruptions}:\n{verdict.message}"
        )

    check()
