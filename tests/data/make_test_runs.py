"""Write the hand-made test runs: ``runs/handmade/`` and ``bad_runs/``.

Run from the repository root::

    .venv/bin/python tests/data/make_test_runs.py [OUTPUT_ROOT]

(OUTPUT_ROOT defaults to ``tests/data``). The committed folders are this
script's output; ``tests/unit/test_run_reader_test_data.py`` re-runs it into a temporary
folder and checks that the bytes are the same, so nobody edits one without
the other.

The files are composed here as plain text with the standard library, on
purpose *not* with :func:`trackcal.io.run_writer.write_run`: they test the reader
against the format as written in run-format.md, not against the writer.
The only third-party call is pyproj, to put the trolley's x, y in
EPSG:23030 through an explicit PROJ pipeline with the IGN SPED2ETV2 grid
(the transformation trackcal itself selects, stated accuracy ~0.2 m), so
that the trolley and the GPS describe the same track.

The handmade run (30 s at 100 Hz, 5 Hz GPS, 201 trolley points)
----------------------------------------------------------------
A tram runs at a constant 12 m/s along a straight line heading N45E (true)
from lat 38.52, lon -0.17 (Alicante). Distance from the start is
d = 12 t [m]. Each rail has a known profile, a sum of three sines
(wavelengths 5, 12 and 30 m), in mm, positive up:

    z_left(d)  = 1.0 sin(2 pi d / 5 + 0.3) + 2.0 sin(2 pi d / 12 + 1.1) + 3.0 sin(2 pi d / 30)
    z_right(d) = 0.8 sin(2 pi d / 5 + 2.0) + 2.5 sin(2 pi d / 12 + 0.4) + 2.0 sin(2 pi d / 30 + 0.7)

The axle-box of axle 1 sits at d, that of axle 2 at d - 1.8 m (wheelbase).
Each channel holds the exact second time derivative of its rail's profile
at that point (m/s^2, the axle-box following the rail), plus a small 23.7 Hz
sine (0.02 m/s^2) standing for wheel/rail noise. GPS: 5 Hz fixes on the
line, WGS84 ellipsoid (local radii of curvature; over 360 m the flat-earth
error is below a millimetre), alt = 45 m + 0.002 d, with the four fixes
between t = 15.0 s and t = 16.0 s missing (a 1 s gap). Trolley:
d = 60 ... 160 m every 0.5 m, with milepost_m = 40038 + (d - 120) (the
reference point is at d = 120 m, passed at t = 10 s; travel: increasing).
"""

from __future__ import annotations

import math
import shutil
import sys
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[2]
GRID = REPOSITORY / "data" / "geodesy" / "es_ign_SPED2ETV2.tif"

SAMPLE_RATE_HZ = 100
DURATION_S = 30.0
GPS_RATE_HZ = 5
SPEED_M_PER_S = 12.0
AZIMUTH_DEG = 45.0
START_LAT_DEG = 38.52
START_LON_DEG = -0.17
WHEELBASE_M = 1.8
REFERENCE_DISTANCE_M = 120.0
REFERENCE_MILEPOST_M = 40038.0
TROLLEY_FROM_M, TROLLEY_TO_M, TROLLEY_STEP_M = 60.0, 160.0, 0.5
GPS_GAP_S = (15.0, 16.0)  # fixes strictly inside are missing
CHANNELS = (
    ("az_a1_left", 1, "left"),
    ("az_a1_right", 1, "right"),
    ("az_a2_left", 2, "left"),
    ("az_a2_right", 2, "right"),
)

# (amplitude [mm], wavelength [m], phase [rad]) per rail
PROFILE = {
    "left": ((1.0, 5.0, 0.3), (2.0, 12.0, 1.1), (3.0, 30.0, 0.0)),
    "right": ((0.8, 5.0, 2.0), (2.5, 12.0, 0.4), (2.0, 30.0, 0.7)),
}
NOISE_AMPLITUDE_M_PER_S2 = 0.02
NOISE_FREQUENCY_HZ = 23.7


def profile_mm(rail: str, distance_m: float) -> float:
    return sum(a * math.sin(2 * math.pi * distance_m / wl + ph) for a, wl, ph in PROFILE[rail])


def acceleration_m_per_s2(rail: str, distance_m: float, time_s: float, channel_phase: float) -> float:
    # d^2/dt^2 of z(v t) = -(2 pi v / wavelength)^2 z-term; mm -> m
    total = 0.0
    for a, wl, ph in PROFILE[rail]:
        omega = 2 * math.pi * SPEED_M_PER_S / wl
        total -= omega**2 * a * 1e-3 * math.sin(2 * math.pi * distance_m / wl + ph)
    noise = NOISE_AMPLITUDE_M_PER_S2 * math.sin(2 * math.pi * NOISE_FREQUENCY_HZ * time_s + channel_phase)
    return total + noise


def wgs84_position(distance_m: float) -> tuple[float, float]:
    """Latitude, longitude [deg] at ``distance_m`` along the line (local radii of curvature)."""
    a = 6378137.0
    f = 1 / 298.257223563
    e2 = f * (2 - f)
    phi = math.radians(START_LAT_DEG)
    w = math.sqrt(1 - e2 * math.sin(phi) ** 2)
    meridian = a * (1 - e2) / w**3
    prime_vertical = a / w
    azimuth = math.radians(AZIMUTH_DEG)
    lat = START_LAT_DEG + math.degrees(distance_m * math.cos(azimuth) / meridian)
    lon = START_LON_DEG + math.degrees(distance_m * math.sin(azimuth) / (prime_vertical * math.cos(phi)))
    return lat, lon


def to_ed50_utm30(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """(lat, lon) WGS84 -> (x, y) EPSG:23030 through the IGN grid, with an explicit pipeline."""
    import pyproj

    pyproj.network.set_network_enabled(False)
    pipeline = (
        "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad "
        f"+step +inv +proj=hgridshift +grids={GRID} +step +proj=utm +zone=30 +ellps=intl"
    )
    transformer = pyproj.Transformer.from_pipeline(pipeline)
    result = []
    for lat, lon in points:
        x, y = transformer.transform(lon, lat, errcheck=True)
        result.append((x, y))
    return result


def csv_text(header: list[str], rows: list[list[str]]) -> str:
    return ",".join(header) + "\n" + "".join(",".join(row) + "\n" for row in rows)


def run_yaml(reference_x: float, reference_y: float, *, name: str) -> str:
    channel_lines = "".join(f"    {n}: {{axle: {axle}, rail: {rail}}}\n" for n, axle, rail in CHANNELS)
    return (
        "format: run/1\n"
        f"name: {name}\n"
        "vehicle:                 # m2_kg, k2_N_per_m, c2_N_s_per_m left out: defaults apply\n"
        "  m1_kg: 130\n"
        "  k1_N_per_m: 1.55e7     # PyYAML reads this as text; the reader must accept it\n"
        "  wheelbase_m: 1.8\n"
        "accelerometers:\n"
        f"  sample_rate_hz: {SAMPLE_RATE_HZ}\n"
        "  units: m/s^2\n"
        "  channels:\n"
        f"{channel_lines}"
        "survey:\n"
        "  crs: EPSG:23030\n"
        "reference:\n"
        f"  milepost_m: {REFERENCE_MILEPOST_M:.1f}\n"
        f"  x: {reference_x:.3f}\n"
        f"  y: {reference_y:.3f}\n"
        "  travel: increasing\n"
    )


def run_files(duration_s: float, trolley_range_m: tuple[float, float], *, name: str) -> dict[str, str]:
    """The four files of a valid run, as text."""
    samples = round(duration_s * SAMPLE_RATE_HZ)
    accel_rows = []
    for i in range(samples):
        t = i / SAMPLE_RATE_HZ
        d = SPEED_M_PER_S * t
        row = [f"{t:.2f}"]
        for number, (_, axle, rail) in enumerate(CHANNELS):
            position = d - (axle - 1) * WHEELBASE_M
            row.append(f"{acceleration_m_per_s2(rail, position, t, 0.9 * number):.6f}")
        accel_rows.append(row)

    gps_rows = []
    for i in range(round(duration_s * GPS_RATE_HZ)):
        t = i / GPS_RATE_HZ
        if GPS_GAP_S[0] < t < GPS_GAP_S[1]:
            continue
        d = SPEED_M_PER_S * t
        lat, lon = wgs84_position(d)
        gps_rows.append([f"{t:.1f}", f"{lat:.8f}", f"{lon:.8f}", f"{45.0 + 0.002 * d:.3f}"])

    start, stop = trolley_range_m
    count = round((stop - start) / TROLLEY_STEP_M) + 1
    distances = [start + k * TROLLEY_STEP_M for k in range(count)]
    xy = to_ed50_utm30([wgs84_position(d) for d in distances + [REFERENCE_DISTANCE_M]])
    reference_x, reference_y = xy.pop()
    trolley_rows = [
        [
            f"{x:.3f}",
            f"{y:.3f}",
            f"{profile_mm('left', d):.4f}",
            f"{profile_mm('right', d):.4f}",
            f"{REFERENCE_MILEPOST_M + d - REFERENCE_DISTANCE_M:.3f}",
        ]
        for d, (x, y) in zip(distances, xy)
    ]
    return {
        "run.yaml": run_yaml(reference_x, reference_y, name=name),
        "accel.csv": csv_text(["t"] + [c[0] for c in CHANNELS], accel_rows),
        "gps.csv": csv_text(["t", "lat", "lon", "alt"], gps_rows),
        "trolley.csv": csv_text(["x", "y", "z_left_mm", "z_right_mm", "milepost_m"], trolley_rows),
    }


# ---------------------------------------------------------------------------
# Broken runs: each one a copy of the tiny valid run with ONE defect.
# ---------------------------------------------------------------------------


def _replace_line(text: str, row: int, new: str) -> str:
    """Replace data row ``row`` (1-based; the header is row 0)."""
    lines = text.split("\n")
    lines[row] = new
    return "\n".join(lines)


def _edit_cell(text: str, row: int, column: str, value: str) -> str:
    lines = text.split("\n")
    index = lines[0].split(",").index(column)
    cells = lines[row].split(",")
    cells[index] = value
    lines[row] = ",".join(cells)
    return "\n".join(lines)


def _drop_column(text: str, column: str) -> str:
    lines = text.split("\n")
    index = lines[0].split(",").index(column)
    return "\n".join(
        ",".join(c for k, c in enumerate(line.split(",")) if k != index) if line else line for line in lines
    )


def _rename_column(text: str, old: str, new: str) -> str:
    header, rest = text.split("\n", 1)
    return ",".join(new if c == old else c for c in header.split(",")) + "\n" + rest


def _cell(text: str, row: int, column: str) -> str:
    lines = text.split("\n")
    return lines[row].split(",")[lines[0].split(",").index(column)]


def _reverse_milepost(text: str) -> str:
    lines = text.rstrip("\n").split("\n")
    index = lines[0].split(",").index("milepost_m")
    values = [line.split(",")[index] for line in lines[1:]]
    out = [lines[0]]
    for line, value in zip(lines[1:], reversed(values)):
        cells = line.split(",")
        cells[index] = value
        out.append(",".join(cells))
    return "\n".join(out) + "\n"


def bad_runs(base: dict[str, str]) -> dict[str, dict[str, str | None]]:
    """Folder name -> files (None: file removed). The error each must raise is in bad_runs/EXPECTED.yaml."""
    yaml_ = base["run.yaml"]
    accel = base["accel.csv"]
    gps = base["gps.csv"]
    trolley = base["trolley.csv"]
    t_49 = _cell(accel, 49, "t")
    t_60 = float(_cell(accel, 60, "t"))
    edits: dict[str, dict[str, str | None]] = {
        "missing_run_yaml": {"run.yaml": None},
        "missing_accel_csv": {"accel.csv": None},
        "missing_gps_csv": {"gps.csv": None},
        "accel_missing_column_t": {"accel.csv": _drop_column(accel, "t")},
        "accel_misnamed_channel_column": {"accel.csv": _rename_column(accel, "az_a1_left", "az_a1_lft")},
        "accel_channel_absent": {"accel.csv": _drop_column(accel, "az_a2_right")},
        "accel_nan": {"accel.csv": _edit_cell(accel, 37, "az_a1_right", "nan")},
        "accel_non_numeric_cell": {"accel.csv": _edit_cell(accel, 12, "az_a2_left", "0.1O3")},
        "accel_empty_cell": {"accel.csv": _edit_cell(accel, 25, "az_a1_left", "")},
        "accel_t_not_increasing": {"accel.csv": _edit_cell(accel, 50, "t", t_49)},
        "accel_t_not_uniform": {"accel.csv": _edit_cell(accel, 60, "t", f"{t_60 + 0.005:.3f}")},
        "accel_t_drifts": {"run.yaml": yaml_.replace("sample_rate_hz: 100\n", "sample_rate_hz: 100.8\n")},
        "accel_too_many_fields": {"accel.csv": _replace_line(accel, 70, accel.split("\n")[70] + ",0.5")},
        "gps_inf": {"gps.csv": _edit_cell(gps, 3, "lon", "inf")},
        "gps_empty": {"gps.csv": gps.split("\n", 1)[0] + "\n"},
        "gps_single_fix": {"gps.csv": "\n".join(gps.split("\n")[:2]) + "\n"},
        "gps_t_not_increasing": {"gps.csv": _edit_cell(gps, 4, "t", _cell(gps, 3, "t"))},
        "gps_lat_out_of_range": {"gps.csv": _edit_cell(gps, 2, "lat", "138.52000000")},
        "gps_missing_alt": {"gps.csv": _drop_column(gps, "alt")},
        "unit_mg": {"run.yaml": yaml_.replace("units: m/s^2", "units: mg")},
        "crs_unknown_epsg_99999": {"run.yaml": yaml_.replace("crs: EPSG:23030", "crs: EPSG:99999")},
        "crs_geographic_epsg_4326": {"run.yaml": yaml_.replace("crs: EPSG:23030", "crs: EPSG:4326")},
        "yaml_unknown_key_typo": {"run.yaml": yaml_.replace("sample_rate_hz:", "sample_rate_hx:")},
        "yaml_format_run2": {"run.yaml": yaml_.replace("format: run/1", "format: run/2")},
        "yaml_bad_rail": {
            "run.yaml": yaml_.replace("az_a1_left: {axle: 1, rail: left}", "az_a1_left: {axle: 1, rail: centre}")
        },
        "yaml_axle_zero": {
            "run.yaml": yaml_.replace("az_a2_right: {axle: 2, rail: right}", "az_a2_right: {axle: 0, rail: right}")
        },
        "yaml_duplicate_key": {"run.yaml": yaml_.replace("  units: m/s^2\n", "  units: m/s^2\n  units: g\n")},
        "yaml_sample_rate_negative": {"run.yaml": yaml_.replace("sample_rate_hz: 100\n", "sample_rate_hz: -100\n")},
        "yaml_reference_missing_y": {
            "run.yaml": "".join(line for line in yaml_.splitlines(keepends=True) if not line.startswith("  y: "))
        },
        "yaml_vehicle_typo": {"run.yaml": yaml_.replace("  m1_kg: 130", "  m1_kgs: 130")},
        "trolley_missing_z_right": {"trolley.csv": _drop_column(trolley, "z_right_mm")},
        "trolley_milepost_decreasing": {"trolley.csv": _reverse_milepost(trolley)},
        "trolley_nan": {"trolley.csv": _edit_cell(trolley, 3, "z_left_mm", "NaN")},
    }
    folders = {}
    for name, changes in edits.items():
        files: dict[str, str | None] = dict(base)
        files.update(changes)
        folders[name] = files
    return folders


def write(root: Path) -> None:
    handmade = root / "runs" / "handmade"
    _write_folder(handmade, run_files(DURATION_S, (TROLLEY_FROM_M, TROLLEY_TO_M), name="handmade-alicante-ne"))
    # tiny valid run: 1 s, trolley over the 12 m travelled (reference point ahead, not passed)
    tiny = run_files(1.0, (0.0, 12.0), name="tiny")
    bad_root = root / "bad_runs"
    _write_folder(bad_root / "valid_base", tiny)
    for name, files in bad_runs(tiny).items():
        _write_folder(bad_root / name, files)


def _write_folder(folder: Path, files: dict[str, str | None]) -> None:
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    for name, text in files.items():
        if text is not None:
            (folder / name).write_bytes(text.encode("utf-8"))


if __name__ == "__main__":
    write(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent)
