"""One evaluation: θ raced on the simulator and scored, in a worker.

One *evaluation* of a parameter vector θ builds the planner for θ (the
compiled stage functions come from the on-disk cache, see
:func:`vpbo.planner.load_stage_functions`), races it on a fresh simulator for
``laps.warmup`` warm-up laps followed by ``laps.timed`` timed laps, and scores
every lap with the objective (:func:`vpbo.tuning.scoring.score_race`). With
further plants (:attr:`~vpbo.tuning.settings.TuningSettings.plants`) θ races
each of them too; ``J`` is the worst over all plants. With opponent scenarios
(:attr:`~vpbo.tuning.settings.TuningSettings.opponents`) θ then races each
(track, plant, scenario) condition head to head
(:mod:`vpbo.tuning.headtohead`), after every time trial.

Set-up kept between evaluations
-------------------------------
What an evaluation builds that does not depend on θ (the loaded stage
functions, the dynamic model's pose prediction, the package versions) is the
same for every evaluation of a run, and loading it took 12-14 % of a
``four_corners`` evaluation (75 ms of 0.63 s on a quiet machine,
``benchmarks/bench_tune.py --setup-ab``). A :class:`SetupCache` handed to the evaluator
keeps it: the stage functions by the value of everything that selects them
(formulation, friction limit, model, regularisation, compiling or not, and
the cache directory), at most :data:`SetupCache.MAX_STAGE_FUNCTIONS` of them.
The cache travels to a worker process by its token and resolves there to
that process's own cache of the same token (:func:`worker_cache`, at most
:data:`MAX_WORKER_CACHES` tokens per process), so each worker loads the set-up
once per run, whatever the executor. An evaluator without a cache loads
everything itself, as every evaluation once did; both give the same ``J``
to the last bit (``tests/test_tuning_fastpath.py``). The first evaluation in
a worker records the compile and load time; later ones record 0.

An evaluator with a cache also pauses Python's cyclic garbage collector while
it races (:class:`CollectorPause`): a race allocates its log rows, plans and
arrays by the thousand and frees them by reference counting, so the
collector's passes over them found almost nothing to collect (about a
hundred objects a race) and cost about 8 % of a ``four_corners`` evaluation
(0.54 s against 0.50 s, measured alternately in one process).
"""

from __future__ import annotations

import gc
import hashlib
import os
import secrets
import socket
import sys
import threading
import time
from collections import OrderedDict
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from importlib import metadata
from typing import TYPE_CHECKING, Any, Protocol

from vpbo.control import Controller
from vpbo.errors import ConfigError
from vpbo.objective import ObjectiveConfig
from vpbo.planner import StageFunctions, cache_dir, load_stage_functions
from vpbo.planner import dynamics as _dynamics
from vpbo.planner.codegen import hpipm_paths
from vpbo.race import RaceConfig, RaceLog, RaceSetup, make_controller, run_race
from vpbo.sim import SimConfig, Simulator
from vpbo.track import Track
from vpbo.tuning.headtohead import race_scenario, score_head_to_head
from vpbo.tuning.problem import Rival, TuningProblem
from vpbo.tuning.scoring import LapScore, score_race

if TYPE_CHECKING:
    import casadi as ca

__all__ = [
    "ClosedLoopEvaluator", "EvaluationOutcome", "Evaluator", "SetupCache", "package_versions", "worker_cache",
    "worker_id",
]

_VERSION_PACKAGES = ("vpbo", "numpy", "scipy", "scikit-learn", "casadi")


@dataclass(frozen=True)
class EvaluationOutcome:
    """What one evaluation returns from its worker.

    Attributes
    ----------
    J
        Objective value [s] (``J_fail`` when failed).
    failed
        Whether the evaluation failed.
    status
        ``"ok"``, ``"failed"`` (a lap failed) or ``"error"`` (the closed loop
        raised; ``reason`` holds the exception).
    reason
        Failure reason, or ``None``.
    failed_lap
        Index of the lap that failed, or ``None``.
    terms
        Objective terms of the lap that set ``J``.
    laps
        Score of every lap driven.
    wall_time
        Wall time of the whole evaluation in the worker [s].
    compile_time
        Of which compiling the stage functions [s] (0 on a cache hit).
    load_time
        Of which loading the stage functions (compile included) [s].
    build_time
        Of which building the planner (QP structure) [s].
    race_time
        Of which the closed-loop race [s].
    worker
        ``host:pid`` (and thread, off the main thread) of the worker.
    versions
        Versions of Python and the numerical packages in the worker.
    """

    J: float
    failed: bool
    status: str
    reason: str | None
    failed_lap: int | None = None
    terms: dict[str, float] = field(default_factory=dict)
    laps: tuple[LapScore, ...] = ()
    wall_time: float = 0.0
    compile_time: float = 0.0
    load_time: float = 0.0
    build_time: float = 0.0
    race_time: float = 0.0
    worker: str = ""
    versions: dict[str, str] = field(default_factory=dict)


def package_versions() -> dict[str, str]:
    """Versions of Python and of vpbo's numerical dependencies, and the HPIPM the planner links.

    ``hpipm`` is ``"casadi (GENERIC)"`` for CasADi's own, else the directory
    ``$VPBO_HPIPM_DIR`` names, or the one ``vpbo hpipm install`` filled, and its BLASFEO target
    (:func:`vpbo.planner.codegen.hpipm_paths`).
    """
    out = {"python": sys.version.split()[0]}
    for name in _VERSION_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "unknown"
    try:
        install = hpipm_paths()
        out["hpipm"] = "none" if install is None else f"{install.origin} ({install.target})"
    except ConfigError as exc:
        out["hpipm"] = f"unusable: {exc}"[:200]
    return out


def worker_id() -> str:
    """``host:pid``, with the thread name appended off the main thread."""
    ident = f"{socket.gethostname()}:{os.getpid()}"
    thread = threading.current_thread()
    if thread is not threading.main_thread():
        ident += f":{thread.name}"
    return ident


MAX_WORKER_CACHES = 4
"""Set-up caches (runs) a process keeps at once [-]; the oldest is dropped beyond."""

_WORKER_CACHES: OrderedDict[str, SetupCache] = OrderedDict()
"""This process's set-up caches by token (see :func:`worker_cache`); bounded by :data:`MAX_WORKER_CACHES`."""
_WORKER_LOCK = threading.Lock()


def worker_cache(token: str) -> SetupCache:
    """This process's :class:`SetupCache` of ``token``, made empty on first use.

    Parameters
    ----------
    token
        The cache's identity, :attr:`SetupCache.token`.
    """
    with _WORKER_LOCK:
        cache = _WORKER_CACHES.get(token)
        if cache is None:
            cache = SetupCache(token=token)
            _register(cache)
        else:
            _WORKER_CACHES.move_to_end(token)
        return cache


def _register(cache: SetupCache) -> None:
    """Keep ``cache`` under its token, dropping the oldest beyond :data:`MAX_WORKER_CACHES` (hold the lock)."""
    _WORKER_CACHES[cache.token] = cache
    while len(_WORKER_CACHES) > MAX_WORKER_CACHES:
        _WORKER_CACHES.popitem(last=False)


class SetupCache:
    """The θ-independent set-up of evaluations, loaded once per process and reused.

    Pickled, it is its token alone; unpickled, it is the receiving process's cache of that token
    (:func:`worker_cache`), so that it lives as long as the worker process, not one task.

    Parameters
    ----------
    token
        Its identity; by default a fresh random one (a new, empty cache). The cache made in this
        process is registered under it, so that an evaluation run inline shares it.
    """

    MAX_STAGE_FUNCTIONS = 8
    """Sets of stage functions kept [-]; the least recently used is dropped beyond."""

    MAX_SIMULATORS = 32
    """Plants (track, vehicle, simulator settings) whose idle simulators are kept [-]; the least
    recently used is dropped beyond."""

    def __init__(self, *, token: str | None = None) -> None:
        self.token = token if token is not None else secrets.token_hex(8)
        """The cache's identity across processes."""
        self._lock = threading.Lock()
        self._funcs: OrderedDict[tuple[object, ...], StageFunctions] = OrderedDict()
        self._predictor: ca.Function | None = None
        self._versions: dict[str, str] | None = None
        self._simulators: OrderedDict[tuple[object, ...], list[Simulator]] = OrderedDict()
        if token is None:
            with _WORKER_LOCK:
                _register(self)

    def __reduce__(self) -> tuple[Any, tuple[str]]:
        return worker_cache, (self.token,)

    def stage_functions(self, setup: RaceSetup, compile: bool) -> tuple[StageFunctions, bool]:
        """The stage functions of ``setup``'s spec, and whether they were loaded before (then their
        compile time was spent by an earlier evaluation)."""
        spec = setup.spec
        key = (spec.formulation, spec.friction_aware, spec.model, spec.regularization, bool(compile),
               str(cache_dir()))
        with self._lock:
            funcs = self._funcs.get(key)
            if funcs is not None:
                self._funcs.move_to_end(key)
                return funcs, True
            funcs = load_stage_functions(spec.formulation, spec.friction_aware, compile=compile,
                                         model=spec.model, regularization=spec.regularization)
            self._funcs[key] = funcs
            while len(self._funcs) > self.MAX_STAGE_FUNCTIONS:
                self._funcs.popitem(last=False)
            return funcs, False

    def predictor(self) -> ca.Function:
        """The dynamic model's pose prediction (:func:`vpbo.planner.dynamics.predictor`)."""
        with self._lock:
            if self._predictor is None:
                self._predictor = _dynamics.predictor()
            return self._predictor

    @contextmanager
    def simulator(self, setup: RaceSetup, config: SimConfig) -> Iterator[Simulator]:
        """A simulator of ``setup``'s vehicle on its track with ``config``, lent for one race.

        An idle one of the same plant is reused (a race resets its simulator to the start pose,
        and :meth:`vpbo.sim.Simulator.reset` clears everything a race leaves behind); otherwise
        one is made (:meth:`~vpbo.race.setup.RaceSetup.make_simulator`, which builds the track's
        fast index and the stable sub-step). The plant is known by its value: the track's
        content, the vehicle and ``config``, so that it is found again in the next evaluation,
        whose set-up arrives in a worker as a new copy. It is handed back when the block ends,
        whatever the race did; concurrent races (threads) each get their own.
        """
        key = (_track_key(setup.track), setup.vehicle, config)
        with self._lock:
            idle = self._simulators.get(key)
            sim = idle.pop() if idle else None
        if sim is None:
            sim = setup.make_simulator(config)
        try:
            yield sim
        finally:
            with self._lock:
                self._simulators.setdefault(key, []).append(sim)
                self._simulators.move_to_end(key)
                while len(self._simulators) > self.MAX_SIMULATORS:
                    self._simulators.popitem(last=False)

    def versions(self) -> dict[str, str]:
        """:func:`package_versions` (a copy)."""
        with self._lock:
            if self._versions is None:
                self._versions = package_versions()
            return dict(self._versions)


def _track_key(track: Track) -> tuple[str, str]:
    """A track by its name and content (the centerline's nodes and the widths)."""
    digest = hashlib.blake2b(digest_size=16)
    curve = track.centerline
    for part in (curve.s, curve.xy, track.w_left, track.w_right):
        digest.update(memoryview(part.astype(float, copy=False).tobytes()))
    digest.update(repr(curve.length).encode())
    return track.name, digest.hexdigest()


class CollectorPause:
    """A context in which Python's cyclic garbage collector does not run, for evaluations.

    Nested and concurrent uses (evaluations on threads of one process) count in and out: the
    collector is paused when the first begins and enabled again when the last ends, if it was
    enabled when the first began. Memory held by reference cycles made meanwhile is freed at
    the collector's next pass after that.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._depth = 0
        self._was_enabled = False

    def __enter__(self) -> CollectorPause:
        with self._lock:
            if self._depth == 0:
                self._was_enabled = gc.isenabled()
                gc.disable()
            self._depth += 1
        return self

    def __exit__(self, *exc: object) -> None:
        with self._lock:
            self._depth -= 1
            if self._depth == 0 and self._was_enabled:
                gc.enable()


_COLLECTOR_PAUSE = CollectorPause()
"""The one pause of this process's collector that every evaluator with a cache enters."""


class Evaluator(Protocol):
    """Anything that evaluates a point of the space (picklable for process pools)."""

    def __call__(self, x: tuple[float, ...]) -> EvaluationOutcome: ...


@dataclass(frozen=True)
class ClosedLoopEvaluator:
    """Evaluate a point by racing the planner on the simulator.

    Parameters
    ----------
    problem
        The resolved problem; pickled to the workers with every task.
    cache
        The set-up kept between evaluations (see the module's notes); ``None`` loads everything
        in every evaluation.
    """

    problem: TuningProblem
    cache: SetupCache | None = None

    def __call__(self, x: tuple[float, ...]) -> EvaluationOutcome:
        """Race θ(x) and score it; exceptions of the closed loop become ``status="error"``."""
        if self.cache is None:
            return self._evaluate(x)
        with _COLLECTOR_PAUSE:
            return self._evaluate(x)

    def _race(self, planner: Controller, setup: RaceSetup, plant: SimConfig, race: RaceConfig) -> RaceLog:
        """``planner`` raced on ``setup``'s track with ``plant``: on the cache's simulator, or a new one."""
        if self.cache is None:
            return run_race(planner, setup.make_simulator(plant), setup.track, setup.reference, race)
        with self.cache.simulator(setup, plant) as simulator:
            return run_race(planner, simulator, setup.track, setup.reference, race)

    def _evaluate(self, x: tuple[float, ...]) -> EvaluationOutcome:
        t0 = time.perf_counter()
        prob = self.problem
        setup = prob.setup
        theta = prob.theta(x)
        cache = self.cache
        t_load = time.perf_counter()
        predictor = None
        if cache is None:
            funcs = load_stage_functions(setup.spec.formulation, setup.spec.friction_aware, compile=prob.compile,
                                         model=setup.spec.model, regularization=setup.spec.regularization)
            compile_time = funcs.compile_time
        else:
            funcs, reused = cache.stage_functions(setup, prob.compile)
            compile_time = 0.0 if reused else funcs.compile_time
            if funcs.layout.dynamic:
                predictor = cache.predictor()
        versions = package_versions if cache is None else cache.versions
        t_build = time.perf_counter()
        planner = make_controller(setup, theta, funcs=funcs, predictor=predictor)
        t_race = time.perf_counter()
        try:
            log = self._race(planner, setup, prob.simulator, prob.race)
        except Exception as exc:  # a numerical failure of one θ must not end a 200-evaluation run
            t_end = time.perf_counter()
            return EvaluationOutcome(
                J=float(prob.objective.J_fail), failed=True, status="error",
                reason=f"error: {type(exc).__name__}: {exc}"[:500],
                wall_time=t_end - t0, compile_time=compile_time, load_time=t_build - t_load,
                build_time=t_race - t_build, race_time=t_end - t_race, worker=worker_id(),
                versions=versions(),
            )
        t_score = time.perf_counter()
        main = score_race(log, prob.objective, prob.laps)
        J, failed, reason, failed_lap, terms = main.J, main.failed, main.reason, main.failed_lap, main.terms
        status = "failed" if failed else "ok"
        runs: list[tuple[RaceSetup, ObjectiveConfig, RaceConfig, float, SimConfig, str, tuple[int, Rival] | None]]
        runs = [(setup, prob.objective, prob.race, 1.0, plant, f"plant {k}", None)
                for k, plant in enumerate(prob.plants, 1)]
        for case in prob.tracks:
            name = case.setup.track.name
            runs += [(case.setup, case.objective, case.race, case.scale, plant, f"{name}, plant {k}" if k else name,
                      None) for k, plant in enumerate((prob.simulator, *prob.plants))]
        conditions = [(setup, prob.objective, prob.race, 1.0, ""), *((c.setup, c.objective, c.race, c.scale,
                                                                     c.setup.track.name) for c in prob.tracks)]
        for (case_setup, objective, race, scale, name), rival in zip(conditions, prob.rivals, strict=False):
            for k, plant in enumerate((prob.simulator, *prob.plants)):
                where = ", ".join(w for w in (name, f"plant {k}" if k else "") if w)
                runs += [(case_setup, objective, race, scale, plant,
                          f"{where}, {o.condition}" if where else o.condition, (i, rival))
                         for i, o in enumerate(prob.opponents)]
        for run_setup, objective, race, scale, plant, label, opponent in runs:
            if failed:
                break
            try:
                if opponent is None:
                    other = self._race(make_controller(run_setup, theta, funcs=funcs, predictor=predictor),
                                       run_setup, plant, race)
                    score_k = score_race(other, objective, prob.laps)
                else:
                    scenario = prob.scenario(opponent[0], x)
                    h2h = race_scenario(scenario, run_setup, theta, race, plant, opponent_setup=opponent[1].setup,
                                        opponent_theta=opponent[1].theta, funcs=funcs, predictor=predictor,
                                        compile=prob.compile)
                    score_k = score_head_to_head(h2h, run_setup.reference, objective, prob.laps, scenario)
            except Exception as exc:  # as on the main plant: recorded, never raised
                J, failed, status = float(prob.objective.J_fail), True, "error"
                reason = f"error ({label}): {type(exc).__name__}: {exc}"[:500]
                break
            if score_k.failed:
                J, failed, reason = score_k.J * scale, True, f"{score_k.reason} ({label})"
                failed_lap, terms = score_k.failed_lap, score_k.terms
                status = "failed"
            elif score_k.J * scale > J:
                J, terms = score_k.J * scale, score_k.terms
        t_end = time.perf_counter()
        return EvaluationOutcome(
            J=J, failed=failed, status=status, reason=reason, failed_lap=failed_lap,
            terms=terms, laps=main.laps, wall_time=t_end - t0, compile_time=compile_time,
            load_time=t_build - t_load, build_time=t_race - t_build, race_time=t_score - t_race,
            worker=worker_id(), versions=versions(),
        )
