"""Optuna studies that continue after an interruption and that several workers can share.

Optuna's seeded samplers draw from one random stream for the whole study,
so a study that is interrupted and continued in a new process makes other
trials than one that ran through. Three helpers make a continued study end
with the same trials as an uninterrupted one:

:func:`make_sampler`
    A sampler whose every trial is a function of (seed, trial number, the
    study's history) alone.
:func:`open_study`
    Creates or continues a study; trials a killed process left RUNNING go
    back to WAITING and re-run under their own number and parameters.
:func:`optimise_remaining`
    Runs only the missing trials; with several workers on one study (a
    shared storage) each stops when the study as a whole is full.

Used by the calibration's global stage (:func:`trackcal.calib.optimise.global_search`
with ``resume=True``) and by the sweeps (:mod:`trackcal.sweep.runners`).
"""

from __future__ import annotations

import hashlib
import threading
from typing import Any, Callable, Sequence

__all__ = ["SAMPLER_KINDS", "make_sampler", "make_storage", "open_study", "optimise_remaining"]

#: Kinds of :func:`make_sampler`.
SAMPLER_KINDS = ("tpe", "cmaes", "random")


def _derived_seed(seed: int, number: int, name: str = "") -> int:
    # The text is part of the recorded results (stored studies continue with it): keep it.
    digest = hashlib.sha256(f"trackcal-trial-seed:{seed}:{number}:{name}".encode()).digest()
    return int.from_bytes(digest[:4], "little")


def make_sampler(kind: str, seed: int) -> Any:
    """A seeded Optuna sampler whose trials depend only on (seed, trial number, history).

    Each trial goes to a fresh sampler of the given kind seeded with a hash
    of (``seed``, trial number), and each independently sampled parameter
    to one seeded with (``seed``, trial number, name): continuing a study
    then gives the same trials, and :func:`open_study` re-runs an
    interrupted trial under its own number, its stored parameters kept and
    the missing ones drawn as before.

    Parameters
    ----------
    kind
        ``"tpe"`` (TPESampler, Optuna's defaults), ``"cmaes"``
        (CmaEsSampler; its state lives in the study) or ``"random"``.
    seed
        The seed.

    Returns
    -------
    optuna.samplers.BaseSampler
        The trial-seeded sampler (a fresh ``kind`` sampler per trial).

    Raises
    ------
    ValueError
        For an unknown kind.
    """
    import optuna

    factories: dict[str, Callable[[int], Any]] = {
        "tpe": lambda s: optuna.samplers.TPESampler(seed=s),
        "cmaes": lambda s: optuna.samplers.CmaEsSampler(seed=s, warn_independent_sampling=False),
        "random": lambda s: optuna.samplers.RandomSampler(seed=s),
    }
    if kind not in factories:
        raise ValueError(f"unknown sampler {kind!r}; known: {', '.join(factories)}")
    return _trial_seeded_sampler_class()(factories[kind], int(seed), kind)


_SAMPLER_CLASS: Any = None


def _trial_seeded_sampler_class() -> Any:
    """The sampler class (defined on first use: optuna is imported lazily)."""
    global _SAMPLER_CLASS
    if _SAMPLER_CLASS is not None:
        return _SAMPLER_CLASS
    import optuna

    class TrialSeededSampler(optuna.samplers.BaseSampler):
        """Delegates each trial to ``factory(hash(seed, trial.number))``."""

        def __init__(self, factory: Callable[[int], Any], seed: int, kind: str):
            self._factory = factory
            self._seed = seed
            self._kind = kind
            self._per_trial: dict[int, Any] = {}
            self._lock = threading.Lock()

        def __str__(self) -> str:
            return f"TrialSeededSampler({self._kind}, seed={self._seed})"

        def _for(self, trial: Any) -> Any:
            with self._lock:
                sampler = self._per_trial.get(trial.number)
                if sampler is None:
                    sampler = self._factory(_derived_seed(self._seed, trial.number))
                    self._per_trial[trial.number] = sampler
                return sampler

        def infer_relative_search_space(self, study: Any, trial: Any) -> Any:
            return self._for(trial).infer_relative_search_space(study, trial)

        def sample_relative(self, study: Any, trial: Any, search_space: Any) -> Any:
            return self._for(trial).sample_relative(study, trial, search_space)

        def sample_independent(self, study: Any, trial: Any, param_name: str, param_distribution: Any) -> Any:
            # One stream per parameter: a trial re-run after a kill, with some
            # parameters already stored, draws the others as the first run did.
            sampler = self._factory(_derived_seed(self._seed, trial.number, param_name))
            return sampler.sample_independent(study, trial, param_name, param_distribution)

        def before_trial(self, study: Any, trial: Any) -> None:
            self._for(trial).before_trial(study, trial)

        def after_trial(self, study: Any, trial: Any, state: Any, values: Any) -> None:
            sampler = self._for(trial)
            with self._lock:
                self._per_trial.pop(trial.number, None)
            sampler.after_trial(study, trial, state, values)

        def reseed_rng(self) -> None:
            # Optuna calls this for n_jobs > 1 workers; the per-trial seeds already differ.
            pass

    _SAMPLER_CLASS = TrialSeededSampler
    return _SAMPLER_CLASS


def open_study(
    storage: Any,
    study_name: str,
    *,
    sampler: Any,
    direction: str = "minimize",
    shared: bool = False,
    pruner: Any = None,
) -> Any:
    """Create or continue a study (``load_if_exists=True``).

    Parameters
    ----------
    storage
        An Optuna storage, an RDB URL (``sqlite:///study.db``), a journal
        file ending in ``.log`` (:func:`make_storage`), or
        None (in memory).
    study_name
        Study name.
    sampler
        The sampler (:func:`make_sampler`).
    direction
        ``"minimize"`` or ``"maximize"``.
    shared
        Whether other processes may be working on this study right now. If
        not (one process per study), trials left RUNNING are those of a
        process that was killed: they go back to WAITING, and the next trial
        re-runs each one under its own number (and parameters). If shared,
        they are left to the storage's heartbeat (an RDB storage opened with
        ``heartbeat_interval``).
    pruner
        Optuna pruner; None: Optuna's default.

    Returns
    -------
    optuna.Study
        The study, new or as stored, its interrupted trials back to WAITING unless ``shared``.
    """
    import optuna
    from optuna.trial import TrialState

    if isinstance(storage, (str, bytes)) or hasattr(storage, "__fspath__"):
        storage = make_storage(storage)
    study = optuna.create_study(
        storage=storage, study_name=study_name, sampler=sampler, direction=direction, pruner=pruner, load_if_exists=True
    )
    if not shared:
        for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
            # No public API puts a trial back; the storage method is the one Optuna itself uses.
            study._storage.set_trial_state_values(trial._trial_id, TrialState.WAITING)
    return study


def optimise_remaining(
    study: Any,
    objective: Callable[[Any], float],
    n_trials: int,
    *,
    callbacks: Sequence[Callable[[Any, Any], None]] = (),
    catch: tuple[type[Exception], ...] = (),
) -> int:
    """Optimise until the study holds ``n_trials`` finished trials; return how many this call ran.

    Finished means COMPLETE or PRUNED. A continued study runs only the
    missing trials (WAITING ones first); with several workers on one study
    (a shared storage), each stops as soon as the study as a whole is full,
    so the study ends with the sum of the workers' trials, about
    ``n_trials`` (at most one extra per worker that was mid-trial).

    Parameters
    ----------
    study : optuna.Study
        The study (new or continued).
    objective : callable
        ``objective(trial) -> float``, the value to minimise.
    n_trials : int
        Finished trials the study should hold in the end.
    callbacks : sequence of callable
        More Optuna callbacks ``callback(study, frozen_trial)``.
    catch : tuple of exception types
        Exceptions that fail a trial instead of stopping the optimisation.

    Returns
    -------
    int
        Trials this call ran (0 when the study is already full).
    """
    import optuna
    from optuna.trial import TrialState

    finished_states = (TrialState.COMPLETE, TrialState.PRUNED)
    finished = len(study.get_trials(deepcopy=False, states=finished_states))
    remaining = n_trials - finished
    if remaining <= 0:
        return 0
    ran = [0]

    def _count(_study: Any, _trial: Any) -> None:
        ran[0] += 1

    stop = optuna.study.MaxTrialsCallback(n_trials, states=finished_states)
    study.optimize(
        objective,
        n_trials=remaining,
        callbacks=[_count, stop, *callbacks],
        catch=catch,
        gc_after_trial=False,
        show_progress_bar=False,
    )
    return ran[0]


def make_storage(storage: Any) -> Any:
    """Optuna storage from ``None`` (memory), a URL, a journal path, or a storage object.

    Parameters
    ----------
    storage : None, str, path-like or optuna storage
        ``None``; an RDB URL (containing ``://``); a journal file ending in ``.log``, ``.jsonl`` or
        ``.journal``; or a storage object. Any other path raises ``ValueError``.

    Returns
    -------
    None, str or optuna storage
        What ``optuna.create_study`` takes: ``None`` and URLs and storage objects unchanged, a journal path as a
        ``JournalStorage``.
    """
    import optuna

    if storage is None or not isinstance(storage, (str, bytes)) and not hasattr(storage, "__fspath__"):
        return storage
    text = str(storage)
    if "://" in text:
        return text
    if text.endswith((".log", ".jsonl", ".journal")):
        from optuna.storages.journal import JournalFileBackend

        return optuna.storages.JournalStorage(JournalFileBackend(text))
    raise ValueError(f"storage {text!r}: give an RDB URL (sqlite:///study.db) or a journal file ending in .log")
