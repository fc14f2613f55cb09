"""Line maps made from a known track, for the line view's tests and benchmark.

A :class:`trackcal.linemap.snapshot.MapSnapshot` is built here without the
store: a random two-rail track from a published irregularity spectrum
(:func:`trackcal.model.irregularity.two_rail_profiles`, German low
disturbance, 1-150 m) plus a few cosine dips, and runs that see it through a
smooth position error, a slow degradation in time and measurement noise. The
fused profile is the mean of the runs, its uncertainty their standard error;
the defects are found on the fused profile and on every run by
:func:`trackcal.model.defects.find_defects` (NRV 7-3-5.5); the per-200 m
standard deviations are those of the D1 band of each run. Everything comes
from one seed.
"""

from __future__ import annotations

from datetime import datetime, timedelta, timezone

import numpy as np

from trackcal.linemap.snapshot import FusedRail, MapDefect, MapSnapshot, RunRecord, TrendRow
from trackcal.model.bands import EN13848_BANDS, bandpass
from trackcal.model.defects import NrvLimits, find_defects
from trackcal.model.irregularity import cosine_dip, two_rail_profiles
from trackcal.model.rails import RAILS


# NRV 7-3-5.5 (differences 25 mm, variations 8 / 6 mm over 3 m): the defaults of NrvLimits.
NRV = NrvLimits()


def synthetic_snapshot(
    *,
    start_m: float = 37642.0,
    length_m: float = 2396.0,
    run_count: int = 7,
    spacing_m: float = 0.25,
    dip_count: int = 6,
    trolley_m: tuple[float, float] | None = (37800.0, 37956.5),
    seed: int = 0,
) -> MapSnapshot:
    """A map of ``run_count`` runs over ``length_m`` of a known track.

    The defaults are the size of the default line (37+642 to 40+038, 0.25 m,
    seven runs: the calibration run and six others); ``length_m=30000,
    run_count=20`` is the long-line case of the benchmark.
    """
    rng = np.random.default_rng(seed)
    milepost = start_m + spacing_m * np.arange(int(round(length_m / spacing_m)) + 1)
    n = milepost.size
    left, right = two_rail_profiles("german_low", n, spacing_m, 1.0, 150.0, 0.6, rng)
    truth = {"left": left * 1e3, "right": right * 1e3}
    dips = np.sort(rng.uniform(milepost[0] + 50, milepost[-1] - 50, size=dip_count))
    for centre in dips:
        rail = RAILS[int(rng.integers(2))]
        truth[rail] = truth[rail] + 1e3 * cosine_dip(
            milepost, float(centre), float(rng.uniform(6, 14)), float(rng.uniform(0.009, 0.016))
        )

    first = datetime(2025, 1, 6, 8, 0, tzinfo=timezone.utc)
    runs, profiles, corrections = [], {}, {}
    for index in range(run_count):
        run_id = f"run-{index + 1:02d}"
        when = first + timedelta(days=int(index * 730 / max(run_count - 1, 1)), hours=int(rng.integers(0, 10)))
        # most runs cover the whole line, every third starts late or ends early
        lo, hi = 0, n
        if index % 3 == 2:
            lo = int(rng.integers(0, n // 4))
            hi = int(n - rng.integers(0, n // 4))
        years = index * 2.0 / max(run_count - 1, 1)
        # a smooth correction along the run: a bias plus a slow wander [m]
        phase = rng.uniform(0, 2 * np.pi, size=2)
        correction = (
            rng.normal(0, 0.6)
            + 0.3 * np.sin(2 * np.pi * milepost / 700.0 + phase[0])
            + 0.15 * np.sin(2 * np.pi * milepost / 230.0 + phase[1])
        )
        correction[:lo] = np.nan
        correction[hi:] = np.nan
        residual = 0.05 * np.sin(2 * np.pi * milepost / 300.0 + phase[0])  # what registration leaves
        rails = {}
        for rail in RAILS:
            seen = np.interp(milepost + residual, milepost, truth[rail]) * (1.0 + 0.08 * years)
            seen = seen + rng.normal(0.0, 0.25, size=n)
            seen[:lo] = np.nan
            seen[hi:] = np.nan
            rails[rail] = seen
        profiles[run_id] = rails
        corrections[run_id] = correction
        direction = "increasing" if index % 2 == 0 else "decreasing"
        runs.append(
            RunRecord(
                run_id=run_id,
                name=f"line 1 pass {index + 1}",
                started_utc=when.isoformat().replace("+00:00", "Z"),
                vehicle="tram 4101",
                parameter_file_sha256="ab12" * 16 if index < run_count - 2 else "cd34" * 16,
                direction=direction,
                speed_min_km_per_h=float(rng.uniform(30, 45)),
                speed_max_km_per_h=float(rng.uniform(55, 80)),
                milepost_start_m=float(milepost[lo]),
                milepost_end_m=float(milepost[hi - 1]),
                status="anchored" if index == 0 else "registered",
                correlation=float(rng.uniform(0.95, 0.995)),
                correction_rms_m=float(np.sqrt(np.nanmean(correction**2))),
            )
        )

    fused = {}
    for rail in RAILS:
        stack = np.vstack([profiles[r.run_id][rail] for r in runs])
        count = np.sum(np.isfinite(stack), axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.nansum(stack, axis=0) / count
            spread = np.sqrt(np.nansum((stack - mean) ** 2, axis=0) / np.maximum(count - 1, 1))
            sd = spread / np.sqrt(count)
        mean[count == 0] = np.nan
        sd[count < 2] = np.nan
        fused[rail] = FusedRail(
            z_mm=mean,
            sd_mm=sd,
            n_runs=count.astype(int),
            absolute_error_m=np.where(count > 0, 1.0 / np.sqrt(np.maximum(count, 1)), np.nan),
        )

    trolley = {}
    if trolley_m is not None:
        inside = (milepost >= trolley_m[0]) & (milepost <= trolley_m[1])
        trolley = {rail: np.where(inside, truth[rail], np.nan) for rail in RAILS}

    defects = []
    for rail in RAILS:
        defects += [_map_defect(d, None) for d in _finite_defects(milepost, fused[rail].z_mm, rail)]
        for record in runs:
            defects += [
                _map_defect(d, record.run_id) for d in _finite_defects(milepost, profiles[record.run_id][rail], rail)
            ]

    trend = _trend_rows(milepost, spacing_m, profiles, runs)

    return MapSnapshot(
        line="alicante-l1 (synthetic)",
        milepost_m=milepost,
        runs=tuple(runs),
        run_profiles=profiles,
        corrections_m=corrections,
        fused=fused,
        trolley=trolley,
        defects=tuple(defects),
        trend=tuple(trend),
        frame={
            "anchor": "trolley 37800-37956.5" if trolley_m else "GPS of all runs",
            "absolute_error_rms_m": round(1.0 / np.sqrt(run_count), 3),
        },
        parameter_files={"ab12" * 16: "parameters-sensor.yaml", "cd34" * 16: "parameters-sensor-2026.yaml"},
    )


def _trend_rows(milepost, spacing_m, profiles, runs) -> list[TrendRow]:
    """EN 13848-6 style: the standard deviation of the D1 band per 200 m segment, per run and rail."""
    trend = []
    for record in runs:
        for rail in RAILS:
            z = profiles[record.run_id][rail]
            covered = np.flatnonzero(np.isfinite(z))
            d1 = bandpass(z[covered], spacing_m, EN13848_BANDS["D1"])
            segment = np.floor((milepost[covered] - milepost[0]) / 200.0).astype(int)
            for number in np.unique(segment):
                inside = segment == number
                if inside.sum() < 0.5 * 200.0 / spacing_m:
                    continue
                trend.append(
                    TrendRow(
                        run_id=record.run_id,
                        started_utc=record.started_utc,
                        rail=rail,
                        segment_start_m=float(milepost[0] + 200.0 * number),
                        segment_end_m=float(min(milepost[0] + 200.0 * (number + 1), milepost[-1])),
                        sd_mm=float(d1[inside].std()),
                    )
                )
    return trend


def processed_default_line_snapshot() -> MapSnapshot:
    """A one-run map of the default line from its shipped run, processed for real.

    The run (data/lines/alicante-l1/run) goes through
    :func:`trackcal.workflows.process.process_run` with the paper's Table 2
    and Table 3 (no calibration: this is about the page, not the profile);
    it enters on its GPS positions (no correction: zero), the fused profile
    is that run (no spread to estimate: the uncertainty is NaN), the trolley
    survey is put on the grid where it was surveyed, and the defects are
    those the processing found, on the run and on the fused profile.
    """
    import hashlib

    from trackcal.io.run_reader import read_run
    from trackcal.io.shipped import LINES_DIR
    from trackcal.workflows.process import ProcessingOptions, process_run, resolve_parameters

    folder = LINES_DIR / "alicante-l1" / "run"
    run = read_run(folder, require_trolley=True)
    parameters = resolve_parameters(run, None)
    result = process_run(run, parameters, ProcessingOptions())
    milepost = np.asarray(result.milepost_m, dtype=float)
    spacing = float(np.median(np.diff(milepost)))
    profiles = {"run-01": {rail: np.asarray(result.z_mm[rail], dtype=float) for rail in RAILS}}
    speed = result.positions.speed_m_per_s[result.positions.moving] * 3.6
    covered = np.flatnonzero(np.isfinite(profiles["run-01"]["left"]))
    sha = hashlib.sha256(str(parameters.provenance).encode()).hexdigest()
    record = RunRecord(
        run_id="run-01",
        name=run.metadata.name,
        started_utc=None,
        vehicle="default line vehicle",
        parameter_file_sha256=sha,
        direction="increasing",
        speed_min_km_per_h=float(speed.min()),
        speed_max_km_per_h=float(speed.max()),
        milepost_start_m=float(milepost[covered[0]]),
        milepost_end_m=float(milepost[covered[-1]]),
        status="gps",
        correlation=float("nan"),
        correction_rms_m=0.0,
    )
    survey = run.trolley
    trolley = {}
    if survey is not None and survey.milepost_m is not None:
        order = np.argsort(survey.milepost_m)
        at = np.asarray(survey.milepost_m)[order]
        inside = (milepost >= at[0]) & (milepost <= at[-1])
        for rail, column in (("left", survey.z_left_mm), ("right", survey.z_right_mm)):
            trolley[rail] = np.where(inside, np.interp(milepost, at, np.asarray(column)[order]), np.nan)
    fused = {
        rail: FusedRail(
            z_mm=profiles["run-01"][rail],
            sd_mm=np.full(milepost.size, np.nan),
            n_runs=np.isfinite(profiles["run-01"][rail]).astype(int),
            absolute_error_m=np.full(milepost.size, np.nan),
        )
        for rail in RAILS
    }
    defects = [_map_defect(d, "run-01") for d in result.defects] + [_map_defect(d, None) for d in result.defects]
    return MapSnapshot(
        line="alicante-l1",
        milepost_m=milepost,
        runs=(record,),
        run_profiles=profiles,
        corrections_m={"run-01": np.where(np.isfinite(profiles["run-01"]["left"]), 0.0, np.nan)},
        fused=fused,
        trolley=trolley,
        defects=tuple(defects),
        trend=tuple(_trend_rows(milepost, spacing, profiles, [record])),
        frame={"anchor": "GPS of one run (no registration)"},
        parameter_files={sha: result.parameter_source},
    )


def _finite_defects(milepost: np.ndarray, z: np.ndarray, rail: str):
    covered = np.flatnonzero(np.isfinite(z))
    if covered.size < 16:
        return []
    return find_defects(milepost[covered[0] : covered[-1] + 1], z[covered[0] : covered[-1] + 1], rail, NRV, 70.0)


def _map_defect(defect, run_id: str | None) -> MapDefect:
    return MapDefect(
        rail=defect.rail,
        kind=defect.kind,
        start_m=defect.start_m,
        end_m=defect.end_m,
        peak_milepost_m=defect.peak_milepost_m,
        value_mm=defect.value_mm,
        limit_mm=defect.limit_mm,
        run_id=run_id,
    )
