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
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from vpbo._config import atomic_write_text, to_jsonable
from vpbo.planner import Theta
from vpbo.race import RaceSetup
from vpbo.sim import SimConfig
from vpbo.tuning.log import EvaluationRecord
from vpbo.tuning.result import BEST_NAME, TuningResult, params_file

VALIDATION_NAME = "validation.json"
"""File of :func:`write_validation` in a tuning directory."""


@dataclass(frozen=True)
class Candidate:
    """One evaluation raced by the validation.

    Attributes
    ----------
    iteration
        The evaluation's iteration in the tuning log [-].
    J
        Its objective value [s].
    laps_completed
        Consecutive laps it completed [-].
    failure
        Why the race stopped early, or ``None``.
    mean_lap_time
        Mean lap time of the completed laps [s] (``nan`` if none).
    """

    iteration: int
    J: float
    laps_completed: int
    failure: str | None
    mean_lap_time: float


@dataclass(frozen=True)
class Validation:
    """Outcome of :func:`validate_candidates`.

    Attributes
    ----------
    record
        The chosen evaluation: the first candidate that completed every lap,
        else the lowest-``J`` evaluation.
    laps
        Laps each candidate raced [-].
    candidates
        Every candidate raced, lowest ``J`` first.
    validated
        Whether ``record`` completed all ``laps``.
    """

    record: EvaluationRecord
    laps: int
    candidates: tuple[Candidate, ...]
    validated: bool

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready mapping (the content of ``validation.json``)."""
        return to_jsonable({
            "chosen_iteration": self.record.iteration,
            "chosen_J": self.record.J,
            "theta": dict(self.record.theta),
            "validated": self.validated,
            "laps": self.laps,
            "candidates": [c.__dict__ for c in self.candidates],
        })


def theta_of(record: EvaluationRecord) -> Theta:
    """The planner's θ of a tuning-log record."""
    return Theta.from_dict(dict(record.theta), f"iteration {record.iteration}")


def validate_candidates(
    result: TuningResult, setup: RaceSetup, top: int, laps: int, sim: SimConfig = SimConfig(),
    plants: tuple[SimConfig, ...] = (),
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
            s_plant = setup.race(theta_of(r), laps, plant).summary()
            s = s or s_plant
            if s_plant["laps_completed"] < laps:
                s = s_plant
                break
        checked.append(Candidate(r.iteration, r.J, s["laps_completed"], s["failure"], s["mean_lap_time"]))
        if s["laps_completed"] == laps:
            return Validation(r, laps, tuple(checked), True)
    return Validation(ok[0], laps, tuple(checked), False)


def write_validation(directory: str | Path, result: TuningResult, validation: Validation) -> Path:
    """Write ``validation.json`` and replace ``best.json`` by the validated choice.

    ``best.json`` is replaced only when a candidate completed every lap, so
    an unvalidated run keeps its lowest-``J`` θ there.

    Returns
    -------
    Path
        The ``validation.json`` written.
    """
    d = Path(directory)
    path = d / VALIDATION_NAME
    atomic_write_text(path, json.dumps(validation.to_dict(), indent=2) + "\n")
    if validation.validated:
        pf = params_file(validation.record, result.planner, result.track, result.objective)
        info = dict(pf.info or {})
        info["validated_laps"] = validation.laps
        replace(pf, info=info).save(d / BEST_NAME)
    return path
