"""Atomic output: nothing appears half-written, whatever fails.

A file is written to a temporary file in the same folder (same file system)
and moved into place with :func:`os.replace`, which is atomic on POSIX and
Windows. A folder of outputs is built in a temporary sibling folder and its
files are moved in only once everything has been written.

Also the hashes used for provenance (:func:`file_sha256`, :func:`run_sha256`).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = [
    "atomic_write_text",
    "atomic_write_bytes",
    "atomic_output_dir",
    "file_sha256",
    "run_sha256",
    "RUN_FILES",
]

#: The files of a run folder, in the fixed order that :func:`run_sha256` hashes them.
RUN_FILES = ("run.yaml", "accel.csv", "gps.csv", "trolley.csv")

_CHUNK_BYTES = 1 << 20


def default_mode(*, directory: bool) -> int:
    """The mode a plain ``open``/``mkdir`` would give under the current umask."""
    umask = os.umask(0)
    os.umask(umask)
    return (0o777 if directory else 0o666) & ~umask


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically.

    The bytes go to a temporary file beside ``path``, are flushed to disk,
    and the temporary file is renamed onto ``path`` with :func:`os.replace`.
    On any error the temporary file is removed and ``path`` is untouched
    (an existing file keeps its old content).

    Parameters
    ----------
    path
        Destination file. Its folder must exist.
    data
        Content.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(temporary, default_mode(directory=False))  # mkstemp makes it private
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temporary)
        raise
    return path


def atomic_write_text(path: str | Path, text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_write_bytes`).

    The text is encoded as given: no newline translation, so the bytes on
    disk are the same on every platform.
    """
    return atomic_write_bytes(path, text.encode(encoding))


@contextlib.contextmanager
def atomic_output_dir(final_dir: str | Path) -> Iterator[Path]:
    """Build outputs in a temporary folder beside ``final_dir``; move them in on success.

    Usage::

        with atomic_output_dir(out) as staging:
            (staging / "profile.csv").write_text(...)
            (staging / "log.txt").write_text(...)
        # here out/profile.csv and out/log.txt exist, or (on error) nothing changed

    On success ``final_dir`` is created if missing, files already in it that
    the block did not write are kept, and each written file (sub-folders
    included) replaces its namesake with :func:`os.replace`. On an exception
    inside the block nothing is moved, the temporary folder is removed, any
    parent folders this call created are removed again, and the exception
    propagates.

    Each file is replaced atomically; the set of files is moved in one after
    the other once all are complete, so a crash (power loss) in that last
    step can leave some new and some old files, never a truncated one.

    Parameters
    ----------
    final_dir
        The output folder.

    Yields
    ------
    Path
        The temporary folder to write into.
    """
    final_dir = Path(final_dir)
    if final_dir.exists() and not final_dir.is_dir():
        raise NotADirectoryError(f"output {final_dir} exists and is not a folder")
    created_parents = _make_parents(final_dir.parent)
    staging = Path(tempfile.mkdtemp(dir=final_dir.parent, prefix=f".{final_dir.name}.", suffix=".tmp"))
    os.chmod(staging, default_mode(directory=True))  # mkdtemp makes it private
    try:
        yield staging
        final_dir.mkdir(exist_ok=True)
        for source in sorted(staging.rglob("*")):
            if source.is_dir():
                continue
            target = final_dir / source.relative_to(staging)
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(source, target)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        _remove_empty(created_parents)
        raise
    shutil.rmtree(staging, ignore_errors=True)


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes, as 64 hexadecimal digits."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for chunk in iter(lambda: stream.read(_CHUNK_BYTES), b""):
            digest.update(chunk)
    return digest.hexdigest()


def run_sha256(run_folder: str | Path) -> str:
    """SHA-256 over the files of a run folder, for provenance.

    The files of the format (:data:`RUN_FILES`: run.yaml, accel.csv,
    gps.csv, trolley.csv) that exist are hashed in that fixed order; for each
    one its name, its length in bytes and its bytes enter the digest, so that
    moving content from one file to another changes the hash. Other files in
    the folder (notes, exports) do not enter it.

    Parameters
    ----------
    run_folder
        The run folder.

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    folder = Path(run_folder)
    if not folder.is_dir():
        raise NotADirectoryError(f"run folder {folder} does not exist or is not a folder")
    digest = hashlib.sha256(b"trackcal run_sha256 v1\n")
    for name in RUN_FILES:
        path = folder / name
        if not path.is_file():
            continue
        digest.update(f"{name}\n{path.stat().st_size}\n".encode())
        with open(path, "rb") as stream:
            for chunk in iter(lambda: stream.read(_CHUNK_BYTES), b""):
                digest.update(chunk)
    return digest.hexdigest()


def _make_parents(folder: Path) -> list[Path]:
    """Create ``folder`` and missing ancestors; return those created, deepest first."""
    missing = []
    current = folder
    while not current.exists():
        missing.append(current)
        if current.parent == current:
            break
        current = current.parent
    folder.mkdir(parents=True, exist_ok=True)
    return missing


def _remove_empty(folders: list[Path]) -> None:
    for folder in folders:  # deepest first
        try:
            folder.rmdir()
        except OSError:
            return
