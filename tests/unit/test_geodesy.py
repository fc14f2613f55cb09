"""trackcal.positioning.geodesy against an independent calculation.

The independent path does not go through PROJ: it reads the shipped GeoTIFF
grid with numpy/struct/zlib (TIFF parsing, deflate, floating-point
predictor written here), interpolates its latitude/longitude shifts
bilinearly (NTv2 convention), inverts the ED50 -> ETRS89 shift by fixed-point
iteration (WGS84 taken as ETRS89), and projects with a transverse Mercator
series written out from Snyder (1987), eqs. 3-21, 8-9, 8-10, on the
International 1924 ellipsoid.

References
----------
.. [1] J. P. Snyder, Map Projections - A Working Manual, USGS Professional
   Paper 1395 (1987), pp. 60-64.
.. [2] Adobe, TIFF Technical Note 3 (floating-point predictor, 2005).
"""

from __future__ import annotations

import math
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from trackcal.positioning.geodesy import TransformInfo, survey_to_wgs84, wgs84_to_survey
from trackcal.io.shipped import GEODESY_DIR

GRID_FILE = GEODESY_DIR / "es_ign_SPED2ETV2.tif"

# ---------------------------------------------------------------------------
# Independent GeoTIFF reader (classic little/big-endian TIFF, strips,
# deflate, predictor 1 or 3, planar configuration 2).

_TYPE_FORMATS = {1: "B", 2: "s", 3: "H", 4: "I", 11: "f", 12: "d", 16: "Q"}
_TYPE_SIZES = {1: 1, 2: 1, 3: 2, 4: 4, 11: 4, 12: 8, 16: 8}


def _read_ifds(data: bytes) -> list[dict[int, tuple]]:
    order = {b"II": "<", b"MM": ">"}[data[:2]]
    (magic,) = struct.unpack(order + "H", data[2:4])
    assert magic == 42, "only classic TIFF"
    (offset,) = struct.unpack(order + "I", data[4:8])
    ifds = []
    while offset:
        (count,) = struct.unpack(order + "H", data[offset : offset + 2])
        tags = {}
        for index in range(count):
            entry = data[offset + 2 + 12 * index : offset + 14 + 12 * index]
            tag, kind, n = struct.unpack(order + "HHI", entry[:8])
            size = _TYPE_SIZES[kind] * n
            raw = entry[8:12] if size <= 4 else data[struct.unpack(order + "I", entry[8:12])[0] :][:size]
            if kind == 2:
                tags[tag] = (raw[:size].decode("ascii", "replace"),)
            else:
                tags[tag] = struct.unpack(order + _TYPE_FORMATS[kind] * n, raw[:size])
        ifds.append(tags)
        (offset,) = struct.unpack(order + "I", data[offset + 2 + 12 * count : offset + 6 + 12 * count])
    return ifds, order


def _decode_plane(raw: bytes, width: int, height: int, predictor: int, order: str) -> np.ndarray:
    buffer = np.frombuffer(zlib.decompress(raw), dtype=np.uint8).reshape(height, width * 4)
    if predictor == 1:
        return buffer.copy().view(order + "f4").reshape(height, width)
    assert predictor == 3
    # Undo the byte-wise horizontal differencing, then the byte shuffle:
    # each row holds all most-significant bytes first (big-endian order).
    summed = np.cumsum(buffer, axis=1, dtype=np.uint8)
    shuffled = summed.reshape(height, 4, width).transpose(0, 2, 1).copy()
    return shuffled.view(">f4").reshape(height, width).astype(float)


def read_offset_grids(path) -> list[dict]:
    """Every subgrid of a PROJ horizontal-offset GeoTIFF, in file (priority) order."""
    data = path.read_bytes()
    ifds, order = _read_ifds(data)
    grids = []
    for tags in ifds:
        width, height = tags[256][0], tags[257][0]
        assert tags[259][0] == 8 and tags[284][0] == 2 and tags[277][0] == 2
        predictor = tags.get(317, (1,))[0]
        planes = [
            _decode_plane(data[offset : offset + nbytes], width, height, predictor, order)
            for offset, nbytes in zip(tags[273], tags[279])
        ]
        scale_x, scale_y = tags[33550][:2]
        _, _, _, lon_first, lat_first, _ = tags[33922]
        metadata = tags[42112][0]
        assert "latitude_offset" in metadata and "longitude_offset" in metadata and "east" in metadata
        # PixelIsPoint (GTRasterTypeGeoKey = 2): tie point is the first node.
        geokeys = tags[34735]
        raster_type = dict((geokeys[i], geokeys[i + 3]) for i in range(4, len(geokeys), 4))[1025]
        assert raster_type == 2
        grids.append(
            dict(
                lon0=lon_first,
                lat0=lat_first,
                dlon=scale_x,
                dlat=scale_y,
                width=width,
                height=height,
                lat_shift_arcsec=planes[0],
                lon_shift_arcsec=planes[1],
            )
        )
    return grids


def grid_shift_deg(grids, lon: float, lat: float) -> tuple[float, float]:
    """Bilinear (lon, lat) shift [deg] of the first subgrid that contains the point."""
    for grid in grids:
        column = (lon - grid["lon0"]) / grid["dlon"]
        row = (grid["lat0"] - lat) / grid["dlat"]
        if 0 <= column <= grid["width"] - 1 and 0 <= row <= grid["height"] - 1:
            j = min(int(column), grid["width"] - 2)
            i = min(int(row), grid["height"] - 2)
            u, w = column - j, row - i

            def bilinear(plane):
                return (
                    plane[i, j] * (1 - u) * (1 - w)
                    + plane[i, j + 1] * u * (1 - w)
                    + plane[i + 1, j] * (1 - u) * w
                    + plane[i + 1, j + 1] * u * w
                )

            return bilinear(grid["lon_shift_arcsec"]) / 3600.0, bilinear(grid["lat_shift_arcsec"]) / 3600.0
    raise ValueError("point outside the grid")


def etrs89_to_ed50(grids, lon: float, lat: float) -> tuple[float, float]:
    """Inverse of ED50 + shift(ED50) = ETRS89, by fixed-point iteration (shift varies slowly)."""
    lon_ed, lat_ed = lon, lat
    for _ in range(20):
        dlon, dlat = grid_shift_deg(grids, lon_ed, lat_ed)
        lon_ed, lat_ed = lon - dlon, lat - dlat
    return lon_ed, lat_ed


def transverse_mercator(
    lon_deg, lat_deg, *, a, inverse_flattening, lon0_deg, k0=0.9996, false_easting=500000.0, false_northing=0.0
):
    """Snyder (1987) eqs. 8-9, 8-10, 3-21 (forward transverse Mercator, ellipsoid)."""
    f = 1.0 / inverse_flattening
    e2 = f * (2 - f)
    ep2 = e2 / (1 - e2)
    phi = math.radians(lat_deg)
    lam = math.radians(lon_deg - lon0_deg)
    n = a / math.sqrt(1 - e2 * math.sin(phi) ** 2)
    t = math.tan(phi) ** 2
    c = ep2 * math.cos(phi) ** 2
    big_a = lam * math.cos(phi)
    e4, e6 = e2 * e2, e2 * e2 * e2
    m = a * (
        (1 - e2 / 4 - 3 * e4 / 64 - 5 * e6 / 256) * phi
        - (3 * e2 / 8 + 3 * e4 / 32 + 45 * e6 / 1024) * math.sin(2 * phi)
        + (15 * e4 / 256 + 45 * e6 / 1024) * math.sin(4 * phi)
        - (35 * e6 / 3072) * math.sin(6 * phi)
    )
    x = k0 * n * (big_a + (1 - t + c) * big_a**3 / 6 + (5 - 18 * t + t * t + 72 * c - 58 * ep2) * big_a**5 / 120)
    y = k0 * (
        m
        + n
        * math.tan(phi)
        * (
            big_a**2 / 2
            + (5 - t + 9 * c + 4 * c * c) * big_a**4 / 24
            + (61 - 58 * t + t * t + 600 * c - 330 * ep2) * big_a**6 / 720
        )
    )
    return x + false_easting, y + false_northing


INTERNATIONAL_1924 = dict(a=6378388.0, inverse_flattening=297.0)
GRS80 = dict(a=6378137.0, inverse_flattening=298.257222101)

# Alicante tram line 1 (near the paper's reference, Hiper Finestrat) and
# other points of UTM zone 30 on the mainland.
POINTS_WGS84 = [
    (-0.1060, 38.5330),
    (-0.1700, 38.5600),
    (-0.4810, 38.3450),
    (-3.7038, 40.4168),
    (-5.9000, 37.3900),
    (-1.1300, 37.9900),
]


@pytest.fixture(scope="module")
def grids():
    return read_offset_grids(GRID_FILE)


def test_grid_file_is_the_ign_grid(grids):
    # Two subgrids (Baleares first, then mainland), shifts of a few arc-seconds.
    assert [g["width"] for g in grids] == [93, 259]
    mainland = grids[1]
    assert np.all(np.abs(mainland["lat_shift_arcsec"]) < 10) and np.all(np.abs(mainland["lon_shift_arcsec"]) < 10)
    # ED50 -> ETRS89 in Spain is about -3.6" in longitude and -4" in latitude (~100 m).
    dlon, dlat = grid_shift_deg(grids, -0.1, 38.55)
    assert -6 < dlon * 3600 < -2 and -6 < dlat * 3600 < -2
    assert (GEODESY_DIR / "ATTRIBUTION.md").is_file() and (GEODESY_DIR / "es_ign_README.txt").is_file()


def independent_ed50_utm30(grids, lon, lat):
    lon_ed, lat_ed = etrs89_to_ed50(grids, lon, lat)
    return transverse_mercator(lon_ed, lat_ed, lon0_deg=-3.0, **INTERNATIONAL_1924)


def test_wgs84_to_ed50_utm30_matches_independent_grid_and_projection(grids):
    lon = np.array([p[0] for p in POINTS_WGS84])
    lat = np.array([p[1] for p in POINTS_WGS84])
    x, y, info = wgs84_to_survey(lon, lat, "EPSG:23030")
    assert isinstance(info, TransformInfo)
    assert info.grid_used and "es_ign_SPED2ETV2.tif" in info.grids and "hgridshift" in info.definition
    # exact: PROJ's database states the accuracy as the decimal 1
    assert "ED50 to WGS 84 (41)" in info.description and info.accuracy_m == 1.0 and info.warning is None
    expected = np.array([independent_ed50_utm30(grids, lo, la) for lo, la in POINTS_WGS84])
    discrepancy = np.hypot(x - expected[:, 0], y - expected[:, 1])
    # The brief asks for 0.3 m; both sides interpolate the same grid, so the
    # agreement is in fact at the millimetre level.
    assert discrepancy.max() < 0.3
    assert discrepancy.max() < 0.005, discrepancy


def test_helmert_fallback_is_metres_off_which_is_why_the_grid_is_shipped():
    lon = np.array([p[0] for p in POINTS_WGS84[:3]])  # Alicante area
    lat = np.array([p[1] for p in POINTS_WGS84[:3]])
    x_grid, y_grid, info_grid = wgs84_to_survey(lon, lat, "EPSG:23030")
    x_helmert, y_helmert, info_helmert = wgs84_to_survey(lon, lat, "EPSG:23030", use_grids=False)
    difference = np.hypot(x_helmert - x_grid, y_helmert - y_grid)
    assert np.all((difference > 1.0) & (difference < 3.0)), difference
    assert not info_helmert.grid_used and "helmert" in info_helmert.definition
    assert info_helmert.warning and info_grid.warning is None


def test_round_trip_below_one_millimetre():
    rng = np.random.default_rng(20261213)
    lon = -0.3 + 0.3 * rng.random(200)
    lat = 38.4 + 0.2 * rng.random(200)
    x, y, _ = wgs84_to_survey(lon, lat, "EPSG:23030")
    lon_back, lat_back, info = survey_to_wgs84(x, y, "EPSG:23030")
    assert info.grid_used
    metres_per_deg = 111_320.0
    error = np.hypot((lon_back - lon) * metres_per_deg * np.cos(np.radians(lat)), (lat_back - lat) * metres_per_deg)
    assert error.max() < 1e-3


def test_etrs89_utm30_is_textbook_utm_on_grs80():
    lon = np.array([p[0] for p in POINTS_WGS84])
    lat = np.array([p[1] for p in POINTS_WGS84])
    x, y, info = wgs84_to_survey(lon, lat, "EPSG:25830")
    expected = np.array([transverse_mercator(lo, la, lon0_deg=-3.0, **GRS80) for lo, la in POINTS_WGS84])
    # WGS84 ~ ETRS89 (null transformation, EPSG's 1 m): only the projection remains.
    assert np.hypot(x - expected[:, 0], y - expected[:, 1]).max() < 0.005
    assert info.warning is None and not info.grid_used


def test_bad_crs_and_bad_input_are_clear_errors():
    from trackcal.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown CRS"):
        wgs84_to_survey([-0.1], [38.5], "EPSG:999999")
    with pytest.raises(ConfigError, match="not projected"):
        wgs84_to_survey([-0.1], [38.5], "EPSG:4230")
    with pytest.raises(ValueError, match="NaN"):
        wgs84_to_survey([np.nan], [38.5])


def test_missing_grid_is_reported_with_the_helmert_used(tmp_path):
    # A fresh interpreter whose shipped-grid folder is empty: the Helmert is
    # taken and the warning names the missing grid.
    code = (
        "import trackcal.io.shipped as p, pathlib; p.GEODESY_DIR = pathlib.Path(%r)\n"
        "from trackcal.positioning.geodesy import wgs84_to_survey\n"
        "x, y, info = wgs84_to_survey([-0.1], [38.55])\n"
        "print(info.grid_used, '|', info.description, '|', info.warning)\n"
    ) % str(tmp_path)
    repository = Path(__file__).resolve().parents[2]
    output = subprocess.run(
        [sys.executable, "-W", "error", "-c", code], capture_output=True, text=True, check=True, cwd=repository
    ).stdout
    grid_used, description, warning = [part.strip() for part in output.split("|")]
    assert grid_used == "False" and "(28)" in description
    assert "es_ign_SPED2ETV2.tif" in warning
