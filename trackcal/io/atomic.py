"""Atomic output: nothing appears half-written, whatever fails.

A file is written to a temporary file in the same folder (same file system)
and moved into place with :func:`os.replace`, which is atomic on POSIX and
Windows. A folder of outputs is built in a temporary sibling folder and its
files are moved in only once everything has been written.

Also the hashes used for provenance (:func:`file_sha256`, :func:`run_sha256`).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from trackcal.errors import OutputError

__all__ = [
    "atomic_write_text",
    "atomic_write_bytes",
    "atomic_output_dir",
    "file_sha256",
    "sha256_of",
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
    try:
        handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as error:
        raise OutputError(path, _os_reason(error)) from error
    try:
        os.chmod(temporary, default_mode(directory=False))  # mkstemp makes it private
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException as error:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temporary)
        if isinstance(error, OSError):
            raise OutputError(path, _os_reason(error)) from error
        raise
    return path


def atomic_write_text(path: str | Path, text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_write_bytes`).

    The text is encoded as given: no newline translation, so the bytes on
    disk are the same on every platform.
    """
    return atomic_write_bytes(path, text.encode(encoding))


@contextlib.contextmanager
def atomic_output_dir(final_dir: str | Path, *, replaced: tuple[str, ...] = ()) -> Iterator[Path]:
    """Build outputs in a temporary folder beside ``final_dir``; swap them in on success.

    Usage::

        with atomic_output_dir(out) as staging:
            (staging / "profile.csv").write_text(...)
            (staging / "log.txt").write_text(...)
        # here out/profile.csv and out/log.txt exist, or (on error) nothing changed

    On success ``final_dir`` holds the files the block wrote (sub-folders
    included) and, beside them, the files already in it that the block did
    not write. On an exception inside the block nothing is moved, the
    temporary folder is removed, any parent folders this call created are
    removed again, and the exception propagates (an ``OSError`` as an
    :class:`trackcal.errors.OutputError` naming the output).

    The commit is one atomic step where the system allows it: the files
    that are kept are hard-linked into the staging folder, which is then
    exchanged with ``final_dir`` by ``renameat2(RENAME_EXCHANGE)`` (Linux),
    or renamed onto it where ``final_dir`` does not exist yet. A kill at any
    moment leaves the old folder or the new one, never a mix. Commits into
    the same parent folder are serialised by a lock on that folder, so two
    writers of one output leave one of their results whole. Where the
    exchange is not available (another system, a mount point) the files are
    moved in one after the other: each one atomically, the set not.

    Parameters
    ----------
    final_dir
        The output folder. A symbolic link to a folder is followed (the
        folder it points to receives the outputs).
    replaced
        Names of entries directly inside ``final_dir`` (sub-folders, as a
        rule) that are replaced whole by what the block writes: none of
        their old files is kept beside the new ones. An entry the block
        does not write is kept as it was.

    Yields
    ------
    Path
        The temporary folder to write into.
    """

    final_dir = Path(final_dir)
    if final_dir.is_symlink():
        final_dir = final_dir.resolve()
    if final_dir.exists() and not final_dir.is_dir():
        raise OutputError(final_dir, "the output exists and is not a folder")
    try:
        created_parents = make_parents(final_dir.parent)
        staging = Path(tempfile.mkdtemp(dir=final_dir.parent, prefix=f".{final_dir.name}.", suffix=".tmp"))
        os.chmod(staging, default_mode(directory=True))  # mkdtemp makes it private
    except OSError as error:
        raise OutputError(final_dir, _os_reason(error)) from error
    try:
        yield staging
        with _folder_lock(final_dir.parent):
            _commit(staging, final_dir, replaced=frozenset(replaced))
    except BaseException as error:
        shutil.rmtree(staging, ignore_errors=True)
        remove_empty(created_parents)
        if isinstance(error, OSError) and not isinstance(error, OutputError):
            raise OutputError(final_dir, _os_reason(error)) from error
        raise
    shutil.rmtree(staging, ignore_errors=True)


def _os_reason(error: OSError) -> str:
    where = f" ({error.filename})" if getattr(error, "filename", None) else ""
    return f"cannot write the output: {error.strerror or error}{where}; nothing was written"


@contextlib.contextmanager
def _folder_lock(folder: Path) -> Iterator[None]:
    """An exclusive ``flock`` on a folder (no lock file is left behind); a no-op where unsupported."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    descriptor = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX)
        yield
    finally:
        os.close(descriptor)  # releases the lock


def _exchange(first: Path, second: Path) -> bool:
    """Swap two paths atomically (Linux ``renameat2``); False where the system cannot."""
    function = _renameat2()
    if function is None:
        return False
    at_fdcwd, rename_exchange = -100, 2
    if function(at_fdcwd, os.fsencode(first), at_fdcwd, os.fsencode(second), rename_exchange) == 0:
        return True
    import ctypes

    number = ctypes.get_errno()
    if number in (errno.EINVAL, errno.ENOSYS, errno.EXDEV, errno.EBUSY, errno.ENOTSUP):
        return False  # file system or kernel without the exchange, or a mount point
    raise OSError(number, os.strerror(number), str(second))


_RENAMEAT2: list = []


def _renameat2():
    if not _RENAMEAT2:
        function = None
        try:
            import ctypes

            library = ctypes.CDLL(None, use_errno=True)
            function = library.renameat2
            function.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
            function.restype = ctypes.c_int
        except (OSError, AttributeError):  # not glibc >= 2.28
            function = None
        _RENAMEAT2.append(function)
    return _RENAMEAT2[0]


def _commit(staging: Path, final_dir: Path, *, replaced: frozenset[str] = frozenset()) -> None:
    """Make ``final_dir`` hold the staged files plus its files the staging does not replace.

    An entry of ``final_dir`` named in ``replaced`` that the staging also
    holds contributes none of its files.
    """
    whole = {name for name in replaced if (staging / name).exists() or (staging / name).is_symlink()}
    if not final_dir.exists():
        try:
            os.rename(staging, final_dir)
            return
        except OSError as error:
            if error.errno not in (errno.EEXIST, errno.ENOTEMPTY, errno.EXDEV, errno.EBUSY):
                raise
            final_dir.mkdir(exist_ok=True)
    # the files of final_dir that the block did not write join the staging folder
    for source in sorted(final_dir.rglob("*")):
        relative = source.relative_to(final_dir)
        if relative.parts[0] in whole:
            continue
        target = staging / relative
        if source.is_dir() and not source.is_symlink():
            target.mkdir(exist_ok=True)
        elif not target.exists() and not target.is_symlink():
            target.parent.mkdir(parents=True, exist_ok=True)
            try:
                os.link(source, target, follow_symlinks=False)
            except OSError:
                shutil.copy2(source, target, follow_symlinks=False)
    with contextlib.suppress(OSError):
        os.chmod(staging, final_dir.stat().st_mode & 0o7777)
    if _exchange(staging, final_dir):
        return  # staging now holds the old folder; the caller removes it
    for name in sorted(whole):  # each replaced entry is swapped whole, one after the other
        old = final_dir / name
        if old.exists() or old.is_symlink():
            aside = Path(tempfile.mkdtemp(dir=final_dir, prefix=f".{name}.", suffix=".old"))
            os.rename(old, aside / name)
            os.rename(staging / name, old)
            shutil.rmtree(aside, ignore_errors=True)
        else:
            os.rename(staging / name, old)
    for source in sorted(staging.rglob("*")):
        if source.is_dir():
            continue
        target = final_dir / source.relative_to(staging)
        target.parent.mkdir(parents=True, exist_ok=True)
        os.replace(source, target)


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes, as 64 hexadecimal digits."""
    return sha256_of(Path(path))


def sha256_of(*parts: bytes | Path) -> str:
    """SHA-256 of the parts one after the other: bytes as they are, a path by its file's bytes (read in chunks).

    Parameters
    ----------
    parts
        Bytes, and files.

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    digest = hashlib.sha256()
    for part in parts:
        if isinstance(part, (bytes, bytearray)):
            digest.update(part)
            continue
        with open(part, "rb") as stream:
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


def make_parents(folder: Path) -> list[Path]:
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


def remove_empty(folders: list[Path]) -> None:
    for folder in folders:  # deepest first
        try:
            folder.rmdir()
        except OSError:
            return
