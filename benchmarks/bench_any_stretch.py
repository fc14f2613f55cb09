"""A calibration that does not depend on the stretch surveyed: the spread over stretches, survey extents and passes.

Run from the repository root (issue 16, item 4; full size takes about an hour on one core)::

    .venv/bin/python benchmarks/bench_any_stretch.py [--lines independent,sim] [--stretches 11]
        [--extents 0,cover,40,120] [--passes one,all] [--calibrate-args="--no-identifiability --trials 50"]
        [--seed 16] [--jobs 1] [--out DIR]
        [--quick] [--no-speed | --speed-only] [--summarise DIR/any-stretch.csv]

Two lines, each with a whole-line truth:

- ``independent``: ``../shared/bench/independent`` (another simulator; its README
  says how lines like it are judged). ``x1_surveyed`` carries a trolley survey
  of the whole line; ``truth/trolley_milepost.csv`` gives the true milepost of
  each survey row, so the survey is cut to a stretch exactly (the rows whose
  true milepost lies inside, with a ``milepost_m`` column). The other three
  runs (36-65 km/h, both directions, one from rest) carry no survey.
- ``sim``: trackcal's own simulator, a campaign of the default line built as
  ``bench_positions.py`` builds its calibration passes (same GPS errors and
  passes: 50 km/h up with the survey, 35 down, 65 up, 75 down), except that
  the survey of the surveyed run covers the whole line so that it can be cut
  (the simulator's ``milepost_m`` column is the true milepost of each row).

Per line, stretches of 156.5 m spread evenly from 37750 m to 39750 m (11:
every 200 m); per stretch, the survey cut exactly to it (``0``: the rows whose
true milepost lies inside, the independent README's rule; today's calibrate
refuses that survey, its first row lying up to 0.5 m inside the stretch:
issue 16, item 5), ``cover`` (those rows and the nearest row beyond each
end: the smallest survey spanning the stretch), or 40 m, 120 m beyond it on
each side (``--extents``); calibrated on one pass (the surveyed
run alone) or on all passes (every run given to ``trackcal calibrate``, in
its default mode: ``--chain-passes line``, the survey wherever it lies and
the passes' consistency over the line; ``--calibrate-args="--chain-passes all"``
gives the pooled fit on the stretch, ``first`` the paper's),
through the public command, ``trackcal calibrate`` in process
(``trackcal.cli.main``), plus ``--calibrate-args``. Each run without a survey
is then processed with the parameter file (``trackcal process``) and scored
against the truth.

Scoring rule (printed): every run without a survey (the same runs in both
pass settings), both rails, on 38300-39800 m less the stretch widened by the
largest survey extent benchmarked on each side (so every extent of a stretch
is scored on the same samples); the profile and the truth are band-passed
to D1+D2 (3-70 m) or D2 (25-70 m) on 38200-39900 m first, then cut.

- ``r_best_lag``: D1+D2 r at the run's best single lag (one lag for both
  rails, searched over +-10 m in 0.05 m steps): the chain alone, whatever placed it;
- ``d2_std_ratio``: the D2 standard deviation of the profile over the truth's;
- ``r_lag0``: D1+D2 r where the positions (GPS and the calibrated delay) put it.

Prints per line and setting min / median / max of the three figures and the
calibration wall time per call, then each extent against the bare stretch
paired by stretch, run and rail, and the figures per scored run; writes
``DIR/any-stretch.csv`` (a row per
line, stretch, extent, passes, run and rail; a failed calibration is a row
with its error; rewritten after every case, so a partial run can be read
with ``--summarise``), ``DIR/any-stretch.png`` and ``DIR/any-stretch.txt``. Then
(issue 16, item 6) times ``trackcal calibrate``, two rails, one pass, whole
process, median of 3, against the first release's code (``--baseline-commit``,
default cd618b5, checked out into a throwaway worktree), and prints the ratio.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import os
import resource
import shlex
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_positions import D1D2, campaign_document  # noqa: E402

from trackcal.model.bands import EN13848_BANDS, bandpass  # noqa: E402

INDEPENDENT = ROOT.parent / "shared" / "bench" / "independent"
STRETCH_LENGTH_M = 156.5
FIRST_STRETCH_M, LAST_STRETCH_M = 37750.0, 39750.0
SCORE_WINDOW_M = (38300.0, 39800.0)
FILTER_MARGIN_M = 100.0  # band-pass on the score window widened by this, so its ends do not enter the figures
SPACING_M = 0.25
MAX_LAG_M, LAG_STEP_M = 10.0, 0.05
D2 = EN13848_BANDS["D2"]
RAILS = ("left", "right")
FIGURES = ("r_best_lag", "d2_std_ratio", "r_lag0")
DECIMALS = {"r_best_lag": 4, "d2_std_ratio": 4, "r_lag0": 4, "best_lag_m": 2, "scored_m": 1}
COLUMNS = (
    "line",
    "stretch_from_m",
    "stretch_to_m",
    "survey_extent",
    "passes",
    "run",
    "rail",
    "r_best_lag",
    "best_lag_m",
    "d2_std_ratio",
    "r_lag0",
    "scored_m",
    "calibration_s",
    "status",
    "error",
)


@dataclass(frozen=True)
class Line:
    """One benchmark line: its surveyed run (with the whole-line survey), the other runs, the truth."""

    name: str
    surveyed_run: Path
    trolley_milepost_m: np.ndarray  # true milepost of each row of surveyed_run/trolley.csv
    other_runs: tuple[Path, ...]
    truth_profile: Path


@dataclass(frozen=True)
class Case:
    line: str
    stretch_m: tuple[float, float]
    extent: str  # metres beyond the stretch on each side, or "cover"
    passes: str
    survey_run: Path  # the surveyed run with its survey cut for this case


def independent_line() -> Line:
    trolley_milepost = pd.read_csv(INDEPENDENT / "truth" / "trolley_milepost.csv").milepost_m.to_numpy()
    others = tuple(INDEPENDENT / name for name in ("x2_fast_down", "x3_from_rest", "x4_slow_back"))
    return Line(
        "independent", INDEPENDENT / "x1_surveyed", trolley_milepost, others, INDEPENDENT / "truth" / "profile.csv"
    )


def simulated_line(seed: int, work: Path) -> Line:
    """The campaign of bench_positions' calibration passes, with the survey over the whole line."""
    from trackcal.simulate import parse_config, simulate_campaign

    document = campaign_document(seed, runs=0)
    document["trolley"] = {key: value for key, value in document["trolley"].items() if key not in ("from_m", "to_m")}
    outputs = simulate_campaign(parse_config(document), work / f"sim-campaign-seed{seed}", overwrite=True)
    surveyed = outputs[0].run_dir
    trolley_milepost = pd.read_csv(
        surveyed / "trolley.csv"
    ).milepost_m.to_numpy()  # the simulator writes the true milepost
    return Line(
        "sim", surveyed, trolley_milepost, tuple(o.run_dir for o in outputs[1:]), outputs[0].truth_dir / "profile.csv"
    )


def cut_survey(line: Line, from_m: float, to_m: float, folder: Path, cover: bool = False) -> Path:
    """A copy of the surveyed run (data linked) whose trolley.csv keeps the rows with true milepost in [from_m, to_m].

    ``cover``: one row more at each end, the smallest survey that spans the stretch (the rows are about 0.5 m apart).
    """
    folder.mkdir(parents=True, exist_ok=True)
    for name in os.listdir(line.surveyed_run):
        if name != "trolley.csv" and not (folder / name).exists():
            (folder / name).symlink_to((line.surveyed_run / name).resolve())
    table = pd.read_csv(line.surveyed_run / "trolley.csv")
    table["milepost_m"] = line.trolley_milepost_m
    keep = (line.trolley_milepost_m >= from_m) & (line.trolley_milepost_m <= to_m)
    if cover:  # and the nearest row beyond each end, so that the survey spans [from_m, to_m]
        inside = np.flatnonzero(keep)
        keep[max(inside[0] - 1, 0)] = keep[min(inside[-1] + 1, keep.size - 1)] = True
    table[keep].to_csv(folder / "trolley.csv", index=False, float_format="%.4f")
    return folder


def stretches(count: int) -> list[tuple[float, float]]:
    return [
        (round(float(a), 3), round(float(a) + STRETCH_LENGTH_M, 3))
        for a in np.linspace(FIRST_STRETCH_M, LAST_STRETCH_M, count)
    ]


def score_mask(grid: np.ndarray, stretch_m: tuple[float, float], guard_m: float) -> np.ndarray:
    """Samples of ``grid`` scored for a stretch:
    the score window less the stretch widened by ``guard_m`` on each side."""
    inside = (grid >= SCORE_WINDOW_M[0]) & (grid <= SCORE_WINDOW_M[1])
    return inside & ~((grid >= stretch_m[0] - guard_m) & (grid <= stretch_m[1] + guard_m))


def band_on_grid(milepost_m: np.ndarray, z_mm: np.ndarray, grid: np.ndarray, band) -> np.ndarray:
    values = np.interp(grid, milepost_m, z_mm, left=np.nan, right=np.nan)
    if not np.all(np.isfinite(values)):
        raise ValueError(
            f"the profile does not cover {grid[0]:.0f}-{grid[-1]:.0f} m "
            f"(it spans {milepost_m[0]:.0f}-{milepost_m[-1]:.0f} m)"
        )
    return bandpass(values, SPACING_M, band)


def score_profile(profile: pd.DataFrame, truth: pd.DataFrame, stretch_m, guard_m) -> dict[str, dict[str, float]]:
    """The three figures per rail of one processed run (see the module's scoring rule)."""
    grid = np.arange(
        SCORE_WINDOW_M[0] - FILTER_MARGIN_M, SCORE_WINDOW_M[1] + FILTER_MARGIN_M + SPACING_M / 2, SPACING_M
    )
    mask = score_mask(grid, stretch_m, guard_m)
    scored = grid[mask]
    m = profile.milepost_m.to_numpy()
    estimate, reference, estimate_d2, reference_d2 = {}, {}, {}, {}
    for rail in RAILS:
        estimate[rail] = band_on_grid(m, profile[f"z_{rail}_mm"].to_numpy(), grid, D1D2)
        reference[rail] = band_on_grid(truth.milepost_m.to_numpy(), truth[f"z_{rail}_mm"].to_numpy(), grid, D1D2)[mask]
        estimate_d2[rail] = band_on_grid(m, profile[f"z_{rail}_mm"].to_numpy(), grid, D2)[mask]
        reference_d2[rail] = band_on_grid(truth.milepost_m.to_numpy(), truth[f"z_{rail}_mm"].to_numpy(), grid, D2)[mask]

    def r_at(rail, lag):  # the profile's sample at s belongs at s + lag
        return float(np.corrcoef(np.interp(scored - lag, grid, estimate[rail]), reference[rail])[0, 1])

    lags = np.arange(-MAX_LAG_M, MAX_LAG_M + LAG_STEP_M / 2, LAG_STEP_M)
    mean_r = [np.mean([r_at(rail, lag) for rail in RAILS]) for lag in lags]
    best = float(lags[int(np.argmax(mean_r))])
    return {
        rail: {
            "r_best_lag": r_at(rail, best),
            "best_lag_m": best,
            "d2_std_ratio": float(np.std(estimate_d2[rail]) / np.std(reference_d2[rail])),
            "r_lag0": r_at(rail, 0.0),
            "scored_m": float(mask.sum() * SPACING_M),
        }
        for rail in RAILS
    }


def call_cli(argv: list[str]) -> tuple[int, str]:
    """``trackcal ARGV`` in this process (argv as the command's provenance): exit status and what it printed."""
    from trackcal.cli import main

    saved = sys.argv
    sys.argv = ["trackcal", *argv]
    buffer = io.StringIO()
    try:
        with contextlib.redirect_stdout(buffer), contextlib.redirect_stderr(buffer):
            status = main(argv)
    except Exception as error:  # a traceback is a result of the benchmark, not its end
        status, buffer = 3, io.StringIO(f"{type(error).__name__}: {error}")
    finally:
        sys.argv = saved
    return status, buffer.getvalue()


def run_case(case: Case, line: Line, extra: list[str], guard_m: float, work: Path) -> list[dict]:
    """Calibrate one case, process every run without a survey with it, score: one row per run and rail."""
    label = f"{case.line}-{case.stretch_m[0]:.0f}-e{case.extent}-{case.passes}"
    folder = work / "cases" / label
    folder.mkdir(parents=True, exist_ok=True)
    params = folder / "parameters.yaml"
    runs = [str(case.survey_run)] + ([str(r) for r in line.other_runs] if case.passes == "all" else [])
    argv = [
        "calibrate",
        *runs,
        "--stretch",
        f"{case.stretch_m[0]:g}:{case.stretch_m[1]:g}",
        "--out",
        str(params),
        "--no-progress",
        *extra,
    ]
    started = time.perf_counter()
    status, printed = call_cli(argv)
    seconds = time.perf_counter() - started
    (folder / "calibrate.txt").write_text("trackcal " + shlex.join(argv) + "\n" + printed, encoding="utf-8")
    base = {
        "line": case.line,
        "stretch_from_m": case.stretch_m[0],
        "stretch_to_m": case.stretch_m[1],
        "survey_extent": case.extent,
        "passes": case.passes,
        "calibration_s": round(seconds, 2),
    }
    if status != 0:
        said = printed.strip().splitlines() or ["(nothing printed)"]
        error = " | ".join(
            [text for text in said if "error" in text.lower()] or said[-1:]
        )  # the error, not the problem's description
        return [dict(base, run="-", rail="-", status="calibration failed", error=error)]
    truth = pd.read_csv(line.truth_profile)
    rows = []
    for run in line.other_runs:
        out = folder / f"process-{run.parent.name if run.name == 'run' else run.name}"
        name = run.parent.name if run.name == "run" else run.name
        status, printed = call_cli(["process", str(run), "--params", str(params), "--out", str(out), "--no-progress"])
        if status != 0:
            rows.append(
                dict(
                    base,
                    run=name,
                    rail="-",
                    status="processing failed",
                    error=" | ".join(printed.strip().splitlines()[-2:]),
                )
            )
            continue
        try:
            figures = score_profile(pd.read_csv(out / "profile.csv"), truth, case.stretch_m, guard_m)
        except ValueError as error:
            rows.append(dict(base, run=name, rail="-", status="scoring failed", error=str(error)))
            continue
        for rail in RAILS:
            rows.append(dict(base, run=name, rail=rail, status="ok", error="", **figures[rail]))
    return rows


def van_der_corput_order(count: int) -> list[int]:
    """0..count-1 in an order that spreads along the line early (a partial run covers the whole line)."""

    def radical_inverse(i):
        value, base = 0.0, 0.5
        while i:
            value += base * (i & 1)
            i >>= 1
            base /= 2
        return value

    return sorted(range(count), key=radical_inverse)


def git_commit() -> str:
    try:
        commit = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True
        ).stdout.strip()
        return commit + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def summary_lines(rows: list[dict], settings: list[tuple]) -> list[str]:
    header = (
        f"{'line':<12} {'passes':<6} {'extent':>6} {'cases':>5} {'fail':>4} | "
        + " | ".join(f"{name + ' min/med/max':>26}" for name in FIGURES)
        + " | calibrate s med (max)"
    )
    out = [header, "-" * len(header)]
    for line, passes, extent in settings:
        mine = [r for r in rows if (r["line"], r["passes"], r["survey_extent"]) == (line, passes, extent)]
        if not mine:
            continue
        cases = {(r["stretch_from_m"]) for r in mine}
        failed = {r["stretch_from_m"] for r in mine if r["status"] != "ok"}
        ok = [r for r in mine if r["status"] == "ok"]
        seconds = list({r["stretch_from_m"]: float(r["calibration_s"]) for r in mine}.values())
        text = f"{line:<12} {passes:<6} {extent:>6} {len(cases):>5} {len(failed):>4} |"
        for name in FIGURES:
            values = [float(r[name]) for r in ok]
            text += (
                f" {min(values):8.3f} {statistics.median(values):8.3f} {max(values):8.3f} |"
                if values
                else f" {'-':>26} |"
            )
        text += f" {statistics.median(seconds):6.1f} ({max(seconds):.1f})"
        out.append(text)
    return out


def per_run_lines(rows: list[dict], settings: list[tuple]) -> list[str]:
    """The same figures per scored run (min / median / max over stretches and rails): which run sets the minimum."""
    header = f"{'line':<12} {'passes':<6} {'extent':>6} {'run':<14} | " + " | ".join(
        f"{name + ' min/med/max':>26}" for name in FIGURES
    )
    out = ["", "per scored run", header, "-" * len(header)]
    for line, passes, extent in settings:
        mine = [
            r
            for r in rows
            if r["status"] == "ok" and (r["line"], r["passes"], r["survey_extent"]) == (line, passes, extent)
        ]
        for run in dict.fromkeys(r["run"] for r in mine):
            values = {name: [float(r[name]) for r in mine if r["run"] == run] for name in FIGURES}
            out.append(
                f"{line:<12} {passes:<6} {extent:>6} {run:<14} |"
                + " |".join(f" {min(v):8.3f} {statistics.median(v):8.3f} {max(v):8.3f}" for v in values.values())
            )
    return out if len(out) > 4 else []


def paired_lines(rows: list[dict], settings: list[tuple]) -> list[str]:
    """More survey against the bare stretch: per line and passes, each extent's figures minus the bare stretch's, paired
    by stretch, run and rail (the bare stretch: ``cover`` where benchmarked, else the smallest extent)."""
    ok = {
        (r["line"], r["passes"], r["survey_extent"], str(r["stretch_from_m"]), r["run"], r["rail"]): r
        for r in rows
        if r["status"] == "ok"
    }
    out = []
    for line, passes in dict.fromkeys((s[0], s[1]) for s in settings):
        extents = [s[2] for s in settings if s[:2] == (line, passes)]
        bare = "cover" if "cover" in extents else min(extents, key=extent_order)
        for extent in extents:
            if extent_order(extent) <= extent_order(bare):
                continue
            pairs = [
                (ok[key], ok[(line, passes, bare, *key[3:])])
                for key in ok
                if key[:3] == (line, passes, extent) and (line, passes, bare, *key[3:]) in ok
            ]
            if not pairs:
                continue
            deltas = {
                "r_best_lag": [float(a["r_best_lag"]) - float(b["r_best_lag"]) for a, b in pairs],
                "|d2 ratio - 1|": [
                    abs(float(a["d2_std_ratio"]) - 1) - abs(float(b["d2_std_ratio"]) - 1) for a, b in pairs
                ],
                "r_lag0": [float(a["r_lag0"]) - float(b["r_lag0"]) for a, b in pairs],
            }
            out.append(
                f"{line:<12} {passes:<6} {extent:>6} - {bare:<6} {len(pairs):>5} |"
                + " |".join(f" {min(v):+8.3f} {statistics.median(v):+8.3f} {max(v):+8.3f}" for v in deltas.values())
            )
    if not out:
        return []
    header = f"{'line':<12} {'passes':<6} {'survey':>6} - {'bare':<6} {'pairs':>5} | " + " | ".join(
        f"{'delta ' + name + ' min/med/max':>26}" for name in ("r_best_lag", "|D2-1|", "r_lag0")
    )
    return [
        "",
        "more survey against the bare stretch (same stretch, run, rail; "
        "r: higher is better; |D2 ratio - 1|: lower is better)",
        header,
        "-" * len(header),
    ] + out


def write_csv(path: Path, rows: list[dict], provenance: list[str]) -> None:
    from trackcal.io.atomic import atomic_write_text

    buffer = io.StringIO()
    for line in provenance:
        buffer.write(f"# {line}\n")
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    key = lambda r: (
        r["line"],
        r["passes"],
        r["survey_extent"],
        float(r["stretch_from_m"]),
        str(r["run"]),
        str(r["rail"]),
    )  # noqa: E731
    for row in sorted(rows, key=key):
        writer.writerow(
            {
                k: (f"{v:.{DECIMALS.get(k, 4)}f}" if isinstance(v, float) and k in DECIMALS else v)
                for k, v in row.items()
            }
        )
    atomic_write_text(path, buffer.getvalue())


def plot_spread(path: Path, rows: list[dict], settings: list[tuple], provenance: list[str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lines = sorted({s[0] for s in settings}, key=[s[0] for s in settings].index)
    figure, axes = plt.subplots(len(FIGURES), len(lines), figsize=(5.5 * len(lines), 9), squeeze=False, sharey="row")
    targets = {
        "r_best_lag": [(0.97, "one-pass target"), (0.98, "all-passes target")],
        "d2_std_ratio": [(0.93, ""), (1.07, "")],
        "r_lag0": [(0.95, "all-passes target")],
    }
    for column, line in enumerate(lines):
        mine = [s for s in settings if s[0] == line]
        for row_index, name in enumerate(FIGURES):
            ax = axes[row_index][column]
            for x, (_, passes, extent) in enumerate(mine):
                values = [
                    float(r[name])
                    for r in rows
                    if r["status"] == "ok" and (r["line"], r["passes"], r["survey_extent"]) == (line, passes, extent)
                ]
                jitter = np.random.default_rng(x).uniform(-0.15, 0.15, len(values))
                ax.scatter(x + jitter, values, s=8, alpha=0.6, color="C0" if passes == "one" else "C1")
                failed = {
                    r["stretch_from_m"]
                    for r in rows
                    if r["status"] != "ok" and (r["line"], r["passes"], r["survey_extent"]) == (line, passes, extent)
                }
                if failed:
                    ax.annotate(
                        f"{len(failed)} failed",
                        (x, 0.02),
                        xycoords=("data", "axes fraction"),
                        ha="center",
                        fontsize=7,
                        color="r",
                    )
                if values:
                    ax.hlines(
                        [min(values), statistics.median(values), max(values)],
                        x - 0.3,
                        x + 0.3,
                        colors="k",
                        linewidths=[0.8, 1.6, 0.8],
                    )
            for value, _ in targets.get(name, []):
                ax.axhline(value, color="g", linestyle=":", linewidth=0.8)
            ax.set_xticks(
                range(len(mine)), [f"{p}\n{'+' + e + ' m' if e != 'cover' else e}" for _, p, e in mine], fontsize=8
            )
            if column == 0:
                ax.set_ylabel(name)
            if row_index == 0:
                ax.set_title(f"line {line}")
            ax.grid(alpha=0.3)
    figure.suptitle(
        "Calibrated on any stretch: every stretch, run, rail\n(min / median / max in black; issue 16 targets dotted)",
        fontsize=9,
    )
    width = 60 * len(lines)
    figure.text(0.01, 0.005, "\n".join(textwrap.wrap("; ".join(provenance), width)), fontsize=5.5, va="bottom")
    figure.tight_layout(rect=(0, 0.07, 1, 0.95))
    figure.savefig(path, dpi=110)
    plt.close(figure)


def run_cases(cases, lines, extra, guard_m, work, jobs, on_rows) -> None:
    if jobs <= 1:
        for case in cases:
            on_rows(case, run_case(case, lines[case.line], extra, guard_m, work))
        return
    with ProcessPoolExecutor(max_workers=jobs) as pool:  # each case writes only its own folder
        futures = {pool.submit(run_case, case, lines[case.line], extra, guard_m, work): case for case in cases}
        for future in as_completed(futures):
            on_rows(futures[future], future.result())


def time_against_baseline(line: Line, commit: str, extra: list[str], work: Path, repeats: int = 3) -> list[str]:
    # extra: the arguments both releases take (default none: the call as a user types it)
    """Item 6: ``trackcal calibrate``, two rails, one pass,
    whole process, here and at ``commit``; median of ``repeats``."""
    stretch = stretches(11)[2]  # 38150-38306.5 m
    survey = cut_survey(line, stretch[0] - 40.0, stretch[1] + 40.0, work / "speed" / "survey")
    baseline = Path(tempfile.gettempdir()) / f"trackcal-{commit}"
    if not baseline.exists():
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(baseline), commit],
            check=True,
            capture_output=True,
        )
    argv = ["calibrate", str(survey), "--stretch", f"{stretch[0]:g}:{stretch[1]:g}", "--no-progress", *extra]
    code = "import sys; from trackcal.cli import main; sys.exit(main(sys.argv[1:]))"
    environments = {
        "now": dict(os.environ, PYTHONPATH=str(ROOT)),
        # the first release's packages (trackcal, model, calib)
        # ahead of this venv's editable finder, which comes after the path
        commit: dict(os.environ, PYTHONPATH=str(baseline)),
    }
    seconds = {name: [] for name in environments}
    cpu = {name: [] for name in environments}  # user + system of the child: what the load of other work moves least
    for repeat in range(repeats):
        for name, environment in environments.items():  # alternated, so that the machine's load falls on both alike
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            started = time.perf_counter()
            done = subprocess.run(
                [sys.executable, "-c", code, *argv, "--out", str(work / "speed" / f"{name}-{repeat}.yaml")],
                env=environment,
                capture_output=True,
                text=True,
                cwd=str(work),
            )
            seconds[name].append(time.perf_counter() - started)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu[name].append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
            if done.returncode != 0:
                return [f"speed: {name} failed: {(done.stderr or done.stdout).strip().splitlines()[-1:]}"]
            print(
                f"  speed: {name} call {repeat + 1}/{repeats}: "
                f"{seconds[name][-1]:.1f} s wall, {cpu[name][-1]:.1f} s cpu",
                flush=True,
            )
    now, then = statistics.median(seconds["now"]), statistics.median(seconds[commit])
    cpu_now, cpu_then = statistics.median(cpu["now"]), statistics.median(cpu[commit])
    return [
        f"speed (issue 16 item 6): trackcal {shlex.join(argv)} "
        f"(survey {stretch[0] - 40:g}-{stretch[1] + 40:g} m of {line.name}), "
        f"whole process, median of {repeats}: now {now:.2f} s, {commit} {then:.2f} s, ratio {now / then:.2f}x wall "
        f"(target <= 1.0x); cpu (user + system) now {cpu_now:.2f} s, "
        f"{commit} {cpu_then:.2f} s, ratio {cpu_now / cpu_then:.2f}x; "
        f"all calls now {', '.join(f'{s:.1f}' for s in seconds['now'])} s, "
        f"{commit} {', '.join(f'{s:.1f}' for s in seconds[commit])} s"
    ]


def parse_arguments(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--lines", default="independent,sim", help="lines to benchmark, of independent,sim (default both)"
    )
    parser.add_argument(
        "--stretches", type=int, default=11, metavar="N", help="stretches per line, spread 37750-39750 m (default 11)"
    )
    parser.add_argument(
        "--extents",
        default="0,cover,40,120",
        metavar="M,M",
        help="survey beyond the stretch on each side [m]: 0 = the rows whose true milepost lies inside it (the "
        "independent README's rule), 'cover' = those and the nearest row beyond each end (default 0,cover,40,120)",
    )
    parser.add_argument(
        "--passes", default="one,all", help="one (the surveyed pass), all (every run given to calibrate); default both"
    )
    parser.add_argument(
        "--calibrate-args",
        default="--no-identifiability",
        metavar='"ARGS"',
        help='more arguments of trackcal calibrate, in one string, given with "=" since it starts with '
        '"--" (--calibrate-args="--no-identifiability --trials 50"; default "--no-identifiability": the '
        "analysis does not change the parameters; --calibrate-args= keeps it)",
    )
    parser.add_argument("--seed", type=int, default=16, help="seed of the simulated campaign (default 16)")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "bench-any-stretch", help="output folder")
    parser.add_argument(
        "--quick", action="store_true", help="smoke setting: 2 stretches, extents 0,40, one pass, no speed check"
    )
    parser.add_argument("--no-speed", action="store_true", help="skip the timing against the first release (item 6)")
    parser.add_argument("--speed-only", action="store_true", help="only the timing against the first release")
    parser.add_argument(
        "--speed-args",
        default="",
        metavar='"ARGS"',
        help='more arguments of the timed calibrate call, for both releases, with "=" '
        '(--speed-args="--no-identifiability"; default none)',
    )
    parser.add_argument(
        "--summarise",
        type=Path,
        default=None,
        metavar="CSV",
        help="only print the table and draw the figure of an any-stretch.csv (also a partial one)",
    )
    parser.add_argument("--baseline-commit", default="cd618b5", help="the first release's commit (default cd618b5)")
    args = parser.parse_args(argv)
    if args.quick:
        args.stretches, args.extents, args.passes, args.no_speed = 2, "cover,40", "one", True
    args.lines = [x.strip() for x in args.lines.split(",") if x.strip()]
    args.extents = [x.strip() for x in args.extents.split(",") if x.strip()]
    try:
        [float(x) for x in args.extents if x != "cover"]
    except ValueError:
        parser.error(f"--extents {','.join(args.extents)}: numbers [m] or 'cover'")
    args.passes = [x.strip() for x in args.passes.split(",") if x.strip()]
    unknown = [x for x in args.lines if x not in ("independent", "sim")] + [
        x for x in args.passes if x not in ("one", "all")
    ]
    if unknown or args.stretches < 1 or args.jobs < 1 or not args.extents:
        parser.error(f"bad --lines/--passes/--stretches/--jobs/--extents ({', '.join(unknown) or 'a count below 1'})")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_arguments(argv)
    if args.summarise is not None:
        return summarise(args.summarise)
    started = time.perf_counter()
    work = args.out.resolve()  # absolute: the timed calls run in another working folder
    work.mkdir(parents=True, exist_ok=True)
    extra = shlex.split(args.calibrate_args)
    commit = git_commit()
    guard_m = max(float(x) if x != "cover" else 0.0 for x in args.extents)
    provenance = [
        f"made by benchmarks/bench_any_stretch.py {shlex.join(argv if argv is not None else sys.argv[1:])}",
        f"git commit {commit}",
        f"seed {args.seed} (simulated campaign)",
        f"started {time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())}",
        f"calibrate extra arguments: {shlex.join(extra) or '(none)'}",
        f"scored: every run without a survey, both rails, "
        f"{SCORE_WINDOW_M[0]:g}-{SCORE_WINDOW_M[1]:g} m less the stretch "
        f"+-{guard_m:g} m; D1+D2 3-70 m, D2 25-70 m; best lag one per run (both rails) over +-{MAX_LAG_M:g} m",
    ]
    for line in provenance:
        print(line)
    lines = {}
    if "independent" in args.lines:
        lines["independent"] = independent_line()
    if "sim" in args.lines and not args.speed_only:  # the timing uses the independent line alone
        print(f"simulating the campaign (seed {args.seed}) ...", flush=True)
        lines["sim"] = simulated_line(args.seed, work)
        print(
            f"  done in {time.perf_counter() - started:.0f} s: "
            f"{', '.join(p.parent.name for p in (lines['sim'].surveyed_run, *lines['sim'].other_runs))}"
        )
    output = []
    if not args.speed_only:
        output += sweep(args, lines, extra, guard_m, work, provenance, started)
    if not args.no_speed or args.speed_only:
        line = lines.get("independent") or independent_line()
        print(f"timing calibrate against {args.baseline_commit} ...", flush=True)
        output += time_against_baseline(line, args.baseline_commit, shlex.split(args.speed_args), work)
        print(output[-1])
    from trackcal.io.atomic import atomic_write_text

    atomic_write_text(
        work / "any-stretch.txt", "\n".join(f"# {p}" for p in provenance) + "\n" + "\n".join(output) + "\n"
    )
    print(f"wall time {time.perf_counter() - started:.0f} s; wrote {work / 'any-stretch.txt'}")
    return 0


def extent_order(extent: str) -> float:
    return 0.5 if extent == "cover" else float(extent)


def summarise(path: Path) -> int:
    """The table and the figure of a CSV this benchmark wrote (a partial one too): PNG beside it."""
    text = path.read_text(encoding="utf-8").splitlines()
    provenance = [line[2:] for line in text if line.startswith("# ")]
    rows = list(csv.DictReader(line for line in text if not line.startswith("#")))
    settings = sorted(
        {(r["line"], r["passes"], r["survey_extent"]) for r in rows},
        key=lambda s: ([r["line"] for r in rows].index(s[0]), s[1] != "one", extent_order(s[2])),
    )
    for line in provenance:
        print(line)
    print("\n".join(summary_lines(rows, settings) + paired_lines(rows, settings) + per_run_lines(rows, settings)))
    stretches_done = {(r["line"], r["stretch_from_m"]) for r in rows}
    print(
        "stretches with a result per line: "
        + ", ".join(
            f"{name} {sum(1 for s in stretches_done if s[0] == name)}"
            for name in dict.fromkeys(r["line"] for r in rows)
        )
    )
    plot_spread(path.with_suffix(".png"), rows, settings, provenance + [f"summarised from {path.name}"])
    print(f"wrote {path.with_suffix('.png')}")
    return 0


def sweep(args, lines, extra, guard_m, work, provenance, started) -> list[str]:
    stretch_list = stretches(args.stretches)
    cases = []
    for index in van_der_corput_order(len(stretch_list)):
        stretch = stretch_list[index]
        for name, line in lines.items():
            for passes in args.passes:
                for extent in args.extents:
                    folder = work / "surveys" / f"{name}-{stretch[0]:.0f}-e{extent}"
                    beyond = 0.0 if extent == "cover" else float(extent)
                    survey = cut_survey(line, stretch[0] - beyond, stretch[1] + beyond, folder, cover=extent == "cover")
                    cases.append(Case(name, stretch, extent, passes, survey))
    settings = [(name, passes, extent) for name in lines for passes in args.passes for extent in args.extents]
    print(
        f"{len(cases)} calibrations: {len(lines)} line(s) "
        f"x {len(stretch_list)} stretches x {len(args.passes)} pass setting(s) "
        f"x {len(args.extents)} extent(s), {args.jobs} job(s)",
        flush=True,
    )
    rows: list[dict] = []
    csv_path = work / "any-stretch.csv"

    def on_rows(case, new_rows):
        rows.extend(new_rows)
        ok = [r for r in new_rows if r["status"] == "ok"]
        text = (
            f"r best {min(r['r_best_lag'] for r in ok):.3f}, D2 ratio {min(r['d2_std_ratio'] for r in ok):.2f}-"
            f"{max(r['d2_std_ratio'] for r in ok):.2f}, r lag 0 {min(r['r_lag0'] for r in ok):.3f}"
            if ok
            else new_rows[0]["error"]
        )
        done = len({(r["line"], r["stretch_from_m"], r["survey_extent"], r["passes"]) for r in rows})
        print(
            f"[{done}/{len(cases)} {time.perf_counter() - started:5.0f} s] "
            f"{case.line} {case.stretch_m[0]:g}:{case.stretch_m[1]:g} "
            f"survey {case.extent} {case.passes}: calibrate {new_rows[0]['calibration_s']:.1f} s; {text}",
            flush=True,
        )
        write_csv(csv_path, rows, provenance + ["partial: the run is not finished"])

    run_cases(cases, lines, extra, guard_m, work, args.jobs, on_rows)
    write_csv(csv_path, rows, provenance)
    table = summary_lines(rows, settings) + paired_lines(rows, settings) + per_run_lines(rows, settings)
    print("\n" + "\n".join(table))
    failures = sorted(
        {
            (r["line"], r["stretch_from_m"], r["survey_extent"], r["passes"], r["status"], str(r["error"]))
            for r in rows
            if r["status"] != "ok"
        }
    )
    notes = [f"failed: {f[0]} {f[1]:g} survey {f[2]} {f[3]}: {f[4]}: {f[5]}" for f in failures]
    for note in notes:
        print(note)
    plot_spread(work / "any-stretch.png", rows, settings, provenance)
    print(f"wrote {csv_path}, {work / 'any-stretch.png'}")
    return table + notes


if __name__ == "__main__":
    sys.exit(main())
