"""Choosing a tuning run's optimum that survives a long race.

A tuning evaluation drives a few laps (a warm-up and two timed laps by
default). The best θ of a run sit at the edge of what the plant allows, and
some of them fail only after more laps. :func:`validate_candidates` races
the best evaluations of a run, lowest ``J`` first, for a long race each and
returns the first that completes every lap; :func:`~vpbo.tuning.run.run_tuning`
(``validate_laps``, ``validate_top``; ``vpbo tune --validate-laps``,
``--validate-top``) writes that one as ``best.json`` and records every
candidate raced in ``validation.json``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from vpbo._config import atomic_write_text
from vpbo.planner import Theta
from vpbo.race import LapResult, RaceSetup, make_controller, run_race
from vpbo.sim import SimConfig
from vpbo.tuning.log import EvaluationRecord
from vpbo.tuning.result import BEST_NAME, VALIDATION_NAME, Candidate, TuningResult, Validation, params_file

__all__ = [
    "VALIDATION_NAME", "Candidate", "Validation", "keep_validated", "theta_of", "validate_candidates",
    "write_validation",
]


def theta_of(record: EvaluationRecord) -> Theta:
    """The planner's θ of a tuning-log record."""
    return Theta.from_dict(dict(record.theta), f"iteration {record.iteration}")


def validate_candidates(
    result: TuningResult, setup: RaceSetup, top: int, laps: int, sim: SimConfig = SimConfig(),
    plants: tuple[SimConfig, ...] = (), on_lap: Callable[[EvaluationRecord, LapResult], None] | None = None,
) -> Validation:
    """The lowest-``J`` evaluation among the ``top`` best that completes ``laps`` consecutive laps.

    Parameters
    ----------
    result
        A tuning run with at least one successful evaluation.
    setup
        The set-up the run tuned (track, planner, reference line).
    top
        Largest number of candidates raced (0: none; the lowest-``J``
        evaluation is returned unvalidated).
    laps
        Laps of each validation race, from a standing start [-].
    sim
        Plant settings of the races.
    plants
        Further plants a candidate must also complete ``laps`` laps on (the
        tuning run's :attr:`~vpbo.tuning.TuningSettings.plants`); the
        recorded laps, failure and lap time are those of ``sim``, or of the
        first further plant that failed.
    on_lap
        Called after every lap raced, with the candidate and the lap
        (progress bars).

    Raises
    ------
    ValueError
        If the run has no successful evaluation.
    """
    ok = sorted((r for r in result.history if r.ok), key=lambda r: (r.J, r.iteration))
    if not ok:
        raise ValueError(f"{result.track}/{result.planner}: the tuning run has no successful evaluation")
    checked: list[Candidate] = []
    for r in ok[:top]:
        s: dict[str, Any] = {}
        for plant in (sim, *plants):
            lap_done = None if on_lap is None else (lambda lap, r=r: on_lap(r, lap))
            log = run_race(make_controller(setup, theta_of(r)), setup.make_simulator(plant), setup.track,
                           setup.reference, setup.race_config(laps), on_lap=lap_done)
            s_plant: dict[str, Any] = log.summary()
            s = s or s_plant
            if s_plant["laps_completed"] < laps:
                s = s_plant
                break
        checked.append(Candidate(r.iteration, r.J, s["laps_completed"], s["failure"], s["mean_lap_time"]))
        if s["laps_completed"] == laps:
            return Validation(r, laps, tuple(checked), True)
    return Validation(ok[0], laps, tuple(checked), False)


def keep_validated(validation: Validation, held: tuple[EvaluationRecord, int] | None) -> Validation:
    """``validation``, or the earlier validated choice ``held`` when this validation found none.

    Parameters
    ----------
    validation
        The outcome of :func:`validate_candidates` in this session of a run.
    held
        The validated ``best.json`` of an earlier session of the same run,
        as ``(record, laps)`` (:attr:`vpbo.tuning.TuningStudy.validated_best`), or ``None``.

    Returns
    -------
    Validation
        ``validation`` when it validated a candidate or nothing is held;
        else the held record, validated over its laps, with ``kept`` set and
        this session's candidates: a validated choice is never replaced by
        an unvalidated one.
    """
    if validation.validated or held is None:
        return validation
    record, laps = held
    return Validation(record, laps, validation.candidates, True, kept=True)


def write_validation(directory: str | Path, result: TuningResult, validation: Validation) -> Path:
    """Write ``best.json`` as the validation's choice, then ``validation.json``.

    ``best.json`` holds ``validation.record`` in both cases: the validated
    candidate (``info.validated`` true, ``info.validated_laps``), or, when no
    candidate completed every lap, the lowest-``J`` evaluation
    (``info.validated`` false), so that the two files always name the same
    iteration.

    Returns
    -------
    Path
        The ``validation.json`` written.
    """
    d = Path(directory)
    laps = validation.laps if validation.validated else None
    params_file(validation.record, result.planner, result.track, result.objective, laps).save(d / BEST_NAME)
    path = d / VALIDATION_NAME
    atomic_write_text(path, json.dumps(validation.to_dict(), indent=2) + "\n")
    return path
