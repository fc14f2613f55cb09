"""The Optuna storage of a sweep: URLs (``sqlite:///``, ``journal:PATH``, ``postgresql://``), connections, studies.

The studies themselves (continued after a kill, shared by workers) are
:mod:`trackcal.calib.studies`; this module opens the storage a URL names,
with one clear :class:`trackcal.errors.ConfigError` when it cannot.
"""

from __future__ import annotations

import contextlib
import importlib
import re
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from trackcal.calib import studies as _studies
from trackcal.errors import ConfigError, TrackcalError

__all__ = [
    "resolve_storage_url",
    "redact_url",
    "require_extra",
    "optuna_storage",
    "dispose_storage",
    "check_storage",
    "study_session",
]


def resolve_storage_url(storage: str | None, out_dir: str | Path) -> str | None:
    """The Optuna storage URL a sweep uses.

    Parameters
    ----------
    storage
        None: ``sqlite:///<out>/optuna.db``. ``"memory"``: no storage
        (studies do not survive the process). ``journal:PATH``: an Optuna
        JournalFileBackend file. Otherwise a SQLAlchemy URL
        (``sqlite:///file.db``, ``postgresql://user:password@host:5432/db``).
        Relative file paths are made absolute (workers may run elsewhere).
    out_dir
        The sweep's output folder.
    """
    out_dir = Path(out_dir).resolve()
    if storage is None:
        return f"sqlite:///{out_dir / 'optuna.db'}"
    if storage in ("memory", "none", ""):
        return None
    if storage.startswith("journal:"):
        path = storage[len("journal:") :]
        path = path[2:] if path.startswith("//") else path
        return f"journal:{Path(path).expanduser().resolve()}"
    if storage.startswith("sqlite:///") and not storage.startswith("sqlite:////") and storage != "sqlite:///:memory:":
        return f"sqlite:///{Path(storage[len('sqlite:///') :]).expanduser().resolve()}"
    if "://" not in storage:
        raise ConfigError(
            f"storage {storage!r} is not a URL: give sqlite:///FILE, journal:FILE, postgresql://... or memory"
        )
    return storage


def redact_url(url: str | None) -> str:
    if url is None:
        return "memory (studies do not resume)"
    return re.sub(r"(://[^:/@]+):[^@]*@", r"\1:***@", url)


def require_extra(module: str, extra: str, what: str) -> Any:
    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise ConfigError(
            f"{what} needs the optional dependency {module!r} ({error}); install it with "
            f"pip install 'trackcal[{extra}]'"
        ) from None


def optuna_storage(url: str | None, *, shared: bool = False) -> Any:
    """Open an Optuna storage from a URL of :func:`resolve_storage_url`.

    SQLite gets a write-ahead log and a 60 s lock timeout (several processes
    write to one file; WAL halves the time per trial, measured). PostgreSQL
    and other servers need the extra ``postgres``; PostgreSQL sessions run
    with ``synchronous_commit=off`` (a server crash may lose the last
    trials, which are then run again; it cannot corrupt the study). With ``shared=True`` an
    RDB storage records heartbeats, so that trials of a worker that died are
    failed and re-queued (same parameters) by the surviving workers.

    Returns
    -------
    optuna.storages.BaseStorage or None
        None means in memory.
    """
    import optuna

    if url is None:
        return None
    if url.startswith("journal:"):
        from optuna.storages.journal import JournalFileBackend, JournalStorage

        path = Path(url[len("journal:") :])
        path.parent.mkdir(parents=True, exist_ok=True)
        return JournalStorage(JournalFileBackend(str(path)))
    require_extra("sqlalchemy", "postgres", f"the storage {redact_url(url)}")
    url = _with_postgres_driver(url)
    if url.startswith("sqlite:"):
        import sqlalchemy

        storage = optuna.storages.RDBStorage(url, engine_kwargs={"connect_args": {"timeout": 60}})

        @sqlalchemy.event.listens_for(storage.engine, "connect")
        def _pragmas(connection: Any, _record: Any) -> None:
            cursor = connection.cursor()
            cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA synchronous=NORMAL")
            cursor.close()

        storage.engine.dispose()  # pooled connections predate the pragmas
        return storage
    engine_kwargs: dict[str, Any] = {"pool_pre_ping": True}
    if url.startswith("postgresql+"):
        # An Optuna storage commits many small transactions per trial; not waiting
        # for each to reach the disk makes a trial 2.7x faster (136 -> 50 ms,
        # measured). A server crash may then lose the last trials, never corrupt.
        engine_kwargs["connect_args"] = {"options": "-c synchronous_commit=off"}
    kwargs: dict[str, Any] = {"engine_kwargs": engine_kwargs}
    if shared:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            if hasattr(optuna.storages, "RetryHeartbeatStaleTrialCallback"):  # Optuna >= 4.9
                kwargs["heartbeat_stale_trial_callback"] = optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=3)
            else:  # pragma: no cover - older Optuna
                kwargs["failed_trial_callback"] = optuna.storages.RetryFailedTrialCallback(max_retry=3)
            return optuna.storages.RDBStorage(url, heartbeat_interval=10, grace_period=40, **kwargs)
    return optuna.storages.RDBStorage(url, **kwargs)


def _with_postgres_driver(url: str) -> str:
    """Name the installed PostgreSQL driver in the URL.

    SQLAlchemy 2.1 maps a plain ``postgresql://`` to psycopg 3, while the
    extra ``postgres`` installs psycopg2: use whichever is there.
    """
    scheme, separator, rest = url.partition("://")
    if scheme not in ("postgresql", "postgres") or not separator:
        return url
    try:
        importlib.import_module("psycopg")
        driver = "psycopg"
    except ImportError:
        require_extra("psycopg2", "postgres", f"the storage {redact_url(url)}")
        driver = "psycopg2"
    return f"postgresql+{driver}://{rest}"


def dispose_storage(storage: Any) -> None:
    """Close the connections of an RDB storage (also behind Optuna's cache wrapper)."""
    backend = getattr(storage, "_backend", storage)
    engine = getattr(backend, "engine", None)
    if engine is not None:
        engine.dispose()


def check_storage(url: str | None) -> None:
    """Open the storage once in the driver: creates the schema, and fails early and clearly."""
    if url is None:
        return
    try:
        storage = optuna_storage(url)
    except TrackcalError:
        raise
    except Exception as error:  # noqa: BLE001 - any driver/connection failure, reported in one line
        raise ConfigError(
            f"cannot open the Optuna storage {redact_url(url)}: {type(error).__name__}: {error}"
        ) from None
    dispose_storage(storage)


@contextlib.contextmanager
def study_session(
    storage_url: str | None,
    study_name: str,
    *,
    sampler: Any,
    direction: str = "minimize",
    shared: bool = False,
) -> Iterator[Any]:
    """:func:`trackcal.calib.studies.open_study` on a URL, closing the storage's connections afterwards."""
    storage = optuna_storage(storage_url, shared=shared)
    try:
        yield _studies.open_study(storage, study_name, sampler=sampler, direction=direction, shared=shared)
    finally:
        if storage is not None:
            dispose_storage(storage)
