"""Defect tracks: one defect followed through the runs of a line map, its growth and when it reaches each limit.

Pure functions on arrays (no file I/O); the store (:mod:`trackcal.linemap.store`)
feeds them the runs of a snapshot, the commands write what they return.

Matching
--------
Every defect a run shows (NRV 7-3-5.5 ``difference`` and ``variation``,
EN 13848-5 ``level_d1``) is tied to the feature that causes it: the largest
``|D1 level|`` (3-25 m) of that run within :data:`ANCHOR_REACH_M` of its peak
(both flanks of one dip tie to its trough; a crest beside a trough ties to
the trough, which is larger). Defects of one rail and kind are one track where
their anchors lie within ``max(MIN_TOLERANCE_M, 2 sqrt(sd_a^2 + sd_b^2))``
(``sd``: the registration's standard deviation of each run's position there)
and their D1 shapes over +-:data:`SHAPE_HALF_WIDTH_M` correlate by at least
:data:`MIN_SHAPE_CORRELATION`.

One value per run
-----------------
Beside it, every track has the *depth* of its feature per run: the D1 level's
extremum of the feature's sign within the same reach of its anchor, with a
growth of its own (``depth_growth``); the EN 13848-5 limits, which are limits
of ``|D1 level|``, are forecast on it for the NRV kinds.

A track has one sign, that of the larger sum of ``|value|`` of its defects by
sign (a dip: negative), and one place (the median peak of its defects of that
sign). Every run that covers the place gets a value, whether or not it
exceeded the limit there (a narrow miss keeps the track going): the extremum
of that sign of the defect's signal (``z`` for a difference, the 3 m variation
for a variation, the D1 level for ``level_d1``) within
``max(MIN_TOLERANCE_M, 2 sd)`` of the place.

Growth and forecast
-------------------
The magnitude ``sign * value`` is fitted against the date of the run (years)
by a straight line with Huber weights (``k = 1.345`` MAD-scaled residuals,
iterated): the growth rate [mm/year] and its standard error
``s / sqrt(sum w (t - t_w)^2)``. Runs without a date are left out of the fit
(and named). The date at which a limit ``L`` is reached is where the line
crosses it; its range is where the 95 % band of the line
(``+-1.96 sqrt(var(a) + (t - t_w)^2 var(b))``) crosses it (open-ended where
the growth is not significant at that level).
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from trackcal.linemap.snapshot import DefectTrack, Growth, LimitForecast
from trackcal.model.bands import EN13848_BANDS
from trackcal.model.defects import LevelLimits, NrvLimits, find_level_defects, variation
from trackcal.model.masks import true_runs
from trackcal.positioning.registration import bandpass_finite

__all__ = [
    "TrackRun",
    "follow_defects",
    "robust_growth",
    "forecast_limit",
    "parse_utc",
    "level_defects",
    "limits_by_kind",
    "urgency_key",
    "by_urgency",
    "ANCHOR_REACH_M",
    "MIN_TOLERANCE_M",
    "SHAPE_HALF_WIDTH_M",
    "MIN_SHAPE_CORRELATION",
]

ANCHOR_REACH_M = 8.0
MIN_TOLERANCE_M = 3.0
SHAPE_HALF_WIDTH_M = 12.0
MIN_SHAPE_CORRELATION = 0.5
HUBER_K = 1.345
Z_95 = 1.959964
SECONDS_PER_YEAR = 365.25 * 86400.0


@dataclass(frozen=True)
class TrackRun:
    """What tracking needs of one run: its profiles in the map's absolute frame and the defects found on them.

    Attributes
    ----------
    run_id
        Identifier in the map.
    started_utc
        ISO 8601 start of the run, or None (left out of the time fit).
    z_mm
        ``rail -> profile [mm]`` on the map grid (NaN where the run has none).
    defects
        Defects of the run (objects with ``rail``, ``kind``, ``peak_milepost_m``, ``value_mm``).
    position_sd_m
        Standard deviation of the run's position on the grid [m] (NaN or None: unknown, 0 is used).
    variation_base_m
        Base of the NRV variation [m].
    """

    run_id: str
    started_utc: str | None
    z_mm: dict[str, np.ndarray]
    defects: Sequence[object]
    position_sd_m: np.ndarray | None = None
    variation_base_m: float = 3.0


def parse_utc(text: str | None) -> float | None:
    """Decimal years since 1970 of an ISO 8601 time (``Z`` or an offset; naive: UTC); None where absent or unreadable.

    Parameters
    ----------
    text : str or None
        The time, e.g. ``"2026-03-14T07:12:00Z"``.

    Returns
    -------
    float or None
        Seconds since 1970-01-01 UTC over 365.25 days [year].
    """
    if not text:
        return None
    try:
        moment = dt.datetime.fromisoformat(str(text).replace("Z", "+00:00"))
    except ValueError:
        return None
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=dt.timezone.utc)
    return moment.timestamp() / SECONDS_PER_YEAR


def _utc(years: float) -> str | None:
    if not np.isfinite(years) or abs(years) > 5000:
        return None
    moment = dt.datetime.fromtimestamp(years * SECONDS_PER_YEAR, tz=dt.timezone.utc)
    return moment.strftime("%Y-%m-%dT%H:%M:%SZ")


def robust_growth(years: np.ndarray, values: np.ndarray, *, iterations: int = 50) -> Growth:
    """Huber-weighted straight line of ``values`` against ``years`` (module notes).

    Parameters
    ----------
    years : numpy.ndarray
        (n,) dates [decimal year] (:func:`parse_utc`); non-finite pairs are left out.
    values : numpy.ndarray
        (n,) magnitudes, any unit ([mm] for a defect).
    iterations : int
        Most reweighting iterations (from the Theil-Sen start).

    Returns
    -------
    Growth
        Rate [unit/year] and its standard error, the value at the weighted mean date and its standard error,
        and the points used; NaN where fewer than two distinct dates remain.
    """
    t = np.asarray(years, float)
    y = np.asarray(values, float)
    keep = np.isfinite(t) & np.isfinite(y)
    t, y = t[keep], y[keep]
    n = t.size
    nan = float("nan")
    if n < 2 or np.ptp(t) <= 0:
        centre = float(np.mean(y)) if n else nan
        return Growth(nan, nan, float(np.mean(t)) if n else nan, centre, nan, n)
    w = np.ones(n)
    # start from the Theil-Sen line (median of the pairwise slopes): a run far off does not steer the first weights
    i, j = np.triu_indices(n, 1)
    distinct = t[j] != t[i]
    slope = float(np.median((y[j] - y[i])[distinct] / (t[j] - t[i])[distinct]))
    residual = y - np.median(y - slope * t) - slope * t
    for _ in range(iterations):
        if n <= 2:
            break
        scale = 1.4826 * np.median(np.abs(residual - np.median(residual)))
        if not scale > 0:
            break
        u = np.abs(residual) / (HUBER_K * scale)
        updated = np.where(u <= 1.0, 1.0, 1.0 / np.maximum(u, 1e-12))
        converged = np.allclose(updated, w, rtol=0, atol=1e-10)
        w = updated
        t_w = np.sum(w * t) / np.sum(w)
        slope = np.sum(w * (t - t_w) * y) / np.sum(w * (t - t_w) ** 2)
        residual = y - np.sum(w * y) / np.sum(w) - slope * (t - t_w)
        if converged:
            break
    t_w = np.sum(w * t) / np.sum(w)
    sxx = np.sum(w * (t - t_w) ** 2)
    slope = float(np.sum(w * (t - t_w) * y) / sxx)
    centre = float(np.sum(w * y) / np.sum(w))
    residual = y - centre - slope * (t - t_w)
    if n > 2:
        s2 = float(np.sum(w * residual**2) / (n - 2))
        slope_sd = float(np.sqrt(s2 / sxx))
        centre_sd = float(np.sqrt(s2 / np.sum(w)))
    else:
        slope_sd = centre_sd = nan
    return Growth(slope, slope_sd, float(t_w), centre, centre_sd, n)


def forecast_limit(growth: Growth, limit: float, latest_value: float, name: str = "") -> LimitForecast:
    """When the fitted line reaches ``limit`` and the 95 % range of that date (module notes).

    Parameters
    ----------
    growth : Growth
        The fitted line of the magnitude against time.
    limit : float
        The limit of the magnitude, unit of the fit [mm].
    latest_value : float
        The latest magnitude, to say whether the limit is reached already [mm].
    name : str
        The limit's name (``"nrv"``, ``"alert"``, ...), copied into the result.

    Returns
    -------
    LimitForecast
        Whether it is reached and the ISO 8601 dates of the crossing and its 95 % range (None where the line
        does not grow or its uncertainty is unknown).
    """
    reached = bool(np.isfinite(latest_value) and latest_value >= limit)
    b, a = growth.rate_per_year, growth.centre_value
    if not (np.isfinite(b) and np.isfinite(a)) or b <= 0:
        return LimitForecast(name, float(limit), reached, None, None, None)
    gap = limit - a
    crossing = growth.centre_year + gap / b
    va = growth.centre_sd**2 if np.isfinite(growth.centre_sd) else np.nan
    vb = growth.rate_sd_per_year**2 if np.isfinite(growth.rate_sd_per_year) else np.nan
    if not (np.isfinite(va) and np.isfinite(vb)):
        return LimitForecast(name, float(limit), reached, _utc(crossing), None, None)
    # (gap - b d)^2 = z^2 (va + d^2 vb): the crossings of the band's two edges
    qa = b * b - Z_95**2 * vb
    qb = -2.0 * b * gap
    qc = gap * gap - Z_95**2 * va
    earliest = latest = float("nan")
    disc = qb * qb - 4 * qa * qc
    if qa > 0 and disc >= 0:
        earliest, latest = sorted(((-qb - np.sqrt(disc)) / (2 * qa), (-qb + np.sqrt(disc)) / (2 * qa)))
    elif qa < 0 and disc >= 0:
        # growth not significant at 95 %: the upper edge (gap - b d >= 0) crosses, the lower edge may never: open-ended
        roots = [(-qb - np.sqrt(disc)) / (2 * qa), (-qb + np.sqrt(disc)) / (2 * qa)]
        upper = [r for r in roots if gap - b * r >= -1e-9]
        if upper:
            earliest = max(upper)
    centre = growth.centre_year
    return LimitForecast(
        name,
        float(limit),
        reached,
        _utc(crossing),
        _utc(centre + earliest) if np.isfinite(earliest) else None,
        _utc(centre + latest) if np.isfinite(latest) else None,
    )


def level_defects(grid_m: np.ndarray, z_mm: np.ndarray, rail: str, limits: LevelLimits) -> list:
    """EN 13848-5 isolated D1 defects of a profile with holes:
    each finite stretch of at least 50 m (two D1 wavelengths) alone.

    Parameters
    ----------
    grid_m : numpy.ndarray
        (n,) uniform milepost grid [m].
    z_mm : numpy.ndarray
        (n,) rail profile [mm], NaN where unknown.
    rail : str
        The rail, copied into each defect.
    limits : LevelLimits
        The EN 13848-5 limits of the line's speed class.

    Returns
    -------
    list of Defect
        The ``level_d1`` defects of every finite stretch, in milepost order.
    """
    spacing = float(grid_m[1] - grid_m[0])
    out = []
    for first, last in true_runs(np.isfinite(z_mm)):
        if (last - first) * spacing >= 2 * EN13848_BANDS["D1"].longest_m:
            out.extend(find_level_defects(grid_m[first:last], z_mm[first:last], rail, limits))
    return out


def limits_by_kind(
    nrv: NrvLimits, level: LevelLimits | None, line_speed_km_per_h: float
) -> dict[str, list[tuple[str, float]]]:
    """The limits each kind of track is forecast against:
    NRV for differences and variations, EN 13848-5 for ``level_d1``.

    Parameters
    ----------
    nrv : NrvLimits
        The NRV 7-3-5.5 limits.
    level : LevelLimits or None
        The EN 13848-5 limits of the line's speed class; None leaves ``level_d1`` out.
    line_speed_km_per_h : float
        Line speed, which selects the NRV variation limit [km/h].

    Returns
    -------
    dict of str to list of tuple
        Kind -> ``[(limit name, limit [mm]), ...]``, least severe first.
    """
    out = {
        "difference": [("nrv", nrv.difference_mm)],
        "variation": [("nrv", nrv.variation_limit_mm(line_speed_km_per_h))],
    }
    if level is not None:
        out["level_d1"] = list(level.named().items())
    return out


def _signal(kind: str, z: np.ndarray, level: np.ndarray, grid: np.ndarray, base_m: float) -> np.ndarray:
    if kind == "difference":
        return z
    if kind == "variation":
        return variation(grid, z, base_m)
    return level


def _anchor(level: np.ndarray, grid: np.ndarray, peak_m: float) -> float:
    """Milepost of the largest |D1 level| within ANCHOR_REACH_M of a peak (the peak itself where D1 is unknown)."""
    near = _within(grid, peak_m, ANCHOR_REACH_M)
    if near.size == 0:
        return float(peak_m)
    magnitude = np.abs(level[near])
    if not np.any(np.isfinite(magnitude)):
        return float(peak_m)
    return float(grid[near[int(np.nanargmax(magnitude))]])


def _within(grid: np.ndarray, centre_m: float, reach_m: float) -> np.ndarray:
    """Indices of the grid points within ``reach_m`` of ``centre_m`` (the grid is increasing)."""
    low = int(np.searchsorted(grid, centre_m - reach_m - 1e-9, side="left"))
    high = int(np.searchsorted(grid, centre_m + reach_m + 1e-9, side="right"))
    return np.arange(low, high)


def _shape(level: np.ndarray, grid: np.ndarray, centre_m: float) -> np.ndarray:
    return level[_within(grid, centre_m, SHAPE_HALF_WIDTH_M)]


def _similar(a: np.ndarray, b: np.ndarray) -> bool:
    if a.size != b.size or a.size < 8:
        return True  # too little to judge: position decides
    finite = np.isfinite(a) & np.isfinite(b)
    if finite.sum() < 8:
        return True
    x, y = a[finite] - a[finite].mean(), b[finite] - b[finite].mean()
    denominator = np.sqrt(np.sum(x * x) * np.sum(y * y))
    return bool(denominator == 0 or np.sum(x * y) / denominator >= MIN_SHAPE_CORRELATION)


def _sd_at(run: TrackRun, grid: np.ndarray, milepost_m: float) -> float:
    if run.position_sd_m is None:
        return 0.0
    index = int(np.clip(np.searchsorted(grid, milepost_m), 0, grid.size - 1))
    value = float(run.position_sd_m[index])
    return value if np.isfinite(value) else 0.0


def _clusters(grid, runs, levels, rail: str, kind: str) -> list[list[dict]]:
    members = []
    for order, run in enumerate(runs):
        if rail not in levels[run.run_id]:
            continue
        for defect in run.defects:
            if str(defect.rail) != rail or str(defect.kind) != kind:
                continue
            level = levels[run.run_id][rail]
            anchor = _anchor(level, grid, float(defect.peak_milepost_m))
            members.append(
                {
                    "run": order,
                    "defect": defect,
                    "anchor": anchor,
                    "sd": _sd_at(run, grid, anchor),
                    "shape": _shape(level, grid, anchor),
                }
            )
    members.sort(key=lambda m: m["anchor"])
    clusters: list[list[dict]] = []
    for member in members:
        joined = False
        for cluster in reversed(clusters[-3:]):  # sorted by anchor: only the last few can be near
            last = cluster[-1]
            tolerance = max(MIN_TOLERANCE_M, 2.0 * np.hypot(member["sd"], last["sd"]))
            if member["anchor"] - last["anchor"] <= tolerance and _similar(member["shape"], cluster[0]["shape"]):
                cluster.append(member)
                joined = True
                break
        if not joined:
            clusters.append([member])
    return clusters


def follow_defects(
    grid_m: np.ndarray,
    runs: Sequence[TrackRun],
    limits_by_kind: dict[str, list[tuple[str, float]]],
) -> list[DefectTrack]:
    """Every defect of the runs followed through them (module notes).

    Parameters
    ----------
    grid_m
        The map grid [m], uniform.
    runs
        The runs, in the order they were added.
    limits_by_kind
        ``kind -> [(limit name, limit_mm), ...]`` in growing order, e.g.
        ``{"variation": [("nrv", 8.0)], "level_d1": [("alert", 12.0), ("intervention", 17.0), ...]}``.

    Returns
    -------
    list[DefectTrack]
        In rail and milepost order.
    """
    grid = np.asarray(grid_m, float)
    spacing = float(grid[1] - grid[0])
    levels = {
        run.run_id: {
            rail: bandpass_finite(z, spacing, EN13848_BANDS["D1"]) for rail, z in run.z_mm.items() if z is not None
        }
        for run in runs
    }
    dates = [parse_utc(run.started_utc) for run in runs]
    # time order: undated runs first (in the order added), then by date
    order = sorted(range(len(runs)), key=lambda i: (dates[i] is not None, dates[i] if dates[i] is not None else 0.0, i))
    kinds = sorted({str(d.kind) for run in runs for d in run.defects})
    rails = sorted({str(d.rail) for run in runs for d in run.defects})
    out: list[DefectTrack] = []
    for rail in rails:
        for kind in kinds:
            for cluster in _clusters(grid, runs, levels, rail, kind):
                out.append(
                    _followed(
                        grid,
                        runs,
                        levels,
                        dates,
                        order,
                        rail,
                        kind,
                        cluster,
                        limits_by_kind.get(kind, []),
                        limits_by_kind.get("level_d1", []),
                    )
                )
    return sorted(out, key=lambda t: (t.rail, t.peak_milepost_m, t.kind))


def _extremum(values: np.ndarray, sign: int) -> float:
    """The extremum of one sign, signed (NaN where nothing is finite)."""
    if not np.any(np.isfinite(values)):
        return float("nan")
    return float(np.nanmax(sign * values)) * sign


def _followed(grid, runs, levels, dates, order, rail, kind, cluster, limits, depth_limits) -> DefectTrack:
    by_sign = {1: 0.0, -1: 0.0}
    for member in cluster:
        value = float(member["defect"].value_mm)
        by_sign[1 if value >= 0 else -1] += abs(value)
    sign = 1 if by_sign[1] >= by_sign[-1] else -1
    peaks = [
        float(m["defect"].peak_milepost_m) for m in cluster if (1 if float(m["defect"].value_mm) >= 0 else -1) == sign
    ]
    place = float(np.median(peaks))
    # the feature behind it: the D1 extremum its defects tie to, and its sign (a dip: negative)
    anchor = float(np.median([m["anchor"] for m in cluster]))
    at_anchor = [
        levels[runs[m["run"]].run_id][rail][int(np.clip(np.searchsorted(grid, m["anchor"]), 0, grid.size - 1))]
        for m in cluster
    ]
    depth_sign = 1 if np.nansum(at_anchor) >= 0 else -1
    detected = {runs[m["run"]].run_id for m in cluster}
    values: list[tuple[str, float]] = []
    depths: list[tuple[str, float]] = []
    years, magnitudes, depth_magnitudes, undated = [], [], [], []
    for i in order:
        run = runs[i]
        z = run.z_mm.get(rail)
        if z is None:
            continue
        reach = max(MIN_TOLERANCE_M, 2.0 * _sd_at(run, grid, place))
        near = _within(grid, place, reach)
        # a value only where the run covers the whole neighbourhood (a run ending on the defect would read half of it)
        wide = _within(grid, place, reach + run.variation_base_m)
        if near.size == 0 or not np.all(np.isfinite(z[wide])):
            continue
        lo, hi = int(wide[0]), int(wide[-1]) + 1
        value = _extremum(
            _signal(kind, z[lo:hi], levels[run.run_id][rail][lo:hi], grid[lo:hi], run.variation_base_m)[near - lo], sign
        )
        if not np.isfinite(value):
            continue
        depth = _extremum(levels[run.run_id][rail][_within(grid, anchor, reach)], depth_sign)
        values.append((run.run_id, value))
        depths.append((run.run_id, depth))
        if dates[i] is None:
            undated.append(run.run_id)
        else:
            years.append(dates[i])
            magnitudes.append(sign * value)
            depth_magnitudes.append(depth_sign * depth)
    detected_order = [run_id for run_id, _ in values if run_id in detected]
    first = detected_order[0] if detected_order else sorted(detected)[0]
    covering = [run_id for run_id, _ in values]
    new = bool(len(covering) > 1 and covering[-1] == first and first not in covering[:-1])
    growth = robust_growth(np.array(years), np.array(magnitudes))
    depth_growth = robust_growth(np.array(years), np.array(depth_magnitudes))
    latest_id, latest_value = values[-1] if values else ("", float("nan"))
    latest_depth = depths[-1][1] if depths else float("nan")
    latest_index = next((i for i in order if runs[i].run_id == latest_id), None)
    forecasts = tuple(forecast_limit(growth, limit, sign * latest_value, name) for name, limit in limits)
    if kind != "level_d1":  # the EN 13848-5 limits are of |D1 level|: judged on the depth of the feature
        forecasts += tuple(
            forecast_limit(depth_growth, limit, depth_sign * latest_depth, name) for name, limit in depth_limits
        )
    return DefectTrack(
        rail=rail,
        kind=kind,
        peak_milepost_m=place,
        sign=sign,
        values_mm=tuple(values),
        detected_in=tuple(detected_order),
        first_run_id=first,
        new=new,
        growth=growth,
        undated_run_ids=tuple(undated),
        forecasts=forecasts,
        latest_run_id=latest_id,
        latest_value_mm=latest_value,
        latest_utc=runs[latest_index].started_utc if latest_index is not None else None,
        depths_mm=tuple(depths),
        depth_growth=depth_growth,
        latest_depth_mm=latest_depth,
    )


SEVERITY = {"alert": 1, "intervention": 2, "nrv": 2, "immediate_action": 3}


def urgency_key(track: DefectTrack) -> tuple[float, float, float]:
    """Sort key, most urgent first: the gravest limit already exceeded,
    then the soonest date a further limit is reached,
    then the latest value as a share of its first limit.

    Parameters
    ----------
    track : DefectTrack
        A followed defect with its forecasts.

    Returns
    -------
    tuple of float
        (minus the severity reached, 1 alert to 3 immediate action; the earliest forecast crossing [decimal year],
        infinity where none; minus the latest ``|value|`` over the first limit [-]).
    """
    reached = [SEVERITY.get(f.name, 1) for f in track.forecasts if f.reached]
    upcoming = [parse_utc(f.utc) for f in track.forecasts if not f.reached and f.utc is not None]
    upcoming = [u for u in upcoming if u is not None]
    share = (
        abs(track.latest_value_mm) / track.forecasts[0].limit_mm
        if track.forecasts and np.isfinite(track.latest_value_mm)
        else 0.0
    )
    return (-float(max(reached, default=0)), min(upcoming, default=float("inf")), -share)


def by_urgency(followed: Sequence[DefectTrack]) -> list[DefectTrack]:
    """The tracks, most urgent first (:func:`urgency_key`; ties in rail and milepost order).

    Parameters
    ----------
    followed : sequence of DefectTrack
        The tracks of a map.

    Returns
    -------
    list of DefectTrack
        The same tracks, sorted.
    """
    return sorted(followed, key=lambda t: (*urgency_key(t), t.rail, t.peak_milepost_m))
