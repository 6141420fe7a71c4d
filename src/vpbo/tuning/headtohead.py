"""Head-to-head evaluation: θ raced against a scenario's opponent, and the ego's laps scored.

A tuning config lists opponent scenarios beside tracks and plants
(``opponents:`` of :class:`~vpbo.tuning.settings.TuningSettings`), each an
:class:`OpponentScenario`: one opponent (VTAPP, the VPMPCC planner with the
shipped θ of the track, or the defender, at a speed scale of the reference
profile), its start gap, the opponent tracker's noise, the ego's decision
settings (:class:`~vpbo.planner.opponents.OvertakeSettings`, fixed for the
run) and the two constants of the time-lost term.

Per condition (track, plant, scenario) :func:`race_scenario` races the ego
(θ, at the start line, standing start) against the opponent with
:func:`vpbo.race.multi.run_multi_race`: the race stops at the first contact,
whichever car caused it, and ends when the ego completes its laps (an
opponent that completes its laps first retires). :func:`score_head_to_head`
scores the ego's laps as the time trial does, a contact being a failed lap
(reason ``"contact"``), and adds ``lost_weight`` times the time it lost
behind the opponent (:func:`vpbo.objective.time_lost_behind`, the module
notes of :mod:`vpbo.objective`) to each lap's ``J``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from vpbo.objective import ObjectiveConfig, time_lost_behind
from vpbo.race.multi import MultiRaceConfig, RaceCar, run_multi_race
from vpbo.race.multilog import MultiRaceLog
from vpbo.race.opponents import OpponentSpec, make_opponent
from vpbo.raceline import Raceline
from vpbo.tuning.scenario import OpponentScenario
from vpbo.tuning.scoring import RaceScore, score_observations
from vpbo.tuning.settings import LapSettings

if TYPE_CHECKING:
    import casadi as ca

    from vpbo.planner import StageFunctions, Theta
    from vpbo.race import RaceConfig, RaceSetup
    from vpbo.sim import SimConfig

__all__ = ["race_scenario", "score_head_to_head", "time_lost_per_lap"]


def race_scenario(
    scenario: OpponentScenario, setup: RaceSetup, theta: Theta, race: RaceConfig, plant: SimConfig, *,
    opponent_setup: RaceSetup, opponent_theta: Theta | None, funcs: StageFunctions | None = None,
    predictor: ca.Function | None = None, compile: bool = True,
) -> MultiRaceLog:
    """Race the ego (θ on ``setup``) against the scenario's opponent (see the module notes).

    Parameters
    ----------
    scenario
        The opponent, its start, the tracker and the ego's decision settings.
    setup
        The ego's set-up.
    theta
        The ego's θ.
    race
        The closed-loop settings (laps of the ego, lap timeout, ...).
    plant
        The plant settings of both cars.
    opponent_setup
        A set-up on the minimum-curvature line for the opponent (the ego's unless it is MPCC's).
    opponent_theta
        θ of a ``vpmpcc`` opponent.
    funcs, predictor
        The ego's loaded stage functions and pose prediction, reused (also by a ``vpmpcc``
        opponent of the ego's spec).
    compile
        Use the compiled stage functions.
    """
    from vpbo.race import make_controller

    ego = make_controller(setup, theta, funcs=funcs, predictor=predictor, compile=compile)
    rows = getattr(ego, "opponents", None)
    if rows is not None and hasattr(rows, "settings"):
        rows.settings = scenario.overtake
    spec = OpponentSpec(scenario.kind, scenario.scale, scenario.slot)
    shared = opponent_setup.spec == setup.spec  # the ego's stage functions serve a vpmpcc opponent of its spec
    opponent, reference = make_opponent(spec, opponent_setup, opponent_theta, funcs=funcs if shared else None,
                                        predictor=predictor if shared else None, compile=compile)
    cars = [RaceCar(name="ego", controller=ego, vehicle=setup.vehicle, reference=setup.reference, sim=plant),
            RaceCar(name=scenario.label, controller=opponent, vehicle=opponent_setup.vehicle, reference=reference,
                    slot=scenario.slot, sim=plant)]
    config = MultiRaceConfig(race=race, stop_at_contact=True, tracker=scenario.tracker, finisher=0)
    return run_multi_race(cars, setup.track, config)


def time_lost_per_lap(race: MultiRaceLog, reference: Raceline, follow_distance: float) -> np.ndarray:
    """``T_lost`` of each of the ego's (car 0's) laps [s], shape ``(laps,)``.

    The ego's samples are those of its log, each lasting from the previous one
    (from ``t = 0`` for the first); ``v_ref`` is ``reference``'s profile speed at
    the projection of the ego's position onto it; the other cars' progress and
    speed are read from the same rows of their logs (NaN once they stopped).
    See :func:`vpbo.objective.time_lost_behind`.
    """
    ego = race.logs[0]
    n = ego.samples.shape[0]
    laps = len(ego.laps)
    if n == 0 or laps == 0:
        return np.zeros(laps)
    t = ego.column("t")
    dt = np.diff(t, prepend=0.0)
    speed = np.hypot(ego.column("vx"), ego.column("vy"))
    s_ref, _ = reference.curve.project(np.column_stack([ego.column("x"), ego.column("y")]))
    v_ref = reference.speed(s_ref)
    others = race.logs[1:]
    ahead = np.full((n, len(others)), np.nan)
    v_o = np.full((n, len(others)), np.nan)
    progress = ego.column("progress")
    for j, log in enumerate(others):
        m = min(n, log.samples.shape[0])
        ahead[:m, j] = log.column("progress")[:m] - progress[:m]
        v_o[:m, j] = np.hypot(log.column("vx")[:m], log.column("vy")[:m])
    lost = time_lost_behind(dt, speed, v_ref, ahead, v_o, follow_distance)
    lap = ego.column("lap").astype(int)
    return np.bincount(np.clip(lap, 0, laps - 1), weights=lost, minlength=laps)[:laps]


def score_head_to_head(race: MultiRaceLog, reference: Raceline, objective: ObjectiveConfig, laps: LapSettings,
                       scenario: OpponentScenario) -> RaceScore:
    """Score the ego's (car 0's) laps of a head-to-head race: the time trial's scoring
    (:func:`~vpbo.tuning.scoring.score_observations`; a contact is a failed lap, reason ``"contact"``)
    with ``scenario.lost_weight`` times each lap's :func:`time_lost_per_lap` added to its ``J`` and
    without the barrier term ``B``: a pass leaves the reference line, and charging it as the time
    trial charges a lap off the line made a pass score worse than a contact (``J_fail``)."""
    ego = race.logs[0]
    observations = [ego.lap_observation(i) for i in range(len(ego.laps))]
    lost = time_lost_per_lap(race, reference, scenario.follow_distance)
    return score_observations(observations, objective, laps, time_lost=tuple(float(v) for v in lost),
                              lost_weight=scenario.lost_weight, barrier=False)
