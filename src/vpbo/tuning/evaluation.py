"""One evaluation: θ raced on the simulator and scored, in a worker.

One *evaluation* of a parameter vector θ builds the planner for θ (the
compiled stage functions come from the on-disk cache, see
:func:`vpbo.planner.load_stage_functions`), races it on a fresh simulator for
``laps.warmup`` warm-up laps followed by ``laps.timed`` timed laps, and scores
every lap with the objective (:func:`vpbo.tuning.scoring.score_race`). With
further plants (:attr:`~vpbo.tuning.settings.TuningSettings.plants`) θ races
each of them too; ``J`` is the worst over all plants.
"""

from __future__ import annotations

import os
import socket
import sys
import threading
import time
from dataclasses import dataclass, field
from importlib import metadata
from typing import Protocol

from vpbo.planner import load_stage_functions
from vpbo.race import make_controller, run_race
from vpbo.tuning.problem import TuningProblem
from vpbo.tuning.scoring import LapScore, score_race

__all__ = ["ClosedLoopEvaluator", "EvaluationOutcome", "Evaluator", "package_versions", "worker_id"]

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
    """Versions of Python and of vpbo's numerical dependencies."""
    out = {"python": sys.version.split()[0]}
    for name in _VERSION_PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "unknown"
    return out


def worker_id() -> str:
    """``host:pid``, with the thread name appended off the main thread."""
    ident = f"{socket.gethostname()}:{os.getpid()}"
    thread = threading.current_thread()
    if thread is not threading.main_thread():
        ident += f":{thread.name}"
    return ident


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
    """

    problem: TuningProblem

    def __call__(self, x: tuple[float, ...]) -> EvaluationOutcome:
        """Race θ(x) and score it; exceptions of the closed loop become ``status="error"``."""
        t0 = time.perf_counter()
        prob = self.problem
        setup = prob.setup
        theta = prob.theta(x)
        t_load = time.perf_counter()
        funcs = load_stage_functions(setup.spec.formulation, setup.spec.friction_aware, compile=prob.compile,
                                     model=setup.spec.model, regularization=setup.spec.regularization)
        t_build = time.perf_counter()
        planner = make_controller(setup, theta, funcs=funcs)
        t_race = time.perf_counter()
        try:
            log = run_race(planner, setup.make_simulator(prob.simulator), setup.track, setup.reference, prob.race)
        except Exception as exc:  # a numerical failure of one θ must not end a 200-evaluation run
            t_end = time.perf_counter()
            return EvaluationOutcome(
                J=float(prob.objective.J_fail), failed=True, status="error",
                reason=f"error: {type(exc).__name__}: {exc}"[:500],
                wall_time=t_end - t0, compile_time=funcs.compile_time, load_time=t_build - t_load,
                build_time=t_race - t_build, race_time=t_end - t_race, worker=worker_id(),
                versions=package_versions(),
            )
        t_score = time.perf_counter()
        main = score_race(log, prob.objective, prob.laps)
        J, failed, reason, failed_lap, terms = main.J, main.failed, main.reason, main.failed_lap, main.terms
        status = "failed" if failed else "ok"
        runs = [(setup, prob.objective, prob.race, 1.0, plant, f"plant {k}") for k, plant in enumerate(prob.plants, 1)]
        for case in prob.tracks:
            name = case.setup.track.name
            runs += [(case.setup, case.objective, case.race, case.scale, plant, f"{name}, plant {k}" if k else name)
                     for k, plant in enumerate((prob.simulator, *prob.plants))]
        for run_setup, objective, race, scale, plant, label in runs:
            if failed:
                break
            try:
                other = run_race(make_controller(run_setup, theta, funcs=funcs), run_setup.make_simulator(plant),
                                 run_setup.track, run_setup.reference, race)
            except Exception as exc:  # as on the main plant: recorded, never raised
                J, failed, status = float(prob.objective.J_fail), True, "error"
                reason = f"error ({label}): {type(exc).__name__}: {exc}"[:500]
                break
            score_k = score_race(other, objective, prob.laps)
            if score_k.failed:
                J, failed, reason = score_k.J * scale, True, f"{score_k.reason} ({label})"
                failed_lap, terms = score_k.failed_lap, score_k.terms
                status = "failed"
            elif score_k.J * scale > J:
                J, terms = score_k.J * scale, score_k.terms
        t_end = time.perf_counter()
        return EvaluationOutcome(
            J=J, failed=failed, status=status, reason=reason, failed_lap=failed_lap,
            terms=terms, laps=main.laps, wall_time=t_end - t0, compile_time=funcs.compile_time,
            load_time=t_build - t_load, build_time=t_race - t_build, race_time=t_score - t_race,
            worker=worker_id(), versions=package_versions(),
        )
