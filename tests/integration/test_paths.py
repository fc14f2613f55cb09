"""Paths a user may give: spaces, non-ASCII names, symbolic links, relative paths and ``~``.

Every form of the same run folder gives the same profile and defects
(processing-log records the path it was given, so it is compared without
that line).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
HANDMADE = ROOT / "tests" / "data" / "runs" / "handmade"
SMALL_CONFIG = ROOT / "tests" / "data" / "configs" / "small-line.yaml"
TABLE2 = ROOT / "data" / "parameters" / "real_vibroengineering_table2_filter.yaml"


@pytest.fixture
def trackcal(monkeypatch, capsys):
    """``trackcal ARGV`` in-process with HOME and the working folder as given (argv as a script passes it: no shell)."""
    from trackcal.cli import main

    def run(*argv, cwd: Path, home: Path) -> None:
        monkeypatch.setenv("HOME", str(home))
        monkeypatch.chdir(cwd)
        code = main([str(item) for item in argv])
        assert code == 0, capsys.readouterr().err

    return run


@pytest.fixture
def home(tmp_path):
    home = tmp_path / "home dir"
    home.mkdir()
    folder = home / "recordings ñandú" / "línea 1 run"
    folder.parent.mkdir()
    shutil.copytree(HANDMADE, folder)
    (home / "link to run").symlink_to(folder, target_is_directory=True)
    return home


def outputs(folder: Path) -> tuple[bytes, bytes]:
    return (folder / "profile.csv").read_bytes(), (folder / "defects.csv").read_bytes()


def test_process_every_form_of_the_path_gives_the_same_profile(trackcal, home, tmp_path):
    reference = tmp_path / "reference"
    trackcal("process", HANDMADE, "--out", reference, cwd=tmp_path, home=home)
    forms = {
        "absolute, spaces and non-ASCII": (home / "recordings ñandú" / "línea 1 run", home / "out ñ 1", home),
        "relative": (Path("recordings ñandú") / "línea 1 run", Path("out relative"), home),
        "symlinked run folder": (home / "link to run", home / "out link", home),
        "~ (not expanded by a shell)": (Path("~/recordings ñandú/línea 1 run"), Path("~/out tilde"), tmp_path),
        "run.yaml instead of the folder": (home / "link to run" / "run.yaml", home / "out yaml", home),
    }
    for label, (run, out, cwd) in forms.items():
        trackcal("process", run, "--out", out, cwd=cwd, home=home)
        written = (
            Path(str(out).replace("~", str(home)))
            if str(out).startswith("~")
            else (cwd / out if not out.is_absolute() else out)
        )
        assert outputs(written) == outputs(reference), label
    assert not (tmp_path / "~").exists()  # '~' was expanded, not taken as a folder name


def test_symlinked_output_folder_receives_the_outputs_and_stays_a_link(trackcal, home, tmp_path):
    target = home / "real out"
    target.mkdir()
    (home / "out link").symlink_to(target, target_is_directory=True)
    trackcal("process", home / "link to run", "--out", home / "out link", cwd=tmp_path, home=home)
    assert (home / "out link").is_symlink() and (target / "profile.csv").is_file()


def test_other_commands_with_tilde_spaces_and_non_ascii(trackcal, home, tmp_path):
    trackcal("simulate", SMALL_CONFIG, "--out", "~/simulación uno", cwd=tmp_path, home=home)
    assert (home / "simulación uno" / "run" / "accel.csv").is_file()
    trackcal("params", "convert", TABLE2, "--out", "~/parámetros.json", cwd=tmp_path, home=home)
    assert (home / "parámetros.json").is_file()
    trackcal("params", "diff", "~/parámetros.json", TABLE2, cwd=tmp_path, home=home)
    trackcal(
        "calibrate",
        "~/link to run",
        "--stretch",
        "39990:40070",
        "--method",
        "scipy",
        "--no-identifiability",
        "--holdout",
        "0",
        "--no-progress",
        "--out",
        "~/calibrated ñ.yaml",
        cwd=tmp_path,
        home=home,
    )
    assert (home / "calibrated ñ.yaml").is_file()
