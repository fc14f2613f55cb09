"""Search: Optuna for the global stage, IPOPT (CasADi, exact Hessian) for the local one.

``calibrate(problems, method=...)`` runs one rail after the other and returns
a :class:`trackcal.calib.result.CalibrationResult`; every method returns that type.

``hybrid`` (default)
    Optuna (seeded CMA-ES or TPE) over the unit encoding of the free
    parameters (bounds and breakpoint order hold for every sample), the
    start values enqueued as the first trial; then IPOPT from the best few
    distinct trials; the best local optimum wins.
``optuna``
    The global stage alone.
``casadi``
    IPOPT alone, from the start values and from ``local_starts - 1`` seeded
    random points of the unit cube.
``scipy``
    The plain baseline (:mod:`trackcal.calib.baseline`): differential evolution, then
    Nelder-Mead, on the numpy objective.

Pruning
-------
Optuna pruners stop a trial from its intermediate values. Here a trial is one
closed-form objective evaluation; with ``pruner=LowerBoundPruner()`` and
``chunks > 1`` (Parseval form) a trial evaluates its band bins chunk by
chunk; each partial sum is a lower bound of the final cost, so the pruner
stops a trial as soon as it cannot beat the best one (exact: no trial that
would have been best is pruned). It pays only where the objective dominates
the sampler's own cost per trial, which is not the case at the default
sizes (the benchmark prints the share): off by default.
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, field, fields, replace
from typing import Any, Callable, Iterator, Mapping, Sequence

import numpy as np

from trackcal.calib.baseline import projected_gradient_norm, scipy_baseline
from trackcal.calib.error_measure import ErrorMeasure
from trackcal.calib.objective import CasadiObjective, build_objective
from trackcal.calib.problem import CalibrationProblem
from trackcal.calib.result import CalibrationResult, RailResult
from trackcal.calib.studies import make_sampler, make_storage, open_study, optimise_remaining
from trackcal.model.names import unknown_name_message

__all__ = [
    "METHODS",
    "SAMPLERS",
    "SearchOptions",
    "calibrate",
    "calibrate_rail",
    "global_search",
    "local_search",
    "gauss_newton_search",
    "LowerBoundPruner",
    "make_storage",
    "projected_gradient_norm",
]

METHODS = ("hybrid", "optuna", "casadi", "scipy")
SAMPLERS = ("cmaes", "tpe", "random")
DEFAULT_TRIALS = {"hybrid": 100, "optuna": 1000, "casadi": 0, "scipy": 200}
DEFAULT_LOCAL_STARTS = 3
#: Two trials closer than this (max-norm in the unit cube) count as one start.
DISTINCT_START_DISTANCE = 0.1

Progress = Callable[[int], Any]


@dataclass
class GlobalOutcome:
    """Result of the Optuna stage.

    Attributes
    ----------
    ranked_values : list of dict of str to float
        Physical values of every complete trial, best first.
    ranked_costs : list of float
        Their objectives [mm^2], in the same order.
    history : list of float
        Objective of every trial in the order run [mm^2] (NaN for a pruned or failed one).
    evaluations : int
        Trials in the study.
    pruned : int
        Trials pruned.
    wall_time_s, objective_time_s : float
        Wall time of the stage and the part spent in the objective [s].
    study : optuna.Study
        The Optuna study the trials are in (stored, where a storage was given).
    """

    ranked_values: list[dict[str, float]]
    ranked_costs: list[float]
    history: list[float]
    evaluations: int
    pruned: int
    wall_time_s: float
    objective_time_s: float
    study: Any = None


@dataclass
class LocalOutcome:
    """Result of the IPOPT stage.

    Attributes
    ----------
    u : numpy.ndarray
        Best optimum in the search coordinates.
    cost : float
        Its objective [mm^2].
    status : str
        The solver's message for it.
    success : bool
        Whether the solver reported success for it.
    evaluations : int
        Objective and gradient calls of all starts.
    wall_time_s : float
        Wall time of the stage [s].
    history : list of float
        Objective per iteration (IPOPT) or per start (least squares) [mm^2].
    per_start : list of dict
        Per start: cost [mm^2], iterations, status, evaluations, wall time [s].
    """

    u: np.ndarray
    cost: float
    status: str
    success: bool
    evaluations: int
    wall_time_s: float
    history: list[float]
    per_start: list[dict[str, Any]] = field(default_factory=list)


# ------------------------------------------------------------------ public
@dataclass(frozen=True)
class SearchOptions:
    """How :func:`calibrate` and :func:`calibrate_rail` search (the same for every rail).

    Attributes
    ----------
    method
        ``hybrid`` (default), ``optuna``, ``casadi`` or ``scipy``.
    trials
        Global-stage trials per rail (None: :data:`DEFAULT_TRIALS` of the
        method, 100 for hybrid, 200 for scipy, 1000 for optuna).
    seed
        Seed of the samplers and random starts (recorded in the result).
    sampler
        ``cmaes`` (default), ``tpe`` or ``random``.
    local_starts
        IPOPT starts per rail (best distinct trials, or random for ``casadi``).
    storage
        ``None`` (in memory), an RDB URL (``sqlite:///study.db``), a path
        ending in ``.log`` / ``.jsonl`` (JournalFileBackend), or an Optuna storage.
    study_name
        Base name of the studies (``<name>-<rail>`` in :func:`calibrate`;
        the study itself in :func:`calibrate_rail`).
    pruner
        Optional Optuna pruner (see module docstring), with ``chunks > 1``.
    chunks
        Band-bin chunks per trial (intermediate values for the pruner).
    ipopt_options
        Extra CasADi/IPOPT options.
    progress
        Called with the number of steps done (trials, local starts), e.g. ``tqdm.update``.
    resume
        With a storage and a study name: continue the studies that are there
        (an interrupted calibration) instead of creating them afresh; see
        :func:`global_search`.
    shared
        With ``resume``: other processes search the same studies at the same
        time (a shared storage); the studies stop when they hold ``trials``
        trials, whoever ran them.
    """

    method: str = "hybrid"
    trials: int | None = None
    seed: int = 0
    sampler: str = "cmaes"
    local_starts: int = DEFAULT_LOCAL_STARTS
    storage: Any = None
    study_name: str | None = None
    pruner: Any = None
    chunks: int = 1
    ipopt_options: Mapping[str, Any] | None = None
    progress: Progress | None = None
    resume: bool = False
    shared: bool = False

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(unknown_name_message(self.method, METHODS, "method"))

    @classmethod
    def of(cls, options: "SearchOptions | None", keywords: Mapping[str, Any]) -> "SearchOptions":
        """``options``, or the options from keywords (not both); an unknown keyword suggests the right name.

        Parameters
        ----------
        options : SearchOptions or None
            Options given whole.
        keywords : mapping of str to object
            Options given as field names and values (only when ``options`` is None).

        Returns
        -------
        SearchOptions
            ``options`` itself, or built from ``keywords``; ``TypeError`` when both are given or a keyword is
            unknown.
        """
        if options is not None:
            if keywords:
                raise TypeError("give the search options either as a SearchOptions or as keywords, not both")
            return options
        known = tuple(f.name for f in fields(cls))
        for name in keywords:
            if name not in known:
                raise TypeError(unknown_name_message(name, known, "search option"))
        return cls(**keywords)


def calibrate(
    problems: CalibrationProblem | Mapping[str, CalibrationProblem],
    options: SearchOptions | None = None,
    **keywords: Any,
) -> CalibrationResult:
    """Calibrate one or more rails.

    Parameters
    ----------
    problems
        One problem, or ``{rail: problem}``.
    options
        :class:`SearchOptions`; or, for convenience, its fields as keywords
        (not both).
    **keywords
        Fields of :class:`SearchOptions` (``method``, ``trials``, ``seed``, ...), when ``options`` is not given.

    Returns
    -------
    CalibrationResult
        One :class:`~trackcal.calib.result.RailResult` per rail, the method, the seed and the wall time [s].
    """
    options = SearchOptions.of(options, keywords)
    if isinstance(problems, CalibrationProblem):
        problems = {problems.rail: problems}
    start = time.perf_counter()
    rails = {}
    for rail, problem in problems.items():
        study_name = f"{options.study_name}-{rail}" if options.study_name else None
        rails[rail] = calibrate_rail(problem, replace(options, study_name=study_name))
    return CalibrationResult(
        rails=rails, method=options.method, seed=options.seed, wall_time_s=time.perf_counter() - start
    )


def calibrate_rail(
    problem: CalibrationProblem,
    options: SearchOptions | None = None,
    *,
    objective: CasadiObjective | None = None,
    **keywords: Any,
) -> RailResult:
    """Calibrate one rail; see :func:`calibrate` (``objective``: a prebuilt one of the problem).

    Parameters
    ----------
    problem : CalibrationProblem
        The rail's problem.
    options : SearchOptions, optional
        How to search; or its fields as ``keywords`` (not both).
    objective : CasadiObjective, optional
        The problem's CasADi objective, if already built (it is built otherwise; unused by ``scipy``).
    **keywords
        Fields of :class:`SearchOptions`, when ``options`` is not given.

    Returns
    -------
    RailResult
        The best point found: values, cost [mm^2], misfit [mm RMS], gradient norm, evaluations, history and the
        stages' figures.
    """
    options = SearchOptions.of(options, keywords)
    method, seed = options.method, options.seed
    trials = DEFAULT_TRIALS[method] if options.trials is None else int(options.trials)
    if trials < 0 or options.local_starts < 0:
        raise ValueError("trials and local_starts must be >= 0")
    start = time.perf_counter()
    if method == "scipy":
        return scipy_baseline(problem, budget=trials, seed=seed, progress=options.progress)
    objective = objective or build_objective(problem)
    initial_u = problem.encode()
    best = _Best(initial_u, float(objective.evaluate(initial_u)), "start values")
    if method in ("hybrid", "optuna") and trials > 0:
        starts = _global_stage(problem, objective, options, trials, best)
    else:
        rng = np.random.default_rng(seed)
        parameterisation = problem.parameterisation
        starts = [initial_u] + [
            problem.encode(parameterisation.unit_to_values({n: rng.uniform() for n in parameterisation.free}))
            for _ in range(max(0, options.local_starts - 1))
        ]
    if method in ("hybrid", "casadi") and starts:
        _local_stage(objective, starts, options, best)
    return _rail_result(
        problem,
        objective,
        best.u,
        best.cost,
        method,
        seed,
        best.evaluations,
        time.perf_counter() - start,
        best.history,
        best.status,
        best.stages,
    )


@dataclass
class _Best:
    """The search so far: the best point, its cost and how it was found, the evaluations and the stages' figures."""

    u: np.ndarray
    cost: float
    status: str
    evaluations: int = 0
    history: list[tuple[float, float]] = field(default_factory=list)
    stages: dict[str, dict[str, Any]] = field(default_factory=dict)


def _global_stage(
    problem: CalibrationProblem, objective: CasadiObjective, options: SearchOptions, trials: int, best: _Best
) -> list[np.ndarray]:
    """The Optuna stage: updates ``best``;
    returns the distinct starts of the local stage (the start values among them)."""
    outcome = global_search(
        problem,
        objective,
        trials=trials,
        seed=options.seed,
        sampler=options.sampler,
        storage=options.storage,
        study_name=options.study_name,
        pruner=options.pruner,
        chunks=options.chunks,
        progress=options.progress,
        resume=options.resume,
        shared=options.shared,
    )
    best.history += [(i + 1.0, c) for i, c in enumerate(outcome.history)]
    best.evaluations += outcome.evaluations
    best.stages["global"] = {
        "sampler": options.sampler,
        "trials": outcome.evaluations,
        "pruned": outcome.pruned,
        "wall_time_s": outcome.wall_time_s,
        "objective_time_s": outcome.objective_time_s,
        "best_cost": outcome.ranked_costs[0],
    }
    best.u = problem.encode(outcome.ranked_values[0])
    best.cost, best.status = outcome.ranked_costs[0], f"best of {outcome.evaluations} {options.sampler} trials"
    starts = _distinct_starts(problem, outcome.ranked_values, options.local_starts)
    initial_u = problem.encode()
    if options.local_starts > 0 and not any(np.allclose(start_u, initial_u) for start_u in starts):
        starts.append(initial_u)  # the start values always get a local search too
    return starts


def _local_stage(objective: CasadiObjective, starts: list[np.ndarray], options: SearchOptions, best: _Best) -> None:
    """IPOPT from each start: updates ``best`` where it improves (always for the casadi method)."""
    local = local_search(objective, starts, ipopt_options=options.ipopt_options, progress=options.progress)
    offset = best.evaluations
    stride = local.evaluations / max(1, len(local.history))
    best.history += [(offset + (i + 1) * stride, c) for i, c in enumerate(local.history)]
    best.evaluations += local.evaluations
    best.stages["local"] = {
        "starts": len(starts),
        "evaluations": local.evaluations,
        "wall_time_s": local.wall_time_s,
        "best_cost": local.cost,
        "per_start": local.per_start,
    }
    if local.cost <= best.cost or options.method == "casadi":
        best.u, best.cost, best.status = local.u, local.cost, local.status


# ------------------------------------------------------------ global stage
def global_search(
    problem: CalibrationProblem,
    objective: CasadiObjective | None = None,
    *,
    trials: int = 200,
    seed: int = 0,
    sampler: str = "cmaes",
    storage: Any = None,
    study_name: str | None = None,
    pruner: Any = None,
    chunks: int = 1,
    progress: Progress | None = None,
    enqueue_start: bool = True,
    resume: bool = False,
    shared: bool = False,
) -> GlobalOutcome:
    """The Optuna stage: ``trials`` seeded trials over the unit encoding.

    Non-ordered parameters are suggested physically (``log=True`` for log
    parameters); each free breakpoint as ``<name>:fraction`` of the interval
    its bounds and its neighbours leave (:meth:`Parameterisation.unit_to_values`).

    Parameters
    ----------
    problem : CalibrationProblem
        The rail's problem.
    objective : CasadiObjective, optional
        Its CasADi objective (built when not given).
    trials : int
        Trials to run (with ``resume``: finished trials the study must hold).
    seed : int
        Seed of the sampler.
    sampler : {'cmaes', 'tpe', 'random'}
        Optuna sampler.
    storage : object, optional
        ``None`` (in memory), an RDB URL, a ``.log``/``.jsonl`` journal path, or an Optuna storage
        (:func:`trackcal.calib.studies.make_storage`).
    study_name : str, optional
        Name of the study in the storage.
    pruner : optuna.pruners.BasePruner, optional
        With ``chunks > 1`` (Parseval form only): prunes trials from their partial costs.
    chunks : int
        Band-bin chunks per trial, reported as intermediate values.
    progress : callable, optional
        Called with 1 after every trial.
    enqueue_start : bool
        Enqueue the problem's start values as the first trial.
    resume
        With a ``storage`` and a ``study_name``: create the study or
        continue the one that is there (:func:`trackcal.calib.studies.open_study`),
        with the trial-seeded sampler :func:`trackcal.calib.studies.make_sampler`
        (each trial a function of seed, trial number and history, so a
        study killed and continued ends with the trials of one that ran
        through), the start point enqueued only into an empty study, and
        only the missing trials run (:func:`trackcal.calib.studies.optimise_remaining`)
        until the study holds ``trials`` finished trials. The outcome ranks
        every complete trial of the study, those of earlier attempts too;
        ``history`` and ``evaluations`` cover the whole study, ``progress``
        and the times only the trials run now. Without a storage the study
        lives in memory (nothing to continue) but has the same sampler, so
        its trials do not depend on the storage. Without ``resume`` (the
        default) the study is created afresh (a name already in the storage
        is an error) with the same sampler: ``trackcal calibrate`` and a
        sweep case of the same seed search the same trials.
    shared
        With ``resume``: other processes may be searching this study right
        now; trials left RUNNING are theirs (not reset), and this call stops
        as soon as the study as a whole holds ``trials`` finished trials.
        The start point is enqueued by the worker that creates the study
        (so once, however many open it at the same time; a study created
        empty beforehand by someone else gets none).
        The storage should then be an RDB storage with heartbeats, so that
        a worker that dies does not leave its trials RUNNING for ever.

    Returns
    -------
    GlobalOutcome
        The study's complete trials ranked by cost [mm^2] with their values, the history, counts and times.
    """
    import optuna

    _check_search_options(problem, sampler, pruner, chunks)
    objective = objective or build_objective(problem)
    p = problem.parameterisation
    start = time.perf_counter()
    objective_time = 0.0

    bin_chunks = _pruning_chunks(problem, pruner, chunks)

    def target(trial) -> float:
        nonlocal objective_time
        u = problem.encode(_suggest_values(trial, p))
        tic = time.perf_counter()
        try:
            if bin_chunks is None:
                return objective.evaluate(u)
            return _chunked_cost(objective.measure, u, bin_chunks, trial, optuna.TrialPruned)
        finally:
            objective_time += time.perf_counter() - tic
            if progress is not None:
                progress(1)

    storage = make_storage(storage)
    pruner = pruner if pruner is not None else optuna.pruners.NopPruner()
    with _quiet_optuna():
        study = _open_search_study(
            storage,
            study_name,
            make_sampler(sampler, seed),
            pruner,
            resume=resume,
            shared=shared,
            start=_trial_params(p, p.initial_values()) if enqueue_start else None,
        )
        if resume:
            optimise_remaining(study, target, trials)
        else:
            study.optimize(target, n_trials=trials, catch=())
    return _global_outcome(study, p, time.perf_counter() - start, objective_time)


def _check_search_options(problem: CalibrationProblem, sampler: str, pruner: Any, chunks: int) -> None:
    """ValueError for an unknown sampler, or for chunked pruning outside the Parseval form."""
    if sampler not in SAMPLERS:
        raise ValueError(unknown_name_message(sampler, SAMPLERS, "sampler"))
    if pruner is not None and chunks > 1 and problem.form != "parseval":
        raise ValueError("chunked evaluation for pruning needs the Parseval form (window = stretch)")


def _pruning_chunks(problem: CalibrationProblem, pruner: Any, chunks: int) -> list[np.ndarray] | None:
    """The band bins' indices in ``chunks`` parts, one intermediate value each, when a pruner uses them; else None."""
    return (
        np.array_split(np.arange(problem.wavenumber_rad_per_m.size), chunks)
        if pruner is not None and chunks > 1
        else None
    )


def _open_search_study(
    storage: Any,
    study_name: str | None,
    sampler: Any,
    pruner: Any,
    *,
    resume: bool,
    shared: bool,
    start: dict[str, float] | None,
) -> Any:
    """The study of the global stage, with the start point enqueued into it once.

    With ``resume`` the study is created or continued (:func:`trackcal.calib.studies.open_study`)
    and the start point goes only into an empty study; without, it is created afresh.
    """
    import optuna

    if not resume:
        study = optuna.create_study(
            direction="minimize",
            sampler=sampler,
            storage=storage,
            study_name=study_name,
            pruner=pruner,
            load_if_exists=False,
        )
        if start is not None:
            study.enqueue_trial(start)
        return study
    coordinated = shared and storage is not None and bool(study_name)
    created = False
    if coordinated:
        # Of several workers opening one study at once, only the one whose
        # create succeeds (atomic in every storage) enqueues the start point;
        # "is it empty?" would let two of them see it empty and both enqueue.
        try:
            optuna.create_study(storage=storage, study_name=study_name, direction="minimize")
            created = True
        except optuna.exceptions.DuplicatedStudyError:
            pass
    study = open_study(storage, study_name, sampler=sampler, direction="minimize", shared=shared, pruner=pruner)
    if start is not None and (created if coordinated else not study.get_trials(deepcopy=False)):
        # Only into an empty study: a continued one has (or had) its start trial.
        study.enqueue_trial(start)
    return study


def _global_outcome(study: Any, p: Any, wall_time_s: float, objective_time_s: float) -> GlobalOutcome:
    """The complete trials of the study ranked by cost, decoded to values."""
    import optuna

    all_trials = study.get_trials(deepcopy=False)  # the default deep copy cost 40 % of the stage
    complete = [t for t in all_trials if t.state == optuna.trial.TrialState.COMPLETE]
    pruned = sum(1 for t in all_trials if t.state == optuna.trial.TrialState.PRUNED)
    if not complete:
        raise RuntimeError("no Optuna trial completed")
    ranked = sorted(complete, key=lambda t: t.value)
    history = [t.value if t.state == optuna.trial.TrialState.COMPLETE else math.nan for t in all_trials]
    return GlobalOutcome(
        ranked_values=[_values_from_trial(p, t.params) for t in ranked],
        ranked_costs=[float(t.value) for t in ranked],
        history=[float(h) for h in history],
        evaluations=len(all_trials),
        pruned=pruned,
        wall_time_s=wall_time_s,
        objective_time_s=objective_time_s,
        study=study,
    )


class LowerBoundPruner:
    """Prune a trial once its partial cost (a lower bound of its final cost) reaches the best final cost.

    Exact for objectives that are sums of non-negative terms reported
    cumulatively: a pruned trial could not have become the best.
    """

    def __new__(cls):
        import optuna

        class _LowerBoundPruner(optuna.pruners.BasePruner):
            def prune(self, study, trial) -> bool:
                step = trial.last_step
                if step is None:
                    return False
                try:
                    best = study.best_value
                except ValueError:
                    return False
                return trial.intermediate_values[step] >= best

        return _LowerBoundPruner()


# ------------------------------------------------------------- local stage
def local_search(
    objective: CasadiObjective,
    starts: Sequence[np.ndarray],
    *,
    ipopt_options: Mapping[str, Any] | None = None,
    progress: Progress | None = None,
) -> LocalOutcome:
    """IPOPT (exact Hessian) from each start; the best optimum wins.

    A problem with the passes' consistency over the line
    (:func:`trackcal.calib.pooling.joint`) and no ordering constraints is solved
    by Gauss-Newton instead (:func:`gauss_newton_search`): its exact Hessian
    costs more to build than the whole search.

    Parameters
    ----------
    objective : CasadiObjective
        The problem's CasADi objective.
    starts : sequence of numpy.ndarray
        Start points in the search coordinates u (clipped to the box bounds), at least one.
    ipopt_options : mapping of str to object, optional
        Extra CasADi/IPOPT options.
    progress : callable, optional
        Called with 1 after every start.

    Returns
    -------
    LocalOutcome
        The best optimum, its cost [mm^2] and status, the evaluations, time and per-start figures.
    """
    problem = objective.problem
    if problem.consistency is not None and problem.constraint_bounds()[0].size == 0:
        return gauss_newton_search(objective, starts, progress=progress)
    start = time.perf_counter()
    solver = objective.nlp_solver(dict(ipopt_options or {}))
    lbx, ubx = problem.vector_bounds()
    lbg, ubg = problem.constraint_bounds()
    best: tuple[float, np.ndarray, str, bool] | None = None
    evaluations = 0
    history: list[float] = []
    per_start = []
    for u0 in starts:
        tic = time.perf_counter()
        solution = solver(x0=np.clip(u0, lbx, ubx), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = solver.stats()
        u = np.asarray(solution["x"], dtype=float).ravel()
        cost = float(solution["f"])
        calls = int(stats.get("n_call_nlp_f", 0)) + int(stats.get("n_call_nlp_grad_f", 0))
        evaluations += calls
        iterations = stats.get("iterations", {})
        history += [float(v) for v in iterations.get("obj", [])]
        per_start.append(
            {
                "cost": cost,
                "iterations": int(stats.get("iter_count", 0)),
                "status": str(stats.get("return_status", "")),
                "evaluations": calls,
                "wall_time_s": time.perf_counter() - tic,
            }
        )
        if best is None or cost < best[0]:
            best = (cost, u, str(stats.get("return_status", "")), bool(stats.get("success", False)))
        if progress is not None:
            progress(1)
    assert best is not None
    return LocalOutcome(
        u=best[1],
        cost=best[0],
        status=best[2],
        success=best[3],
        evaluations=evaluations,
        wall_time_s=time.perf_counter() - start,
        history=history,
        per_start=per_start,
    )


def gauss_newton_search(
    objective: CasadiObjective, starts: Sequence[np.ndarray], *, progress: Progress | None = None
) -> LocalOutcome:
    """``scipy.optimize.least_squares`` (trust region within the bounds)
    from each start, with CasADi's exact residual Jacobian.

    For least-squares objectives ``f = ||r(u)||^2`` (misfit and prior
    residuals): the Gauss-Newton model ``J^T J`` needs first derivatives only.

    Parameters
    ----------
    objective : CasadiObjective
        The problem's CasADi objective (its stacked residuals and Jacobian are used).
    starts : sequence of numpy.ndarray
        Start points in the search coordinates u (moved just inside the box bounds), at least one.
    progress : callable, optional
        Called with 1 after every start.

    Returns
    -------
    LocalOutcome
        The best optimum, its cost ``||r||^2`` [mm^2] and status, the evaluations, time and per-start figures.
    """
    from scipy.optimize import least_squares

    problem = objective.problem
    start = time.perf_counter()
    function = objective.stacked_residual_and_jacobian
    lower, upper = problem.vector_bounds()
    margin = 1e-9 * (upper - lower)
    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def evaluate(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = np.asarray(u, dtype=float).tobytes()
        if key not in cache:
            r, jacobian = function(u)
            cache.clear()
            cache[key] = (np.asarray(r, dtype=float).ravel(), np.asarray(jacobian, dtype=float))
        return cache[key]

    best: tuple[float, np.ndarray, str, bool] | None = None
    evaluations, history, per_start = 0, [], []
    for u0 in starts:
        tic = time.perf_counter()
        fit = least_squares(
            lambda u: evaluate(u)[0],
            np.clip(u0, lower + margin, upper - margin),
            jac=lambda u: evaluate(u)[1],
            bounds=(lower, upper),
            method="trf",
            x_scale="jac",
            ftol=1e-10,
            xtol=1e-10,
            gtol=1e-10,
            max_nfev=200,
        )
        cost = float(2.0 * fit.cost)
        evaluations += int(fit.nfev + (fit.njev or 0))
        history.append(cost)
        status = f"least_squares: {fit.message}"
        per_start.append(
            {
                "cost": cost,
                "iterations": int(fit.nfev),
                "status": status,
                "evaluations": int(fit.nfev),
                "wall_time_s": time.perf_counter() - tic,
            }
        )
        if best is None or cost < best[0]:
            best = (cost, np.asarray(fit.x, dtype=float), status, bool(fit.success))
        if progress is not None:
            progress(1)
    assert best is not None
    return LocalOutcome(
        u=best[1],
        cost=best[0],
        status=best[2],
        success=best[3],
        evaluations=evaluations,
        wall_time_s=time.perf_counter() - start,
        history=history,
        per_start=per_start,
    )


# ---------------------------------------------------------------- helpers
def _rail_result(problem, objective, u, cost, method, seed, evaluations, wall, history, status, stages) -> RailResult:
    u = np.asarray(u, dtype=float)
    f, gradient = objective.cost_and_gradient(u)
    values = {name: float(v) for name, v in problem.decode(u).items()}
    return RailResult(
        rail=problem.rail,
        variant=problem.variant.name,
        values=values,
        free=problem.free,
        cost=float(f),
        misfit_rms_mm=objective.measure.misfit_rms_mm(u),
        gradient_norm=projected_gradient_norm(problem, np.asarray(gradient, dtype=float).ravel(), u),
        evaluations=int(evaluations),
        wall_time_s=wall,
        history=np.array(history, dtype=float).reshape(-1, 2),
        method=method,
        seed=seed,
        vehicle=problem.vehicle.replace(k1_N_per_m=values["k1_N_per_m"], c2_N_s_per_m=values["c2_N_s_per_m"]),
        smoothing_width_rad_per_m=problem.smoothing_width_rad_per_m,
        u=u,
        status=status,
        stages=stages,
    )


def _distinct_starts(
    problem: CalibrationProblem, ranked_values: list[dict[str, float]], count: int
) -> list[np.ndarray]:
    p = problem.parameterisation
    chosen: list[np.ndarray] = []
    chosen_unit: list[np.ndarray] = []
    for values in ranked_values:
        if len(chosen) >= count:
            break
        unit = np.array([p.values_to_unit(values)[name] for name in p.free])
        if all(np.max(np.abs(unit - other)) > DISTINCT_START_DISTANCE for other in chosen_unit):
            chosen.append(problem.encode(values))
            chosen_unit.append(unit)
    return chosen


def _trial_params(p, values: Mapping[str, float]) -> dict[str, float]:
    unit = p.values_to_unit(values)
    ordered = set(p.constrained_names())
    params = {}
    for name in p.free:
        if name in ordered:
            params[f"{name}:fraction"] = float(unit[name])
        else:
            spec = p.specs[name]
            params[name] = float(min(max(values[name], spec.lower), spec.upper))
    return params


def _suggest_values(trial: Any, p: Any) -> dict[str, float]:
    """A trial's physical values: non-ordered parameters suggested physically, breakpoints as ``<name>:fraction``."""
    ordered = set(p.constrained_names())
    unit = {}
    for name in p.free:
        spec = p.specs[name]
        if name in ordered:
            unit[name] = trial.suggest_float(f"{name}:fraction", 0.0, 1.0)
        else:
            value = trial.suggest_float(name, spec.lower, spec.upper, log=spec.transform == "log")
            unit[name] = p.values_to_unit({name: value})[name]
    return p.unit_to_values(unit)


def _values_from_trial(p, params: Mapping[str, float]) -> dict[str, float]:
    unit = {}
    for name in p.free:
        if f"{name}:fraction" in params:
            unit[name] = params[f"{name}:fraction"]
        else:
            unit[name] = p.values_to_unit({name: params[name]})[name]
    return p.unit_to_values(unit)


def _chunked_cost(measure: ErrorMeasure, u, bin_chunks, trial, prune_exception) -> float:
    """Parseval cost bin chunk by bin chunk, reported cumulatively (numpy): each chunk's
    forward model is evaluated only when the previous partial sum did not prune."""
    scale = measure.parseval_scale()
    priors = np.array([float(t) for t in measure.prior_residuals(u)])
    total = float(priors @ priors)
    for step, chunk in enumerate(bin_chunks):
        e_re, e_im = measure.spectrum_error_parts(u, bins=chunk)
        total += float(np.sum((scale[chunk] * e_re) ** 2 + (scale[chunk] * e_im) ** 2))
        trial.report(total, step)
        if step + 1 < len(bin_chunks) and trial.should_prune():
            raise prune_exception()
    return total


@contextlib.contextmanager
def _quiet_optuna() -> Iterator[None]:
    import optuna

    level = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        yield
    finally:
        optuna.logging.set_verbosity(level)
