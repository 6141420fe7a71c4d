"""A whole tuning run, the library form of ``vpbo tune``: set-up, executor, study, outputs, validation.

:func:`run_tuning` builds the standard set-up of a track (unless given one),
runs a :class:`~vpbo.tuning.study.TuningStudy` on the chosen executor, writes
the outputs (``summary.json``, and ``convergence.png`` drawn by
:mod:`vpbo.viz.tuning`), and optionally races the best evaluations for a long
race (:mod:`vpbo.tuning.robust`), writing ``validation.json`` and the
validated ``best.json``.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import json
import os
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from vpbo._config import atomic_write_text
from vpbo.race import LapResult, RaceSetup, make_setup
from vpbo.track import Track, load_track
from vpbo.tuning.executors import process_pool
from vpbo.tuning.log import EvaluationRecord
from vpbo.tuning.result import FIGURE_NAME, SUMMARY_NAME, TuningResult
from vpbo.tuning.robust import keep_validated, validate_candidates, write_validation
from vpbo.tuning.settings import TuningSettings
from vpbo.tuning.study import TuningStudy

__all__ = ["run_tuning"]


def _write_figure(study: TuningStudy) -> None:
    """Write ``convergence.png`` of a study with an output directory and at least one evaluation."""
    result = study.result()
    if study.out_dir is not None and result.history:
        result.save_figure(study.out_dir / FIGURE_NAME)


def run_tuning(
    setup_or_track: RaceSetup | Track | str | os.PathLike[str],
    settings: TuningSettings = TuningSettings(),
    *,
    planner: str = "vpmpcc",
    iterations: int = 200,
    out_dir: str | os.PathLike[str] | None = None,
    resume: bool = False,
    workers: int = 1,
    executor: cf.Executor | None = None,
    max_in_flight: int | None = None,
    callback: Callable[[EvaluationRecord, TuningStudy], None] | None = None,
    on_start: Callable[[TuningStudy], None] | None = None,
    on_warning: Callable[[str], None] | None = None,
    on_tuned: Callable[[TuningResult], None] | None = None,
    validate_laps: int = 0,
    validate_top: int = 30,
    on_validation_lap: Callable[[EvaluationRecord, LapResult], None] | None = None,
) -> TuningResult:
    """Tune a planner in closed loop (the library form of ``vpbo tune``).

    Parameters
    ----------
    setup_or_track
        A :class:`~vpbo.race.setup.RaceSetup`, a :class:`~vpbo.track.Track`, or a
        track name or file (the standard set-up of ``planner`` is built).
    settings
        The run's settings.
    planner
        ``"vpmpcc"`` or ``"mpcc"`` when a track is given.
    iterations
        Total evaluations.
    out_dir
        Directory for the log and the other files; ``None`` keeps the run in
        memory.
    resume
        Continue the log in ``out_dir``.
    workers
        Size of a process pool started here when no ``executor`` is given
        (1 evaluates in this process).
    executor
        An executor owned by the caller (e.g. ``distributed.Client(...).get_executor()``).
    max_in_flight
        Evaluations running at once (default ``workers``, or the executor's size).
    callback
        Called after every evaluation.
    on_start
        Called with the opened study before the first evaluation (a resumed
        study holds the log's evaluations).
    on_warning
        Receives warnings about the log (see :class:`~vpbo.tuning.study.TuningStudy`).
    on_tuned
        Called with the result of the tuning loop, after its outputs are
        written and before the validation races.
    validate_laps
        Laps of the long-race validation [-]: the ``validate_top`` best
        evaluations are raced this many laps each, lowest ``J`` first, and the
        first that completes them all becomes ``best.json``
        (:func:`~vpbo.tuning.robust.validate_candidates`, ``validation.json``
        in ``out_dir``). 0: no validation.
    validate_top
        Largest number of evaluations the validation races [-].
    on_validation_lap
        Called after every lap of the validation races, with the candidate
        raced and the lap (progress bars).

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
    (:func:`~vpbo.tuning.robust.keep_validated`). Run as a script with
    ``workers > 1``, the call must sit under ``if __name__ == "__main__":``
    (the worker processes import the script).

    Examples
    --------
    >>> result = run_tuning("four_corners", iterations=20, out_dir="tune-out")  # doctest: +SKIP
    >>> result.best_params.save("best.json")  # doctest: +SKIP
    """
    if isinstance(setup_or_track, RaceSetup):
        setup = setup_or_track
    else:
        track = setup_or_track if isinstance(setup_or_track, Track) else load_track(setup_or_track)
        setup = make_setup(track, planner, settings.vehicle, options=settings.setup)
    with TuningStudy(setup, settings, out_dir, resume=resume, on_warning=on_warning) as study:
        held = study.validated_best
        if on_start is not None:
            on_start(study)
        finished = False
        try:
            if executor is not None or workers <= 1:
                result = study.run(iterations, executor, max_in_flight, callback)
            else:
                pool = process_pool(workers)
                try:
                    result = study.run(iterations, pool, max_in_flight or workers, callback)
                finally:
                    pool.shutdown(wait=True, cancel_futures=True)
            finished = True
        finally:
            if finished:
                _write_figure(study)
            else:
                with contextlib.suppress(Exception):
                    _write_figure(study)
    if on_tuned is not None:
        on_tuned(result)
    if validate_laps > 0 and result.best is not None:
        validation = validate_candidates(result, setup, validate_top, validate_laps, settings.simulator,
                                         settings.plants, on_lap=on_validation_lap)
        validation = keep_validated(validation, held)
        result = replace(result, validation=validation)
        if out_dir is not None:
            write_validation(Path(out_dir), result, validation)
            atomic_write_text(Path(out_dir) / SUMMARY_NAME, json.dumps(result.summary(), indent=2) + "\n")
    return result
