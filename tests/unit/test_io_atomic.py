"""Atomic output: nothing appears half-written when writing fails part-way (failures simulated)."""

from __future__ import annotations

import dataclasses
import hashlib
import os
import shutil
from pathlib import Path

import pytest

import trackcal.io.atomic as atomic
import trackcal.io.run_writer as runio
from trackcal.io.atomic import atomic_output_dir, atomic_write_bytes, atomic_write_text, file_sha256, run_sha256
from trackcal.io.run_reader import read_run
from trackcal.io.run_writer import write_run

HANDMADE = Path(__file__).resolve().parents[1] / "data" / "runs" / "handmade"


class _Boom(RuntimeError):
    pass


def _tree(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_atomic_write_text_replaces_whole_file(tmp_path):
    path = tmp_path / "a.txt"
    atomic_write_text(path, "first\n")
    atomic_write_text(path, "second\nline\n")
    assert path.read_bytes() == b"second\nline\n"
    assert _tree(tmp_path) == ["a.txt"]


def test_atomic_write_keeps_old_content_when_the_write_fails(tmp_path, monkeypatch):
    path = tmp_path / "a.bin"
    atomic_write_bytes(path, b"old")

    def failing_fsync(descriptor):
        raise _Boom("disk full")

    monkeypatch.setattr(atomic.os, "fsync", failing_fsync)
    with pytest.raises(_Boom):
        atomic_write_bytes(path, b"new content")
    assert path.read_bytes() == b"old"
    assert _tree(tmp_path) == ["a.bin"]  # no temporary file left


def test_atomic_output_dir_moves_files_in_and_keeps_unrelated_ones(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    (out / "profile.csv").write_text("old")
    with atomic_output_dir(out) as staging:
        assert staging.parent == tmp_path and staging != out
        (staging / "profile.csv").write_text("new")
        (staging / "plots").mkdir()
        (staging / "plots" / "a.png").write_bytes(b"png")
        assert (out / "profile.csv").read_text() == "old"  # nothing moved before the block ends
    assert (out / "profile.csv").read_text() == "new"
    assert (out / "keep.txt").read_text() == "mine"
    assert (out / "plots" / "a.png").read_bytes() == b"png"
    assert _tree(tmp_path) == ["out", "out/keep.txt", "out/plots", "out/plots/a.png", "out/profile.csv"]


@pytest.mark.parametrize("exchange", [True, False], ids=["exchange", "one-by-one"])
def test_atomic_output_dir_replaces_named_sub_folders_whole(tmp_path, monkeypatch, exchange):
    out = tmp_path / "out"
    (out / "run").mkdir(parents=True)
    (out / "run" / "accel.parquet").write_bytes(b"old long recording")
    (out / "run" / "run.yaml").write_text("old")
    (out / "truth").mkdir()
    (out / "truth" / "summary.yaml").write_text("old")
    (out / "notes.txt").write_text("mine")
    if not exchange:
        monkeypatch.setattr(atomic, "_exchange", lambda first, second: False)
    with atomic_output_dir(out, replaced=("run", "truth", "absent")) as staging:
        (staging / "run").mkdir()
        (staging / "run" / "run.yaml").write_text("new")
        (staging / "run" / "accel.csv").write_text("new")
    # run/ holds only what the block wrote (no old accel.parquet beside the new accel.csv);
    # truth/ was not written, so it stays as it was, as does notes.txt
    assert _tree(out) == ["notes.txt", "run", "run/accel.csv", "run/run.yaml", "truth", "truth/summary.yaml"]
    assert (out / "run" / "run.yaml").read_text() == "new"
    assert (out / "truth" / "summary.yaml").read_text() == "old"
    assert _tree(tmp_path) == ["out"] + ["out/" + name for name in _tree(out)]  # no temporary left


def test_atomic_output_dir_leaves_nothing_on_error(tmp_path):
    out = tmp_path / "deep" / "er" / "out"
    with pytest.raises(_Boom):
        with atomic_output_dir(out) as staging:
            (staging / "profile.csv").write_text("half")
            raise _Boom("processing failed")
    assert list(tmp_path.iterdir()) == []  # not even the parents it created


def test_atomic_output_dir_on_error_keeps_an_existing_folder_as_it_was(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "profile.csv").write_text("old")
    with pytest.raises(_Boom):
        with atomic_output_dir(out) as staging:
            (staging / "profile.csv").write_text("new")
            raise _Boom()
    assert _tree(tmp_path) == ["out", "out/profile.csv"]
    assert (out / "profile.csv").read_text() == "old"


def test_write_run_failing_part_way_leaves_nothing(tmp_path, monkeypatch):
    run = read_run(HANDMADE)
    real_open = open
    opened = []

    def failing_open(path, *args, **kwargs):
        opened.append(Path(path).name)
        if len(opened) == 3:  # run.yaml and accel.csv written, then gps.csv fails
            raise _Boom("disk full")
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(runio, "open", failing_open, raising=False)
    target = tmp_path / "new" / "run"
    with pytest.raises(_Boom):
        write_run(run, target)
    assert opened == ["run.yaml", "accel.csv", "gps.csv"]
    assert list(tmp_path.iterdir()) == []


def test_write_run_failing_at_the_rename_leaves_nothing(tmp_path, monkeypatch):
    run = read_run(HANDMADE)

    def failing_rename(source, target):
        raise _Boom("rename failed")

    monkeypatch.setattr(runio.os, "rename", failing_rename)
    with pytest.raises(_Boom):
        write_run(run, tmp_path / "run")
    assert list(tmp_path.iterdir()) == []


def test_overwrite_failing_at_the_rename_restores_the_old_run(tmp_path, monkeypatch):
    run = read_run(HANDMADE)
    target = write_run(run, tmp_path / "run")
    before = {p.name: p.read_bytes() for p in target.iterdir()}
    real_rename = os.rename
    calls = []

    def second_rename_fails(source, destination):
        calls.append(Path(source).name)
        if len(calls) == 2:  # old -> backup done; new -> place fails
            raise _Boom("rename failed")
        return real_rename(source, destination)

    monkeypatch.setattr(runio.os, "rename", second_rename_fails)
    other = dataclasses.replace(run, metadata=dataclasses.replace(run.metadata, name="x"))
    with pytest.raises(_Boom):
        write_run(other, target, overwrite=True)
    assert {p.name: p.read_bytes() for p in target.iterdir()} == before
    assert _tree(tmp_path) == sorted(["run"] + [f"run/{name}" for name in before])


def test_file_sha256_matches_hashlib(tmp_path):
    path = tmp_path / "f"
    data = bytes(range(256)) * 5000
    path.write_bytes(data)
    assert file_sha256(path) == hashlib.sha256(data).hexdigest()


def test_run_sha256_covers_the_run_files_only_and_in_a_fixed_order(tmp_path):
    folder = tmp_path / "run"
    shutil.copytree(HANDMADE, folder)
    reference = run_sha256(folder)
    assert len(reference) == 64 and run_sha256(HANDMADE) == reference
    (folder / "notes.txt").write_text("not part of the run")
    assert run_sha256(folder) == reference
    gps = (folder / "gps.csv").read_bytes()
    (folder / "gps.csv").write_bytes(gps.replace(b"45.000", b"45.001", 1))
    assert run_sha256(folder) != reference
    (folder / "gps.csv").write_bytes(gps)
    assert run_sha256(folder) == reference
    (folder / "trolley.csv").unlink()
    assert run_sha256(folder) != reference


def test_run_sha256_hashes_the_files_of_an_ordinary_run(tmp_path):
    folder = tmp_path / "run"
    shutil.copytree(HANDMADE, folder)
    run = read_run(folder)
    assert run.known_sha256 is None
    assert run.sha256 == run.files_sha256 == run_sha256(folder)
    in_memory = dataclasses.replace(run, path=None)
    assert in_memory.sha256 is None


def test_run_with_a_known_sha256_returns_it_and_hashes_nothing(tmp_path, monkeypatch):
    run = read_run(HANDMADE)
    known = hashlib.sha256(b"a pass of a day").hexdigest()
    carried = run.with_sha256(known)
    assert carried is not run and run.known_sha256 is None
    assert carried.accel is run.accel and carried.path == run.path

    def no_hashing(folder):
        raise AssertionError("the folder was hashed")

    monkeypatch.setattr("trackcal.io.run.run_sha256", no_hashing)
    assert carried.sha256 == known
    assert dataclasses.replace(run, known_sha256=known).sha256 == known
    assert carried.with_sha256(None).known_sha256 is None
