"""A fleet: many run folders (days x vehicles) processed independently, on local processes or Dask.

:func:`process_fleet` processes each run folder into ``DIR/<run-name>/``
(a day of service with :func:`trackcal.workflows.day.process_day`, a single
run with :func:`trackcal.workflows.process.process_run`), in worker
processes (:func:`trackcal.sweep.executor.run_in_pool`, the sweep's pool with its thread limits and
driver-watch; or :func:`~trackcal.sweep.executor.run_on_dask` with ``scheduler``), and writes
``DIR/fleet-summary.csv``. A run is done when ``DIR/<run-name>/DONE`` exists:
it is written atomically after every other output, so a fleet job killed
and run again skips what is done and redoes what is not. A run folder that
cannot be processed is reported in the summary and skipped; the others go
on.
"""

from __future__ import annotations

import json
import re
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from tqdm import tqdm

from trackcal.errors import TrackcalError
from trackcal.io.atomic import atomic_write_text
from trackcal.io.csv_table import csv_text
from trackcal.io.text import read_json
from trackcal.io.run_reader import read_metadata, read_run
from trackcal.linemap.store import add_run
from trackcal.model.chain_types import ChainOptions
from trackcal.positioning.registration import RegistrationRejected
from trackcal.sweep.executor import run_in_pool, run_on_dask
from trackcal.workflows.day import DayOptions, is_day_run, process_day
from trackcal.workflows.process import ProcessingOptions, process_run, resolve_parameters, write_outputs

__all__ = ["FleetResult", "process_fleet", "process_fleet_member", "run_names", "DONE", "SUMMARY_COLUMNS"]

DONE = "DONE"
SUMMARY_COLUMNS = (
    "run",
    "folder",
    "status",
    "kind",
    "passes",
    "complete",
    "partial",
    "skipped",
    "km",
    "wall_time_s",
    "message",
)


@dataclass
class FleetResult:
    rows: list[dict[str, Any]]
    summary_path: Path | None

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [row for row in self.rows if row["status"] == "failed"]


def run_names(runs: Sequence[str | Path]) -> list[str]:
    """An output folder name per run: run.yaml's ``name``
    (the folder's name if unreadable), made safe and unique in order."""
    names: list[str] = []
    seen: dict[str, int] = {}
    for run in runs:
        folder = Path(run)
        folder = folder.parent if folder.is_file() else folder
        try:
            name = read_metadata(folder / "run.yaml").name
        except Exception:  # noqa: BLE001 - a broken run is reported when processed; it still needs a name
            name = folder.name
        safe = re.sub(r"[^A-Za-z0-9._-]+", "-", name).strip("-.") or "run"
        count = seen.get(safe, 0) + 1
        seen[safe] = count
        names.append(safe if count == 1 else f"{safe}-{count}")
    return names


def process_fleet_member(job: dict[str, Any]) -> dict[str, Any]:
    """Process one run folder into ``job['out']`` and write its DONE marker last (runs in a worker).

    ``job``: ``run``, ``out``, ``name``, ``params`` (path or None),
    ``options`` (keyword arguments of ProcessingOptions), ``chain`` (of
    ChainOptions), ``day`` (of DayOptions), ``force_day``, ``map`` (a line
    map path or None).
    """
    started = time.perf_counter()
    out = Path(job["out"])
    row: dict[str, Any] = {
        "run": job["name"],
        "folder": str(job["run"]),
        "status": "failed",
        "kind": "",
        "passes": 0,
        "complete": 0,
        "partial": 0,
        "skipped": 0,
        "km": 0.0,
        "wall_time_s": 0.0,
        "message": "",
    }
    if (out / DONE).is_file():
        done = read_json(out / DONE)
        return {**row, **done, "status": "done before", "wall_time_s": 0.0}
    try:
        summary = _process_one(job)
        row.update(summary)
        row["status"] = "ok"
        row["wall_time_s"] = round(time.perf_counter() - started, 3)
        atomic_write_text(
            out / DONE, json.dumps({k: row[k] for k in SUMMARY_COLUMNS if k not in ("status", "wall_time_s")}) + "\n"
        )
    except (TrackcalError, ValueError, OSError) as error:
        row["message"] = str(error)
        row["wall_time_s"] = round(time.perf_counter() - started, 3)
    return row


def _process_one(job: dict[str, Any]) -> dict[str, Any]:
    parameters = resolve_parameters(None, job.get("params"))
    chain = ChainOptions(**{"smoothing_width_rad_per_m": parameters.smoothing_width_rad_per_m, **job.get("chain", {})})
    options = ProcessingOptions(chain=chain, **job.get("options", {}))
    if job.get("force_day") or is_day_run(job["run"]):
        map_path = Path(job["map"]) if job.get("map") else None
        params = Path(job["params"]) if job.get("params") else None
        day = process_day(
            job["run"],
            parameters,
            DayOptions(processing=options, map_path=map_path, parameter_file=params, **job.get("day", {})),
            job["out"],
        )
        summary = day.summary()
        return {
            "kind": "day",
            "passes": summary["passes"],
            "complete": summary["complete"],
            "partial": summary["partial"],
            "skipped": summary["skipped"],
            "km": summary["km_processed"],
            "message": "; ".join(summary["events"])[:300],
        }
    run = read_run(job["run"])
    result = process_run(run, parameters, options)
    write_outputs(result, run, job["out"])
    if job.get("map"):
        try:
            add_run(job["map"], result, run, parameter_file=job.get("params"))
        except RegistrationRejected as error:
            if getattr(error, "reason", None) != "duplicate":  # a resumed fleet finds its own earlier add
                raise
    length = float(abs(result.milepost_m[-1] - result.milepost_m[0])) if result.milepost_m.size else 0.0
    return {"kind": "single", "passes": 1, "complete": 1, "km": round(length / 1000.0, 4), "message": ""}


def _clean_staging(out_dir: Path) -> None:
    """Remove staging folders that a killed fleet left behind (``.<name>.*.tmp``, made by atomic_output_dir)."""
    if not out_dir.is_dir():
        return
    for entry in out_dir.iterdir():
        if entry.is_dir() and entry.name.startswith(".") and entry.name.endswith(".tmp"):
            shutil.rmtree(entry, ignore_errors=True)


def process_fleet(
    runs: Sequence[str | Path],
    out_dir: str | Path,
    *,
    jobs: int = 1,
    scheduler: str | None = None,
    params: str | Path | None = None,
    options: dict[str, Any] | None = None,
    chain: dict[str, Any] | None = None,
    day: dict[str, Any] | None = None,
    force_day: bool = False,
    map_path: str | Path | None = None,
    progress: bool = True,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> FleetResult:
    """Process every run folder into ``out_dir/<run-name>/``; write ``out_dir/fleet-summary.csv``.

    Parameters
    ----------
    runs
        Run folders.
    jobs
        Worker processes (1: in this process, no pool).
    scheduler
        A Dask scheduler address, or ``local`` / ``local:N`` for a
        LocalCluster; None: local processes.
    params, options, chain, day, force_day
        What each run is processed with (see :func:`process_fleet_member`).
    map_path
        A line map: every processed run (every pass of a day) is registered
        and added to it; the store makes each add one transaction, so that
        workers adding at once lose none.

    Returns
    -------
    FleetResult
        One row per run, in the order given.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    _clean_staging(out_dir)
    names = run_names(runs)
    job_list = [
        {
            "run": str(Path(run)),
            "out": str(out_dir / name),
            "name": name,
            "params": None if params is None else str(params),
            "options": dict(options or {}),
            "chain": dict(chain or {}),
            "day": dict(day or {}),
            "force_day": force_day,
            "map": None if map_path is None else str(map_path),
        }
        for run, name in zip(runs, names)
    ]
    rows: dict[str, dict[str, Any]] = {}
    bar = None
    if progress:
        bar = tqdm(total=len(job_list), unit="run", desc="fleet")

    def finished(row: dict[str, Any]) -> None:
        rows[row["run"]] = row
        if on_row is not None:
            on_row(row)
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"{row['run']}: {row['status']}")

    todo = []
    for job in job_list:
        if (Path(job["out"]) / DONE).is_file():
            finished(process_fleet_member(job))  # reads the marker only
        else:
            todo.append(job)
    try:
        if scheduler is not None:
            run_on_dask(
                process_fleet_member,
                todo,
                scheduler,
                jobs,
                finished,
                _failed_run,
                key=lambda job: f"trackcal-fleet-{job['name']}",
            )
        elif jobs <= 1 or len(todo) <= 1:
            for job in todo:
                finished(process_fleet_member(job))
        else:
            run_in_pool(
                process_fleet_member,
                todo,
                jobs,
                finished,
                _failed_run,
                preload=("trackcal.sweep.fleet", "trackcal.workflows.day"),
                what="fleet",
            )
    finally:
        if bar is not None:
            bar.close()
    ordered = [
        rows.get(job["name"]) or {"run": job["name"], "folder": job["run"], "status": "failed", "message": "not run"}
        for job in job_list
    ]
    summary_path = write_fleet_summary(ordered, out_dir)
    return FleetResult(ordered, summary_path)


def write_fleet_summary(rows: list[dict[str, Any]], out_dir: Path) -> Path:
    """fleet-summary.csv: one row per run (SUMMARY_COLUMNS), written atomically."""
    # each cell as csv.DictWriter spelt it: str() of the value, None empty
    columns = [["" if row.get(k) is None else str(row[k]) for row in rows] for k in SUMMARY_COLUMNS]
    return atomic_write_text(out_dir / "fleet-summary.csv", csv_text(SUMMARY_COLUMNS, columns))


def summary_table_text(rows: list[dict[str, Any]]) -> str:
    """The fleet summary as an aligned text table."""
    columns = ("run", "status", "kind", "passes", "complete", "partial", "skipped", "km", "wall_time_s")
    cells = [[str(row.get(c, "")) for c in columns] for row in rows]
    widths = [max([len(c)] + [len(r[i]) for r in cells]) for i, c in enumerate(columns)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(columns, widths))]
    lines += ["  ".join(v.ljust(w) for v, w in zip(r, widths)) for r in cells]
    for row in rows:
        if row.get("status") == "failed":
            lines.append(f"failed: {row['run']}: {row.get('message', '')}")
    return "\n".join(lines)


def _failed_run(job: dict[str, Any], message: str) -> dict[str, Any]:
    """The summary row of a run whose worker died or raised."""
    return {"run": job["name"], "folder": job["run"], "status": "failed", "message": message}
