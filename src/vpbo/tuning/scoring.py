"""Scoring a race: the objective of every lap and how the laps combine into ``J``.

Combining the laps
------------------
The evaluation fails (``J = J_fail``, with the reason and the lap recorded)
if *any* lap fails, the warm-up lap included: a crash, a spin, a stall, a
timeout, or a drift / short trajectory as the objective defines them.
Otherwise ``J`` is by default the **worst** (largest) ``J`` of the timed laps
(``laps.aggregate = "max"``). Reasons: the simulator is deterministic, so
averaging laps buys no noise reduction, while good θ sit on a knife-edge and
the later laps are where they degrade; the worst lap makes ``J`` an
assessment of every lap, the same as the failure rule already does, and a
fast lap cannot hide a lap that nearly left the track. ``"mean"`` (the mean
of the timed laps' ``J``) is available. The recorded ``lap_time`` of an
evaluation is the mean of its timed laps.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import numpy as np

from vpbo._config import to_jsonable
from vpbo.objective import LapObservation, ObjectiveConfig, ObjectiveResult, evaluate, with_time_lost
from vpbo.race import RaceLog
from vpbo.tuning.settings import LapSettings

__all__ = ["LapScore", "RaceScore", "score_observations", "score_race"]


@dataclass(frozen=True)
class LapScore:
    """The objective of one lap of an evaluation.

    Attributes
    ----------
    index
        Lap number in the race, from 0 (warm-up laps come first).
    timed
        Whether the lap counts towards ``J``.
    lap_time
        Lap time [s]; ``nan`` if the lap was not finished.
    J
        The lap's objective value [s] (``J_fail`` when failed).
    failed
        Whether the lap failed.
    reason
        Failure reason (``off_track``, ``spin``, ``stall``, ``timeout``,
        ``drift``, ``short``, ...) or ``None``.
    terms
        The objective's terms (:attr:`vpbo.objective.ObjectiveResult.terms`).
    """

    index: int
    timed: bool
    lap_time: float
    J: float
    failed: bool
    reason: str | None
    terms: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping (non-finite values become ``None``)."""
        out: dict[str, Any] = to_jsonable(asdict(self))
        return out



class RaceScore(NamedTuple):
    """The score of one race (:func:`score_race`).

    A named tuple, so that code unpacking the former plain 6-tuple
    ``(J, failed, reason, failed_lap, terms, laps)`` keeps working; read it by
    attribute.

    Attributes
    ----------
    J
        The evaluation's value [s] (``J_fail`` when failed).
    failed
        Whether any lap failed, or the race ended early.
    reason
        The first failure's reason, or ``None``.
    failed_lap
        Index of the lap that failed (0 is the first warm-up lap), or ``None``.
    terms
        Objective terms of the lap that set ``J`` (the worst timed lap, or
        the per-term mean of the timed laps for ``aggregate="mean"``).
    laps
        The score of every lap driven, warm-up first.
    """

    J: float
    failed: bool
    reason: str | None
    failed_lap: int | None
    terms: dict[str, float]
    laps: tuple[LapScore, ...]


def score_race(log: RaceLog, objective: ObjectiveConfig, laps: LapSettings) -> RaceScore:
    """Score a race of ``laps.warmup + laps.timed`` laps.

    Parameters
    ----------
    log
        The race; it stops at the first failed lap.
    objective
        The objective.
    laps
        Lap counts and the combination rule.

    Returns
    -------
    RaceScore
        The evaluation's value, failure and terms, and the score of every lap
        driven. A race that ended before all laps were driven without a
        recorded failure fails with reason ``"unfinished"``.
    """
    return score_observations([log.lap_observation(i) for i in range(len(log.laps))], objective, laps)


def score_observations(
    observations: Sequence[LapObservation], objective: ObjectiveConfig, laps: LapSettings, *,
    time_lost: Sequence[float] | None = None, lost_weight: float = 1.0, barrier: bool = True,
) -> RaceScore:
    """Score the laps of a race given as the objective's observations (:func:`score_race` on a race log).

    Parameters
    ----------
    observations
        Every lap driven, warm-up first, up to and including the first failed one.
    objective
        The objective.
    laps
        Lap counts and the combination rule.
    time_lost
        Head to head: the time each lap lost behind other cars [s], one per observation; each
        lap's ``J`` is then :func:`vpbo.objective.with_time_lost` of its value (``None``: the
        time trial's score, unchanged).
    lost_weight
        Weight of ``time_lost`` in ``J`` [-].
    barrier
        Whether a clean lap's ``J`` includes the barrier term ``B`` (the distance beyond ``d_tol``
        from the reference line). ``False`` head to head, where leaving the line is how a car
        passes: ``B`` is still reported in the lap's terms, but not charged.

    Returns
    -------
    RaceScore
        As :func:`score_race`; the lap time of a lap is its observation's (``nan`` unless finished).
    """
    if time_lost is not None and len(time_lost) != len(observations):
        raise ValueError(f"time_lost has {len(time_lost)} values for {len(observations)} laps")
    scores: list[LapScore] = []
    for i, obs in enumerate(observations):
        res = evaluate(obs, objective)
        if not barrier and not res.failed and res.terms.get("B", 0.0) != 0.0:
            res = ObjectiveResult(float(res.J - res.terms["B"]), False, None, res.terms)
        if time_lost is not None:
            res = with_time_lost(res, time_lost[i], lost_weight)
        scores.append(LapScore(i, i >= laps.warmup, obs.lap_time, res.J, res.failed, res.reason, dict(res.terms)))
    n_laps = laps.warmup + laps.timed
    first_fail = next((s for s in scores if s.failed), None)
    if first_fail is not None:
        return RaceScore(float(objective.J_fail), True, first_fail.reason, first_fail.index,
                         dict(first_fail.terms), tuple(scores))
    if len(scores) < n_laps:
        return RaceScore(float(objective.J_fail), True, "unfinished", len(scores), {}, tuple(scores))
    timed = [s for s in scores if s.timed][: laps.timed]
    if laps.aggregate == "max":
        worst = max(timed, key=lambda s: s.J)
        return RaceScore(float(worst.J), False, None, None, dict(worst.terms), tuple(scores))
    keys = [k for k in timed[0].terms if all(k in s.terms for s in timed)]
    terms = {k: float(np.mean([s.terms[k] for s in timed])) for k in keys}
    return RaceScore(float(np.mean([s.J for s in timed])), False, None, None, terms, tuple(scores))
