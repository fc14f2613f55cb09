"""The recordings behind a line map's runs, found again for a calibration (``trackcal calibrate --map``).

A line map keeps each run's profiles and registration, not its recording
(accelerations and GPS are far larger than the profiles). It keeps the
recording's identity: the :func:`trackcal.io.atomic.run_sha256` of the run
folder it was added from. So the map's runs are found again by hashing the
run folders under the folders a user names and matching those hashes; a run
whose folder is not found is reported, never guessed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from trackcal.errors import ConfigError
from trackcal.io.atomic import run_sha256
from trackcal.linemap.snapshot import RunRecord
from trackcal.linemap.store import load_snapshot

__all__ = ["MapRecordings", "find_map_recordings", "run_folders_under"]

#: How deep below a named folder run folders are looked for (the folder, its children, their children).
SEARCH_DEPTH = 2


@dataclass(frozen=True)
class MapRecordings:
    """The map's runs whose recordings were found, and those that were not.

    Attributes
    ----------
    map_path
        The line map.
    found
        ``(record, run folder)`` per run found, in the map's order.
    missing
        The runs whose recording is under none of the folders searched (or whose map row has no hash).
    searched
        The folders searched.
    """

    map_path: Path
    found: tuple[tuple[RunRecord, Path], ...]
    missing: tuple[RunRecord, ...]
    searched: tuple[Path, ...]

    def summary(self) -> str:
        """One line: how many of the map's runs were found, and the names of those that were not."""
        total = len(self.found) + len(self.missing)
        text = (
            f"line map {self.map_path}: {len(self.found)} of its {total} runs "
            f"found under {', '.join(str(p) for p in self.searched)}"
        )
        if self.missing:
            text += f"; not found (left out): {', '.join(record.name for record in self.missing)}"
        return text


def run_folders_under(folder: Path, depth: int = SEARCH_DEPTH) -> list[Path]:
    """Run folders (with a ``run.yaml``) at ``folder`` and up to ``depth`` levels below it, sorted.

    Parameters
    ----------
    folder : Path
        Where to look.
    depth : int
        Levels below ``folder`` searched (0: ``folder`` alone).

    Returns
    -------
    list of Path
        The run folders found.
    """
    if (folder / "run.yaml").is_file():
        return [folder]
    if depth <= 0 or not folder.is_dir():
        return []
    found: list[Path] = []
    for child in sorted(folder.iterdir()):
        if child.is_dir() and not child.is_symlink():
            found.extend(run_folders_under(child, depth - 1))
    return found


def find_map_recordings(
    map_path: str | Path, folders: Sequence[str | Path], *, exclude: Sequence[str | Path] = ()
) -> MapRecordings:
    """The map's runs matched to run folders under ``folders`` by their recordings' hashes.

    Parameters
    ----------
    map_path : str or Path
        The line map (``trackcal process --map`` built it).
    folders : sequence of str or Path
        Where the recordings are kept; each is searched :data:`SEARCH_DEPTH` levels deep.
    exclude : sequence of str or Path
        Run folders already given (the surveyed run, passes named on the command line): a map run whose recording
        is one of them is neither found again nor missing.

    Returns
    -------
    MapRecordings
        Found and missing runs.

    Raises
    ------
    InputError
        Naming the map where it is not a sound line map.
    ConfigError
        Naming a folder to search that does not exist.
    """
    snapshot = load_snapshot(map_path)
    searched = tuple(Path(folder) for folder in folders)
    for folder in searched:
        if not folder.is_dir():
            raise ConfigError(f"--recordings {folder}: no such folder to look for the map's recordings in")
    excluded = {run_sha256(folder) for folder in exclude}
    by_hash: dict[str, Path] = {}
    for folder in searched:
        for candidate in run_folders_under(folder):
            by_hash.setdefault(run_sha256(candidate), candidate)
    found, missing = [], []
    for record in snapshot.runs:
        if record.run_sha256 in excluded:
            continue
        if record.run_sha256 is not None and record.run_sha256 in by_hash:
            found.append((record, by_hash[record.run_sha256]))
        else:
            missing.append(record)
    return MapRecordings(Path(map_path), tuple(found), tuple(missing), searched)
