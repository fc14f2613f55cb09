"""`trackcal import` end to end: a simulated run exported as loggers write it, imported back and processed.

The reference is processing the simulated run folder itself (its
run.yaml, accel.csv and gps.csv; trolley.csv is left out because no
logger records it and it changes how mileposts are found). The logger files
are written by the libraries themselves (npTDMS's TdmsWriter, asammdf's
MDF.append/save, gpxpy) and NMEA sentences with their checksums.
"""

from __future__ import annotations

import hashlib
import json
import random
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from nptdms import ChannelObject, TdmsWriter

import trackcal.workflows.recording_import as recording_import
from tests.helpers.logger_runs import clockless_pair
from trackcal.io.accel_stream import AccelStream
from trackcal.io.run_reader import read_metadata
from trackcal.cli import main
from trackcal.io.documents import load_yaml
from trackcal.io.shipped import LINES_DIR
from trackcal.simulate import default_line_config, parse_config, simulate, write_simulation
from trackcal.workflows.recording_export import export_run, nmea_sentence
from trackcal.workflows.recording_import import PROVENANCE_FILE

LINE = LINES_DIR / "alicante-l1"


@pytest.fixture(scope="module")
def direct(tmp_path_factory):
    """The shipped simulated run without its trolley survey, processed directly."""
    folder = tmp_path_factory.mktemp("direct") / "run"
    folder.mkdir()
    for name in ("run.yaml", "accel.csv", "gps.csv"):
        shutil.copyfile(LINE / "run" / name, folder / name)
    out = folder.parent / "processed"
    assert main(["process", str(folder), "--out", str(out), "--no-progress"]) == 0
    return folder, pd.read_csv(out / "profile.csv")


def _import_and_process(files, out: Path, *extra: str) -> pd.DataFrame:
    assert (
        main(
            [
                "import",
                "--accel",
                str(files.accel),
                "--gps",
                str(files.gps),
                "--meta",
                str(files.meta),
                "--out",
                str(out / "run"),
                *extra,
            ]
        )
        == 0
    )
    assert main(["process", str(out / "run"), "--out", str(out / "processed"), "--no-progress"]) == 0
    return pd.read_csv(out / "processed" / "profile.csv")


def _assert_same_profile(direct_profile: pd.DataFrame, imported: pd.DataFrame) -> None:
    assert abs(imported.milepost_m.iloc[0] - direct_profile.milepost_m.iloc[0]) <= 0.1
    assert abs(imported.milepost_m.iloc[-1] - direct_profile.milepost_m.iloc[-1]) <= 0.1
    both = pd.merge(direct_profile, imported, on="milepost_m", suffixes=("_direct", "_imported"))
    assert len(both) >= 0.99 * len(direct_profile)
    for rail in ("left", "right"):
        assert np.corrcoef(both[f"z_{rail}_mm_direct"], both[f"z_{rail}_mm_imported"])[0, 1] >= 0.9999


@pytest.mark.parametrize("kind", ["tdms+nmea", "mdf4+gpx"])
def test_an_exported_run_imported_back_processes_as_the_run_itself(direct, tmp_path, kind):
    folder, direct_profile = direct
    files = export_run(folder, tmp_path / "logger", kind=kind)
    imported = _import_and_process(files, tmp_path)
    _assert_same_profile(direct_profile, imported)
    provenance = json.loads((tmp_path / "run" / PROVENANCE_FILE).read_text())
    for source in provenance["sources"]:
        assert source["sha256"] == hashlib.sha256(Path(source["path"]).read_bytes()).hexdigest()
    assert provenance["clock"]["method"] == "the files' absolute times"
    assert [c["unit_used"] for c in provenance["accelerations"]["channels"]] == ["g"] * 4
    assert provenance["accelerations"]["written_as"] == "accel.csv"
    run_yaml = load_yaml((tmp_path / "run" / "run.yaml").read_text())
    assert "source" not in run_yaml["accelerometers"]["channels"]["az_a1_left"]


def test_corrupted_nmea_keeps_the_good_sentences_counts_the_bad_and_processes(direct, tmp_path, capsys):
    folder, direct_profile = direct
    files = export_run(folder, tmp_path / "logger", kind="tdms+nmea")
    lines = files.gps.read_text().splitlines()
    rng = random.Random(19)
    order = list(range(len(lines)))
    rng.shuffle(order)
    bad = set(order[: round(0.05 * len(lines))])
    cut = set(order[len(bad) : len(bad) + round(0.01 * len(lines))])
    damaged = []
    for index, line in enumerate(lines):
        if index in bad:  # one field altered, the checksum left as it was
            line = line.replace(",A,", ",A,9", 1) if ",A," in line else line.replace(",1,08,", ",1,09,", 1)
        elif index in cut:  # the logger stopped writing mid-line
            line = line[: rng.randrange(8, len(line) - 4)]
        damaged.append(line)
    files.gps.write_text("\r\n".join(damaged) + "\r\n")
    imported = _import_and_process(files, tmp_path)
    counts = json.loads((tmp_path / "run" / PROVENANCE_FILE).read_text())["gps"]["counts"]
    assert counts["bad_checksum"] == len(bad)
    assert counts["truncated"] == len(cut)
    assert counts["sentences_used"] == len(lines) - len(bad) - len(cut)
    assert f"bad checksum {len(bad)}" in capsys.readouterr().out
    fixes = pd.read_csv(tmp_path / "run" / "gps.csv")
    lost = {index // 2 for index in bad | cut}  # GGA and RMC of one fix: a fix is lost only with both
    whole = len(lines) // 2 - sum(1 for fix in lost if {2 * fix, 2 * fix + 1} <= bad | cut)
    assert len(fixes) == whole
    both = pd.merge(direct_profile, imported, on="milepost_m", suffixes=("_direct", "_imported"))
    for rail in ("left", "right"):
        assert np.corrcoef(both[f"z_{rail}_mm_direct"], both[f"z_{rail}_mm_imported"])[0, 1] >= 0.999


@pytest.fixture(scope="module")
def second_simulation(tmp_path_factory):
    """Another simulated run of the default line (other seed, 1 km, simulated at 1 kHz to be quick)."""
    document = load_yaml(default_line_config().read_text())
    document["seed"] = 7
    document["speed"]["end_milepost_m"] = 38700.0
    document["simulation"] = {"rate_hz": 1000}
    folder = tmp_path_factory.mktemp("second")
    write_simulation(simulate(parse_config(document)), folder, overwrite=True)
    return folder


def test_the_clock_offset_is_estimated_from_the_signals_within_20_ms_rms(second_simulation, tmp_path):
    """Without absolute times: the offset found from the inter-axle speed against the GPS speed.

    Four cases: the shipped run (187 s) and a second simulated run (1 km,
    other seed), each with the GPS log from the start and from 30 s on (fewer
    speed changes to time by), each with its own speed noise (seeds 1, 3).
    Truth: the accelerometer-clock time of the log's first fix, plus the delay
    the simulator put into the accelerations themselves (its anti-alias
    filter's group delay and acquisition delay, system_delay of the simulator),
    which every signal-based alignment sees. Single cases of a short run can
    miss 20 ms (up to 40 ms seen with the log starting at 45 s): the rms is
    held to the target, each case to 3 times its stated sigma.
    """
    errors = []
    for number, (simulation, first_fix_after_s, seed) in enumerate(
        [(LINE, 0.0, 1), (LINE, 30.0, 3), (second_simulation, 0.0, 1), (second_simulation, 30.0, 3)]
    ):
        pair = clockless_pair(simulation, tmp_path / f"logger{number}", first_fix_after_s=first_fix_after_s, seed=seed)
        out = tmp_path / f"run{number}"
        argv = [
            "import",
            "--accel",
            str(pair.accel),
            "--gps",
            str(pair.gps),
            "--meta",
            str(pair.meta),
            "--out",
            str(out),
        ]
        assert main(argv) == 0
        clock = json.loads((out / PROVENANCE_FILE).read_text())["clock"]
        assert clock["method"] == "estimated from the signals"
        error = clock["offset_s"] - (pair.true_offset_s + pair.signal_delay_s)
        assert 0 < clock["uncertainty_s"] < 0.05 and abs(error) <= 3 * clock["uncertainty_s"]
        assert pd.read_csv(out / "gps.csv").t.iloc[0] == pytest.approx(clock["offset_s"], abs=1e-6)
        errors.append(error)
    assert np.sqrt(np.mean(np.square(errors))) <= 0.02


def test_a_given_clock_offset_is_used_as_given(direct, tmp_path):
    folder, _ = direct
    pair = clockless_pair(LINE, tmp_path / "logger", first_fix_after_s=10.0, seed=3)
    out = tmp_path / "run"
    assert (
        main(
            [
                "import",
                "--accel",
                str(pair.accel),
                "--gps",
                str(pair.gps),
                "--meta",
                str(pair.meta),
                "--out",
                str(out),
                "--clock-offset",
                "10.05",
            ]
        )
        == 0
    )
    provenance = json.loads((out / PROVENANCE_FILE).read_text())
    assert provenance["clock"]["method"] == "given (--clock-offset)"
    assert pd.read_csv(out / "gps.csv").t.iloc[0] == pytest.approx(10.05, abs=1e-9)
    assert "2026-05-02" in provenance["gps"]["notes"][0]  # the date from RMC, and the log crossed midnight
    # the same fixes at the same spacing across midnight (NMEA stamps hold milliseconds)
    written = pd.read_csv(out / "gps.csv").t.to_numpy()
    simulated = pd.read_csv(LINE / "run" / "gps.csv").t.to_numpy()
    simulated = simulated[
        simulated - 0.1 >= 10.0
    ]  # the fixes clockless_pair kept (the simulator's GPS latency is 0.1 s)
    assert np.allclose(written - written[0], simulated - simulated[0], rtol=0, atol=6e-4)


def test_channels_in_mv_with_a_sensitivity_give_the_same_run(direct, tmp_path):
    folder, _ = direct
    files = export_run(folder, tmp_path / "logger", kind="tdms+nmea", unit="mV", sensitivity_mV_per_g=100.0)
    out = tmp_path / "run"
    assert (
        main(
            [
                "import",
                "--accel",
                str(files.accel),
                "--gps",
                str(files.gps),
                "--meta",
                str(files.meta),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    imported = pd.read_csv(out / "accel.csv")
    original = pd.read_csv(folder / "accel.csv")
    # run.yaml of the import says g; the shipped run is in m/s^2
    assert np.allclose(imported.az_a1_left * 9.80665, original.az_a1_left, rtol=1e-9, atol=1e-12)
    channel = json.loads((out / PROVENANCE_FILE).read_text())["accelerations"]["channels"][0]
    # exact: the sensitivity is the value written in META.yaml, parsed
    assert channel["unit_used"] == "mV" and channel["sensitivity_mV_per_g"] == 100.0


def test_mv_without_a_sensitivity_and_an_unknown_unit_are_errors_naming_the_channel(direct, tmp_path, capsys):
    folder, _ = direct
    files = export_run(folder, tmp_path / "mv", kind="tdms+nmea", unit="mV", sensitivity_mV_per_g=100.0)
    meta = load_yaml(files.meta.read_text())
    for entry in meta["accelerometers"]["channels"].values():
        del entry["sensitivity_mV_per_g"]
    files.meta.write_text(yaml.safe_dump(meta, sort_keys=False))
    assert (
        main(
            [
                "import",
                "--accel",
                str(files.accel),
                "--gps",
                str(files.gps),
                "--meta",
                str(files.meta),
                "--out",
                str(tmp_path / "a"),
            ]
        )
        == 2
    )
    assert "az_a1_left" in capsys.readouterr().err and not (tmp_path / "a").exists()
    files = export_run(folder, tmp_path / "furlong", kind="tdms+nmea")
    with TdmsWriter(files.accel) as writer:  # AI2 in a unit nobody should use
        writer.write_segment(
            [
                ChannelObject(
                    "Accelerations",
                    f"AI{index}",
                    np.zeros(1000),
                    properties={"wf_increment": 0.01, "unit_string": "furlong/fortnight^2" if index == 2 else "g"},
                )
                for index in range(4)
            ]
        )
    assert (
        main(
            [
                "import",
                "--accel",
                str(files.accel),
                "--gps",
                str(files.gps),
                "--meta",
                str(files.meta),
                "--out",
                str(tmp_path / "b"),
            ]
        )
        == 2
    )
    message = capsys.readouterr().err
    assert "'Accelerations/AI2'" in message and "furlong/fortnight^2" in message and str(files.accel) in message
    assert not (tmp_path / "b").exists()
    assert not [entry for entry in tmp_path.iterdir() if entry.name.startswith(".")]  # no staging left behind


def test_a_gps_log_without_a_usable_fix_is_refused_naming_the_file_and_nothing_is_written(direct, tmp_path, capsys):
    folder, _ = direct
    files = export_run(folder, tmp_path / "logger", kind="tdms+nmea")
    files.gps.write_text(nmea_sentence("GPGGA,071200.000,,,,,0,00,,,M,,M,,") + "\r\nnot nmea at all\r\n")
    out = tmp_path / "out"
    assert (
        main(
            [
                "import",
                "--accel",
                str(files.accel),
                "--gps",
                str(files.gps),
                "--meta",
                str(files.meta),
                "--out",
                str(out),
            ]
        )
        == 2
    )
    message = capsys.readouterr().err
    assert str(files.gps) in message and "row 1" in message and "fewer than 2 usable GPS fixes" in message
    assert "no_fix 1 (first at line 1)" in message and "truncated 1 (first at line 2)" in message
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["logger"]


def test_the_import_command_is_listed(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "import" in capsys.readouterr().out


def test_the_default_line_ships_its_recording_as_a_tdms_nmea_pair_that_imports_to_its_run(tmp_path):
    shipped = LINE / "logger"
    fresh = export_run(LINE / "run", tmp_path / "fresh", kind="tdms+nmea")
    for path in (fresh.accel, fresh.gps, fresh.meta):
        # exact: the shipped logger files are what the exporter writes
        # from the shipped run on one machine (checks the shipped files are current)
        assert (shipped / path.name).read_bytes() == path.read_bytes(), (
            f"{path.name} differs from a fresh export; regenerate with "
            "'python -m trackcal.workflows.recording_export data/lines/alicante-l1/run data/lines/alicante-l1/logger'"
        )
    out = tmp_path / "run"
    assert (
        main(
            [
                "import",
                "--accel",
                str(shipped / "recording.tdms"),
                "--gps",
                str(shipped / "gps.nmea"),
                "--meta",
                str(shipped / "META.yaml"),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    imported, original = pd.read_csv(out / "accel.csv"), pd.read_csv(LINE / "run" / "accel.csv")
    assert list(imported.columns) == list(original.columns) and len(imported) == len(original)
    assert np.allclose(imported.az_a2_right * 9.80665, original.az_a2_right, rtol=1e-9, atol=1e-12)  # written in g
    fixes, original_fixes = pd.read_csv(out / "gps.csv"), pd.read_csv(LINE / "run" / "gps.csv")
    assert np.allclose(fixes.t, original_fixes.t, rtol=0, atol=5.1e-4)  # NMEA stamps hold milliseconds
    assert np.allclose(fixes[["lat", "lon"]], original_fixes[["lat", "lon"]], rtol=0, atol=1e-8)
    assert np.allclose(fixes.alt, original_fixes.alt, rtol=0, atol=1e-3)


def test_a_long_recording_goes_to_parquet_as_trackcal_process_streams_it(tmp_path, monkeypatch):
    """The Parquet threshold lowered to the default line's 18 675 rows; the values are the CSV import's."""
    shipped = LINE / "logger"
    arguments = [
        "import",
        "--accel",
        str(shipped / "recording.tdms"),
        "--gps",
        str(shipped / "gps.nmea"),
        "--meta",
        str(shipped / "META.yaml"),
    ]
    assert main(arguments + ["--out", str(tmp_path / "csv")]) == 0
    monkeypatch.setattr(recording_import, "PARQUET_ROWS", 10_000)
    assert main(arguments + ["--out", str(tmp_path / "parquet")]) == 0
    assert sorted(p.name for p in (tmp_path / "parquet").iterdir()) == [
        "accel.parquet",
        "gps.csv",
        "import-provenance.json",
        "run.yaml",
    ]
    metadata = read_metadata(tmp_path / "parquet" / "run.yaml")
    stream = AccelStream(tmp_path / "parquet", metadata.accelerometers)
    values = np.concatenate([chunk.values for chunk in stream])
    from_csv = pd.read_csv(tmp_path / "csv" / "accel.csv")
    names = [channel.name for channel in metadata.accelerometers.channels]
    assert values.shape == (len(from_csv), 4) and not stream.events
    # the CSV holds 12 significant digits of the same float64 values
    assert np.allclose(values, from_csv[names].to_numpy() * 9.80665, rtol=1e-10, atol=1e-15)
    # exact: gps.csv is written from the same parsed fixes by the same writer, whatever the accelerations' format
    assert (tmp_path / "parquet" / "gps.csv").read_bytes() == (tmp_path / "csv" / "gps.csv").read_bytes()


def test_a_log_without_dates_is_aligned_by_its_times_of_day_on_the_loggers_day(direct, tmp_path):
    folder, direct_profile = direct
    files = export_run(folder, tmp_path / "logger", kind="tdms+nmea")
    gga_only = [line for line in files.gps.read_text().splitlines() if line.startswith("$GPGGA")]
    files.gps.write_text("\r\n".join(gga_only) + "\r\n")
    imported = _import_and_process(files, tmp_path)
    clock = json.loads((tmp_path / "run" / PROVENANCE_FILE).read_text())["clock"]
    assert clock["method"] == "the files' times of day" and "no date" in clock["date"]
    written, simulated = pd.read_csv(tmp_path / "run" / "gps.csv").t, pd.read_csv(folder / "gps.csv").t
    assert np.allclose(written, simulated, rtol=0, atol=5.1e-4)  # NMEA stamps hold milliseconds
    _assert_same_profile(direct_profile, imported)
