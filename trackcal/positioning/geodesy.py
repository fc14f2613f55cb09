"""WGS84 <-> survey CRS with a deliberately chosen, logged transformation.

GPS fixes arrive in WGS84 (EPSG:4326); the trolley survey and the reference
point are in a projected survey CRS (EPSG:23030, ED50 / UTM 30N, on the
Alicante tram). Which datum transformation PROJ uses matters at the metre
level: offline and without grids, PROJ picks the 7-parameter Helmert
'ED50 to WGS 84 (28)' (stated accuracy 1.5 m, 1.6-2.4 m from the grid near
Alicante). The IGN grid SPED2ETV2 (shipped in ``data/geodesy/``, CC-BY 4.0,
see ``data/geodesy/ATTRIBUTION.md``) gives 'ED50 to WGS 84 (41)', EPSG
stated accuracy 1 m, about 0.2 m as ED50 <-> ETRS89 (WGS84 taken as ETRS89).

This module

* makes PROJ find the shipped grid (``pyproj.datadir.append_data_dir``, once)
  and disables PROJ's network access, so that results never depend on a
  download;
* lists the candidate operations for the points' area with
  :class:`pyproj.transformer.TransformerGroup` and takes the most accurate one
  whose grids are present;
* returns a :class:`TransformInfo` that says which pipeline was used, its
  stated accuracy, whether a grid was used, and a warning when only a
  Helmert/ballpark operation was available.

Transformers are cached per (source, target, area, grid policy).

References
----------
.. [1] IGN Spain, SPED2ETV2 ED50 -> ETRS89 NTv2 grid (2009), CC-BY 4.0.
.. [2] EPSG dataset, operation 15933 'ED50 to WGS 84 (41)'.
"""

from __future__ import annotations

import math
import os
import threading
import warnings
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pyproj
from pyproj.transformer import AreaOfInterest, Transformer, TransformerGroup

from trackcal.errors import ConfigError
from trackcal.io.shipped import GEODESY_DIR

__all__ = [
    "WGS84",
    "TransformInfo",
    "wgs84_to_survey",
    "survey_to_wgs84",
    "select_transformer",
    "ensure_geodesy_data",
]

WGS84 = "EPSG:4326"
# Round the area of interest outwards to this step [deg] so that a cached
# transformer serves every run in the same region.
_AOI_STEP_DEG = 0.25

_setup_lock = threading.Lock()
_setup_done = False


def ensure_geodesy_data() -> None:
    """Make PROJ use the grids shipped in ``data/geodesy/`` and never the network.

    Idempotent; called by every transformation of this module.
    """
    global _setup_done
    if _setup_done:
        return
    with _setup_lock:
        if _setup_done:
            return
        # Offline by design: the chosen operation must not depend on whether
        # cdn.proj.org happens to be reachable.
        pyproj.network.set_network_enabled(False)
        current = pyproj.datadir.get_data_dir().split(os.pathsep)
        if str(GEODESY_DIR) not in current:
            pyproj.datadir.append_data_dir(str(GEODESY_DIR))
        _setup_done = True


@dataclass(frozen=True)
class TransformInfo:
    """Which coordinate operation was used, for the processing log.

    Attributes
    ----------
    source_crs, target_crs
        CRS codes as given.
    description
        PROJ's name of the operation, e.g. 'Inverse of ED50 to WGS 84 (41) + UTM zone 30N'.
    accuracy_m
        Stated accuracy of the operation [m] (EPSG's figure); None if unknown.
    definition
        The PROJ pipeline string actually run (``Transformer.definition``).
    grid_used
        True if the pipeline applies a grid (e.g. the IGN SPED2ETV2 grid).
    grids
        Names of the grids used.
    warning
        None, or why the result may be metres off (Helmert or ballpark used
        because a better operation's grid is missing).
    """

    source_crs: str
    target_crs: str
    description: str
    accuracy_m: float | None
    definition: str
    grid_used: bool
    grids: tuple[str, ...]
    warning: str | None = None

    def summary(self) -> str:
        """One line for the processing log."""
        accuracy = "unknown" if self.accuracy_m is None else f"{self.accuracy_m:g} m"
        grids = f", grid {', '.join(self.grids)}" if self.grid_used else ", no grid"
        text = (
            f"{self.source_crs} -> {self.target_crs}: {self.description} "
            f"(stated accuracy {accuracy}{grids}); pipeline: {self.definition}"
        )
        if self.warning:
            text += f"; WARNING: {self.warning}"
        return text


def _check_projected(crs: str) -> pyproj.CRS:
    try:
        parsed = pyproj.CRS.from_user_input(crs)
    except pyproj.exceptions.CRSError as error:
        raise ConfigError(f"unknown CRS {crs!r}: {error}") from None
    if not parsed.is_projected:
        raise ConfigError(f"survey CRS {crs!r} is not projected (x, y in metres are needed), it is {parsed.name!r}")
    return parsed


def _operation_grids(transformer: Transformer) -> tuple[str, ...]:
    names: list[str] = []
    for operation in transformer.operations or ():
        for grid in operation.grids:
            names.append(grid.short_name)
    if not names and "gridshift" in transformer.definition:
        # Some single-step operations expose no sub-operations: read the pipeline.
        for token in transformer.definition.split():
            if token.startswith(("grids=", "geoidgrids=")):
                names.extend(token.split("=", 1)[1].split(","))
    return tuple(dict.fromkeys(names))


def _is_ballpark(transformer: Transformer) -> bool:
    return "ballpark" in transformer.description.lower()


def _accuracy(transformer: Transformer) -> float | None:
    accuracy = transformer.accuracy
    return None if accuracy is None or accuracy < 0 else float(accuracy)


def _rounded_area(west: float, south: float, east: float, north: float) -> tuple[float, float, float, float]:
    step = _AOI_STEP_DEG
    return (
        max(-180.0, math.floor(west / step) * step),
        max(-90.0, math.floor(south / step) * step),
        min(180.0, math.ceil(east / step) * step + (step if east == west else 0.0)),
        min(90.0, math.ceil(north / step) * step + (step if north == south else 0.0)),
    )


@lru_cache(maxsize=64)
def _cached_transformer(
    source: str, target: str, area: tuple[float, float, float, float], use_grids: bool
) -> tuple[Transformer, TransformInfo]:
    ensure_geodesy_data()
    with warnings.catch_warnings():
        # pyproj warns when the best operation's grid is missing; that fact
        # goes into TransformInfo.warning instead (tests run warnings-as-errors).
        warnings.simplefilter("ignore", UserWarning)
        group = TransformerGroup(source, target, always_xy=True, area_of_interest=AreaOfInterest(*area))
    candidates = list(group.transformers)
    if not use_grids:
        candidates = [t for t in candidates if not _operation_grids(t)]
    if not candidates:
        raise ConfigError(f"no coordinate operation from {source} to {target} is available for the area {area}")
    # Most accurate first; unknown accuracy last; PROJ's own order breaks ties.
    ranked = sorted(
        enumerate(candidates), key=lambda item: (_accuracy(item[1]) is None, _accuracy(item[1]) or 0.0, item[0])
    )
    transformer = ranked[0][1]
    grids = _operation_grids(transformer)
    accuracy = _accuracy(transformer)

    warning = None
    missing = [
        op
        for op in group.unavailable_operations
        if (op.accuracy or -1) >= 0 and (accuracy is None or op.accuracy < accuracy)
    ]
    if _is_ballpark(transformer):
        warning = "only a ballpark transformation was available: expect errors of up to several metres"
    elif not use_grids and (missing or any(_operation_grids(t) for t in group.transformers)):
        warning = (
            "grids disabled on request: a Helmert transformation "
            "is used instead of the grid-based one (metre-level error)"
        )
    elif missing:
        needed = sorted({grid.short_name for op in missing for grid in op.grids if not grid.available})
        warning = (
            f"a more accurate operation ({missing[0].name}, {missing[0].accuracy:g} m) needs the grid(s) "
            f"{', '.join(needed) or '?'}, not found in {GEODESY_DIR}; using {transformer.description}"
        )
    info = TransformInfo(
        source_crs=source,
        target_crs=target,
        description=transformer.description,
        accuracy_m=accuracy,
        definition=transformer.definition,
        grid_used=bool(grids),
        grids=grids,
        warning=warning,
    )
    return transformer, info


def select_transformer(
    source_crs: str,
    target_crs: str,
    area_of_interest_deg: tuple[float, float, float, float],
    *,
    use_grids: bool = True,
) -> tuple[Transformer, TransformInfo]:
    """The most accurate available operation from ``source_crs`` to ``target_crs``.

    Parameters
    ----------
    source_crs, target_crs
        CRS codes understood by pyproj (e.g. 'EPSG:4326', 'EPSG:23030').
    area_of_interest_deg
        (west, south, east, north) longitudes/latitudes [deg] of the points;
        rounded outwards to 0.25 deg for caching.
    use_grids
        False to exclude grid-based operations (to measure what the grid buys).

    Returns
    -------
    transformer, info
        An ``always_xy`` transformer (lon, lat order for geographic CRS) and
        its :class:`TransformInfo`.
    """
    return _cached_transformer(str(source_crs), str(target_crs), _rounded_area(*area_of_interest_deg), bool(use_grids))


def _as_float_arrays(first, second, names: tuple[str, str]) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(first, dtype=float)
    b = np.asarray(second, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"{names[0]} and {names[1]} differ in shape: {a.shape} vs {b.shape}")
    if a.size == 0:
        raise ValueError(f"no coordinates given ({names[0]}, {names[1]} are empty)")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError(f"{names[0]}/{names[1]} contain NaN or infinite values")
    return a, b


def wgs84_to_survey(
    lon_deg,
    lat_deg,
    crs: str = "EPSG:23030",
    *,
    use_grids: bool = True,
) -> tuple[np.ndarray, np.ndarray, TransformInfo]:
    """WGS84 longitude/latitude to x (easting), y (northing) in a projected survey CRS.

    Parameters
    ----------
    lon_deg, lat_deg
        WGS84 (EPSG:4326) longitude and latitude [deg], same shape.
    crs
        Projected target CRS (default EPSG:23030, ED50 / UTM zone 30N).
    use_grids
        Allow grid-based operations (default). False forces the best
        grid-free operation (a Helmert for ED50), for comparison only.

    Returns
    -------
    x_m, y_m
        Easting and northing [m], same shape as the input.
    info
        The operation used (:class:`TransformInfo`).
    """
    lon, lat = _as_float_arrays(lon_deg, lat_deg, ("lon_deg", "lat_deg"))
    if np.any(np.abs(lat) > 90.0) or np.any(np.abs(lon) > 360.0):
        raise ValueError("latitude must lie in [-90, 90] deg and longitude in [-360, 360] deg")
    _check_projected(crs)
    return _transform_over(WGS84, crs, lon, lat, lon, lat, use_grids)


@lru_cache(maxsize=32)
def _projection_inverse(crs: str) -> Transformer:
    # Inverse map projection only (no datum change): good to ~100 m, used to
    # find the area of interest of projected points.
    parsed = _check_projected(crs)
    return Transformer.from_crs(parsed, parsed.geodetic_crs, always_xy=True)


def survey_to_wgs84(
    x_m,
    y_m,
    crs: str = "EPSG:23030",
    *,
    use_grids: bool = True,
) -> tuple[np.ndarray, np.ndarray, TransformInfo]:
    """Projected survey coordinates to WGS84 longitude/latitude: the inverse of :func:`wgs84_to_survey`.

    Parameters
    ----------
    x_m, y_m
        Easting and northing [m] in ``crs``.
    crs
        Projected source CRS (default EPSG:23030).
    use_grids
        As in :func:`wgs84_to_survey`.

    Returns
    -------
    lon_deg, lat_deg
        WGS84 longitude and latitude [deg].
    info
        The operation used.
    """
    x, y = _as_float_arrays(x_m, y_m, ("x_m", "y_m"))
    lon_approx, lat_approx = _projection_inverse(str(crs)).transform(x, y, errcheck=True)
    return _transform_over(str(crs), WGS84, x, y, lon_approx, lat_approx, use_grids)


def _transform_over(source, target, first, second, area_lon_deg, area_lat_deg, use_grids: bool):
    """``first``, ``second`` from ``source`` to ``target``
    by the operation :func:`select_transformer` picks for the area
    spanned by ``area_lon_deg``, ``area_lat_deg``; the two results as float arrays and the :class:`TransformInfo`."""
    area = (
        float(np.min(area_lon_deg)),
        float(np.min(area_lat_deg)),
        float(np.max(area_lon_deg)),
        float(np.max(area_lat_deg)),
    )
    transformer, info = select_transformer(source, target, area, use_grids=use_grids)
    a, b = transformer.transform(first, second, errcheck=True)
    return np.asarray(a, dtype=float), np.asarray(b, dtype=float), info
