"""A whole tuning run, the library form of ``vpbo tune``: set-up, executor, study, outputs, validation.

:func:`run_tuning` builds the standard set-up of a track (unless given one),
runs a :class:`~vpbo.tuning.study.TuningStudy` on the chosen executor, writes
the outputs (``summary.json``, and ``convergence.png`` drawn by
:mod:`vpbo.viz.tuning`), and optionally races the best evaluations for a long
race (:mod:`vpbo.tuning.validation`), writing ``validation.json`` and the
validated ``best.json``.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import json
import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from vpbo._config import atomic_write_text
from vpbo.race import LapResult, RaceSetup, make_setup
from vpbo.track import Track, load_track
from vpbo.tuning.executors import process_pool
from vpbo.tuning.log import EvaluationRecord
from vpbo.tuning.result import FIGURE_NAME, SUMMARY_NAME, TuningResult
from vpbo.tuning.settings import TuningSettings
from vpbo.tuning.study import TuningStudy
from vpbo.tuning.validation import keep_validated, validate_candidates, write_validation

__all__ = ["RunOptions", "TuningHooks", "run_tuning"]


@dataclass(frozen=True, kw_only=True)
class RunOptions:
    """How a tuning run is carried out, apart from its settings (nothing here changes an evaluation).

    Attributes
    ----------
    planner
        ``"vpmpcc"`` or ``"mpcc"``, when :func:`run_tuning` is given a track.
    iterations
        Total evaluations [-] (a resumed log's included).
    out_dir
        Directory for the log and the other files; ``None`` keeps the run in memory.
    resume
        Continue the log in ``out_dir``.
    workers
        Size of a process pool started by :func:`run_tuning` when it is given
        no executor [-] (1 evaluates in this process).
    max_in_flight
        Evaluations running at once [-] (default ``workers``, or the
        executor's ``workers`` attribute, else 1).
    validate_laps
        Laps of the long-race validation [-]: the ``validate_top`` best
        evaluations are raced this many laps each, lowest ``J`` first, and the
        first that completes them all becomes ``best.json``
        (:func:`~vpbo.tuning.validation.validate_candidates`, ``validation.json``
        in ``out_dir``). 0: no validation.
    validate_top
        Largest number of evaluations the validation races [-].
    """

    planner: str = "vpmpcc"
    iterations: int = 200
    out_dir: str | os.PathLike[str] | None = None
    resume: bool = False
    workers: int = 1
    max_in_flight: int | None = None
    validate_laps: int = 0
    validate_top: int = 30


@dataclass(frozen=True, kw_only=True)
class TuningHooks:
    """What a caller of :func:`run_tuning` is told while it runs (progress bars, messages).

    Attributes
    ----------
    on_evaluation
        Called after every evaluation with its record and the study.
    on_start
        Called with the opened study before the first evaluation (a resumed
        study holds the log's evaluations).
    on_warning
        Receives warnings about the log (see :class:`~vpbo.tuning.study.TuningStudy`).
    on_tuned
        Called with the result of the tuning loop, after its outputs are
        written and before the validation races.
    on_validation_lap
        Called after every lap of the validation races, with the candidate
        raced and the lap.
    """

    on_evaluation: Callable[[EvaluationRecord, TuningStudy], None] | None = None
    on_start: Callable[[TuningStudy], None] | None = None
    on_warning: Callable[[str], None] | None = None
    on_tuned: Callable[[TuningResult], None] | None = None
    on_validation_lap: Callable[[EvaluationRecord, LapResult], None] | None = None


def _write_figure(study: TuningStudy) -> None:
    """Write ``convergence.png`` of a study with an output directory and at least one evaluation."""
    result = study.result()
    if study.out_dir is not None and result.history:
        result.save_figure(study.out_dir / FIGURE_NAME)


def run_tuning(
    setup_or_track: RaceSetup | Track | str | os.PathLike[str],
    settings: TuningSettings = TuningSettings(),
    options: RunOptions = RunOptions(),
    *,
    executor: cf.Executor | None = None,
    hooks: TuningHooks = TuningHooks(),
) -> TuningResult:
    """Tune a planner in closed loop (the library form of ``vpbo tune``).

    Parameters
    ----------
    setup_or_track
        A :class:`~vpbo.race.setup.RaceSetup`, a :class:`~vpbo.track.Track`, or a
        track name or file (the standard set-up of ``options.planner`` is built).
    settings
        The run's settings: everything that defines an evaluation.
    options
        How the run is carried out: evaluations, directory, resume, workers,
        validation.
    executor
        An executor owned by the caller (e.g. ``distributed.Client(...).get_executor()``);
        ``None``: a process pool of ``options.workers`` (or this process for 1).
    hooks
        Progress callbacks.

    Returns
    -------
    The history, the best parameters (:attr:`TuningResult.best_params`),
    :meth:`TuningResult.summary` and, when validated,
    :attr:`TuningResult.validation`.

    Notes
    -----
    A resumed run whose ``best.json`` is a validated choice
    (:attr:`TuningStudy.validated_best <vpbo.tuning.study.TuningStudy.validated_best>`)
    keeps it: the loop does not replace it, and when this session's
    validation validates no candidate, that choice is kept
    (:func:`~vpbo.tuning.validation.keep_validated`). Run as a script with
    ``workers > 1``, the call must sit under ``if __name__ == "__main__":``
    (the worker processes import the script).

    Examples
    --------
    >>> result = run_tuning("four_corners", options=RunOptions(iterations=20, out_dir="tune-out"))  # doctest: +SKIP
    >>> result.best_params.save("best.json")  # doctest: +SKIP
    """
    if isinstance(setup_or_track, RaceSetup):
        setup = setup_or_track
    else:
        track = setup_or_track if isinstance(setup_or_track, Track) else load_track(setup_or_track)
        setup = make_setup(track, options.planner, settings.vehicle, options=settings.setup)
    with TuningStudy(setup, settings, options.out_dir, resume=options.resume, on_warning=hooks.on_warning) as study:
        held = study.validated_best
        if hooks.on_start is not None:
            hooks.on_start(study)
        finished = False
        try:
            result = _run_loop(study, options, executor, hooks)
            finished = True
        finally:
            if finished:
                _write_figure(study)
            else:
                with contextlib.suppress(Exception):
                    _write_figure(study)
    if hooks.on_tuned is not None:
        hooks.on_tuned(result)
    if options.validate_laps > 0 and result.best is not None:
        validation = validate_candidates(result, setup, options.validate_top, options.validate_laps,
                                         settings.simulator, settings.plants, on_lap=hooks.on_validation_lap)
        validation = keep_validated(validation, held)
        result = replace(result, validation=validation)
        if options.out_dir is not None:
            write_validation(Path(options.out_dir), result, validation)
            atomic_write_text(Path(options.out_dir) / SUMMARY_NAME, json.dumps(result.summary(), indent=2) + "\n")
    return result


def _run_loop(study: TuningStudy, options: RunOptions, executor: cf.Executor | None,
              hooks: TuningHooks) -> TuningResult:
    """The study's loop on ``executor``, or on a process pool of ``options.workers`` started and shut down here."""
    if executor is not None or options.workers <= 1:
        return study.run(options.iterations, executor, options.max_in_flight, hooks.on_evaluation)
    pool = process_pool(options.workers)
    try:
        return study.run(options.iterations, pool, options.max_in_flight or options.workers, hooks.on_evaluation)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
