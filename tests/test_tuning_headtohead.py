"""Tuning head to head: the opponent scenarios of a config, the time lost behind, contacts as failures."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from helpers_tuning import outcome_bits
from vpbo.errors import ConfigError
from vpbo.objective import LapObservation, ObjectiveConfig, ObjectiveResult, evaluate, time_lost_behind, with_time_lost
from vpbo.planner.opponents import OvertakeSettings
from vpbo.planner.theta import default_params
from vpbo.race import RaceConfig, make_controller, make_setup, run_race
from vpbo.race.multilog import MultiRaceLog
from vpbo.race.runner import RaceLog
from vpbo.race.stepper import LOG_FIELDS, lap_result
from vpbo.sim import SimConfig
from vpbo.track import load_track
from vpbo.tuning.evaluation import ClosedLoopEvaluator, SetupCache
from vpbo.tuning.headtohead import race_scenario, score_head_to_head, time_lost_per_lap
from vpbo.tuning.problem import TuningProblem
from vpbo.tuning.scenario import OpponentScenario
from vpbo.tuning.scoring import score_observations, score_race
from vpbo.tuning.settings import LapSettings, TuningSettings

ONE_LAP = LapSettings(warmup=0, timed=1)
DT = 0.025


@pytest.fixture(scope="module")
def oval():  # noqa: ANN201
    return make_setup(load_track("oval"), "vpmpcc")


# ------------------------------------------------------------------------------------------- the term itself
def test_time_lost_behind_by_hand() -> None:
    """Ego at 2 m/s, its profile 4 m/s: dt (1 - 2/4) = 0.0125 s a sample while held up, else 0.

    Row 0: a car 1 m ahead at 3 m/s (slower than the profile): held. Row 1: the car at 5 m/s: not held.
    Row 2: 4 m ahead, beyond X = 3 m: not held. Row 3: the car behind: not held. Row 4: one car not racing
    (NaN), the other 2.5 m ahead at 1 m/s: held. Row 5: held, but the ego above its profile: 0.
    """
    dt = np.full(6, DT)
    speed = np.array([2.0, 2.0, 2.0, 2.0, 2.0, 5.0])
    v_ref = np.full(6, 4.0)
    ahead = np.array([[1.0, np.nan], [1.0, np.nan], [4.0, np.nan], [-1.0, np.nan], [np.nan, 2.5], [1.0, 2.0]])
    v_o = np.array([[3.0, 0.0], [5.0, 0.0], [3.0, 0.0], [3.0, 0.0], [0.0, 1.0], [3.0, 3.0]])
    lost = time_lost_behind(dt, speed, v_ref, ahead, v_o, 3.0)
    np.testing.assert_allclose(lost, [0.0125, 0.0, 0.0, 0.0, 0.0125, 0.0], rtol=0, atol=1e-15)
    with pytest.raises(ConfigError, match="follow distance"):
        time_lost_behind(dt, speed, v_ref, ahead, v_o, 0.0)


def test_with_time_lost_adds_to_a_clean_lap_only() -> None:
    """J 10 s plus 2 x 0.25 s lost is 10.5 s; a failed lap keeps J_fail."""
    clean = ObjectiveResult(10.0, False, None, {"T_lap": 10.0})
    assert with_time_lost(clean, 0.25, 2.0).J == 10.5
    assert with_time_lost(clean, 0.25, 2.0).terms == {"T_lap": 10.0, "time_lost": 0.25}
    failed = ObjectiveResult(30.0, True, "contact", {})
    assert with_time_lost(failed, 0.25).J == 30.0 and with_time_lost(failed, 0.25).reason == "contact"
    with pytest.raises(ConfigError, match="time lost"):
        with_time_lost(clean, -0.1)


def _log(setup, rows: np.ndarray, laps: list[float]) -> RaceLog:  # noqa: ANN001
    lap_col = rows[:, LOG_FIELDS.index("lap")]
    results = tuple(lap_result(i, rows[lap_col == i], t, None, setup.reference.length) for i, t in enumerate(laps))
    return RaceLog(controller="c", track=setup.track.name, reference_length=setup.reference.length,
                   samples=rows, laps=results)


def _rows(setup, progress: np.ndarray, speed: float, lap: np.ndarray) -> np.ndarray:  # noqa: ANN001
    n = progress.size
    rows = np.zeros((n, len(LOG_FIELDS)))
    col = {name: i for i, name in enumerate(LOG_FIELDS)}
    xy = setup.reference.curve.position(progress)
    rows[:, col["t"]] = DT * np.arange(1, n + 1)
    rows[:, col["x"]], rows[:, col["y"]] = xy[:, 0], xy[:, 1]
    rows[:, col["vx"]] = speed
    rows[:, col["progress"]] = progress
    rows[:, col["lap"]] = lap
    return rows


def test_head_to_head_score_by_hand(oval) -> None:  # noqa: ANN001
    """A contrived race of 80 samples (2 laps of 40) on a profile of 4 m/s everywhere.

    The ego drives 2 m/s. The other car is 10 m ahead in lap 0 (not holding the ego up), 1 m ahead
    at 3 m/s in the first 20 samples of lap 1 (held: 20 x 0.0125 = 0.25 s) and has stopped (its log
    ends) for the last 20. T_lost = (0, 0.25) s, and each lap's J is the time trial's plus 1.5 x
    T_lost: lap 1's 0.375 s more, the mean of the two 0.1875 s more.
    """
    reference = replace(oval.reference, v=np.full_like(oval.reference.v, 4.0))
    ego_progress = 2.0 * DT * np.arange(1, 81)
    lap = np.repeat([0.0, 1.0], 40)
    ego = _log(oval, _rows(oval, ego_progress, 2.0, lap), [1.0, 1.0])
    other_progress = ego_progress[:60] + np.where(np.arange(60) < 40, 10.0, 1.0)
    other = _log(oval, _rows(oval, other_progress, 3.0, np.zeros(60)), [])
    race = MultiRaceLog(names=("ego", "other"), logs=(ego, other), contacts=(), laps=2,
                        track_length=oval.track.length, end="laps")
    np.testing.assert_allclose(time_lost_per_lap(race, reference, 3.0), [0.0, 0.25], rtol=0, atol=1e-12)
    objective = ObjectiveConfig(D_lb=0.0, D_ref=2.0, t_lb=0.5, d_ub=10.0)
    laps = LapSettings(warmup=0, timed=2, aggregate="mean")
    scenario = OpponentScenario(lost_weight=1.5, follow_distance=3.0)
    h2h = score_head_to_head(race, reference, objective, laps, scenario)
    alone = score_observations([ego.lap_observation(i) for i in range(2)], objective, laps)
    assert not h2h.failed and not alone.failed
    assert h2h.laps[0].J == alone.laps[0].J
    assert h2h.laps[1].J == pytest.approx(alone.laps[1].J + 0.375, abs=1e-12)
    assert h2h.J == pytest.approx(alone.J + 0.1875, abs=1e-12)
    assert h2h.laps[1].terms["time_lost"] == pytest.approx(0.25, abs=1e-12)
    assert evaluate(ego.lap_observation(1), objective).J == alone.laps[1].J


def test_head_to_head_laps_are_not_charged_the_barrier_term() -> None:
    """A straight lap of 40 points 1 m apart, 0.75 m off the line with d_tol 0.5 m: the time trial
    charges B = -100 log(1 / 1.5) = 40.5465 s; head to head (``barrier=False``) the lap's J is the
    time trial's less that B, which stays in the terms. A failed lap scores J_fail either way."""
    points = np.column_stack([np.arange(40.0), np.zeros(40)])
    lap = LapObservation(lap_time=10.0, d=np.full(40, 0.75), points=points)
    objective = ObjectiveConfig(D_lb=0.0, D_ref=39.0, t_lb=5.0, d_ub=10.0, d_tol=0.5)
    laps = LapSettings(warmup=0, timed=1)
    charged = score_observations([lap], objective, laps)
    free = score_observations([lap], objective, laps, time_lost=(0.0,), barrier=False)
    b = -100.0 * math.log(1.0 / 1.5)
    assert charged.terms["B"] == pytest.approx(b, rel=1e-12)
    assert free.terms["B"] == charged.terms["B"]
    assert free.J == pytest.approx(charged.J - b, abs=1e-9)
    assert free.J == pytest.approx(free.terms["L"] + free.terms["I"], abs=1e-9)
    crashed = LapObservation(lap_time=float("nan"), d=np.full(40, 0.75), points=points, failure="spin")
    assert score_observations([crashed], objective, laps, barrier=False).J == objective.J_fail


def test_a_contact_is_a_failure_scored_j_fail(oval) -> None:  # noqa: ANN001
    """VTAPP at the full profile, blind to others, drives into VTAPP at 0.5 of it starting 1 s ahead:
    the race stops at the contact and the lap scores J_fail, reason "contact"."""
    setup = replace(oval, planner="vtapp")
    scenario = OpponentScenario(kind="vtapp", scale=0.5, gap=1.0)
    race = race_scenario(scenario, setup, None, RaceConfig(laps=1, lap_timeout=30.0), SimConfig(),
                         opponent_setup=setup, opponent_theta=None)
    assert race.end == "contact" and len(race.contacts) == 1
    objective = ObjectiveConfig.for_track(oval.limits.lap_time, oval.reference_length)
    score = score_head_to_head(race, setup.reference, objective, ONE_LAP, scenario)
    assert score.failed and score.reason == "contact" and score.failed_lap == 0
    assert score.J == objective.J_fail


# ------------------------------------------------------------------------------------------- the evaluation


def test_without_opponents_j_is_the_time_trials_to_the_last_bit(oval) -> None:  # noqa: ANN001
    """No ``opponents`` key, an empty list, and the time trial scored directly: the same J, bit for bit;
    settings.json has no ``opponents`` key."""
    theta = default_params("vpmpcc", "oval").theta
    plain = TuningSettings(laps=ONE_LAP)
    empty = TuningSettings.from_dict({"laps": {"warmup": 0, "timed": 1}, "opponents": []})
    assert empty == plain and "opponents" not in plain.to_dict()
    problem = TuningProblem.from_settings(oval, plain)
    assert problem.opponents == () and problem.rivals == ()
    x = tuple(problem.point(theta))
    a = ClosedLoopEvaluator(problem)(x)
    b = ClosedLoopEvaluator(TuningProblem.from_settings(oval, empty), SetupCache())(x)
    assert outcome_bits(a) == outcome_bits(b)
    log = run_race(make_controller(oval, problem.theta(x)), oval.make_simulator(problem.simulator), oval.track,
                   oval.reference, problem.race)
    direct = score_race(log, problem.objective, ONE_LAP)
    assert a.J.hex() == direct.J.hex() and not a.failed


def test_an_evaluation_fails_at_a_contact_with_j_fail(oval) -> None:  # noqa: ANN001
    """The planner with its look-ahead shrunk to 1 mm (it sees no opponent) and no speed cap drives into
    VTAPP at half pace: the evaluation fails, J = J_fail, reason "contact" with the scenario named."""
    blind = OvertakeSettings(look_ahead=0.001, min_gap=0.0)
    settings = TuningSettings(laps=ONE_LAP, opponents=(OpponentScenario(kind="vtapp", scale=0.5, overtake=blind),))
    problem = TuningProblem.from_settings(oval, settings)
    out = ClosedLoopEvaluator(problem, SetupCache())(tuple(problem.point(default_params("vpmpcc", "oval").theta)))
    assert out.failed and out.status == "failed" and out.failed_lap == 0
    assert out.reason == "contact (against vtapp 0.5, 1 s ahead)"
    assert out.J == problem.objective.J_fail


@pytest.mark.slow
def test_an_opponent_adds_the_time_lost_behind(oval) -> None:  # noqa: ANN001
    """Against VTAPP at 0.85, 1 s ahead: clean, J at least the time trial's, the time lost in the terms."""
    theta = default_params("vpmpcc", "oval").theta
    solo = TuningProblem.from_settings(oval, TuningSettings(laps=ONE_LAP))
    x = tuple(solo.point(theta))
    alone = ClosedLoopEvaluator(solo, SetupCache())(x)
    h2h = TuningProblem.from_settings(oval, TuningSettings(laps=ONE_LAP, opponents=(OpponentScenario(),)))
    out = ClosedLoopEvaluator(h2h, SetupCache())(x)
    assert not out.failed, out.reason
    assert out.J >= alone.J
    assert out.terms["time_lost"] > 0.0
    # head to head the barrier term is reported but not charged
    assert out.J == pytest.approx(out.terms["L"] + out.terms["I"] + out.terms["time_lost"], abs=1e-9)


# ------------------------------------------------------------------------------------------- overtake settings searched
def test_overtake_space_is_checked() -> None:
    ok = TuningSettings.from_dict({"opponents": [{"kind": "vtapp", "scale": 0.85}],
                                   "overtake_space": [{"name": "max_curvature", "low": 0.03, "high": 0.2}]})
    assert TuningSettings.from_dict(ok.to_dict()) == ok
    assert "overtake_space" not in TuningSettings().to_dict()
    bad = [
        ({"overtake_space": [{"name": "max_curvature", "low": 0.03, "high": 0.2}]}, "give opponents too"),
        ({"opponents": [{"kind": "vtapp", "scale": 0.85}], "overtake_space": [{"name": "q_v", "low": 1, "high": 2}]},
         "overtake_space[0]: unknown overtake setting 'q_v'"),
        ({"opponents": [{"kind": "vtapp", "scale": 0.85}],
          "overtake_space": [{"name": "lateral_rate", "low": 0.0, "high": 2.0}]},
         "overtake_space[0]: overtake settings lateral_rate: must be a number > 0, got 0.0"),
        ({"opponents": [{"kind": "vtapp", "scale": 0.85}], "overtake_space": {"name": "gap"}},
         "overtake_space: expected a list of dimensions"),
    ]
    for data, phrase in bad:
        with pytest.raises(ConfigError, match=None) as info:
            TuningSettings.from_dict(data, "h2h.yaml")
        assert str(info.value).startswith("h2h.yaml: ") and phrase in str(info.value), str(info.value)


def test_the_searched_overtake_settings_reach_the_race(oval) -> None:  # noqa: ANN001
    """look_ahead and min_gap searched: θ(x) is the planner's alone, the scenario gets the values at x, the shipped
    θ's point takes the scenario's own values; at look_ahead 1 mm and min_gap 0 the ego drives into VTAPP at half
    pace (J = J_fail, "contact"), as with the same values fixed in the scenario."""
    settings = TuningSettings.from_dict({
        "laps": {"warmup": 0, "timed": 1},
        "opponents": [{"kind": "vtapp", "scale": 0.5, "overtake": {"clearance": 0.3}}],
        "overtake_space": [{"name": "look_ahead", "low": 0.001, "high": 20.0},
                           {"name": "min_gap", "low": 0.0, "high": 0.5}]})
    problem = TuningProblem.from_settings(oval, settings)
    names = [d.name for d in problem.space.dims]
    assert names[-2:] == ["overtake.look_ahead", "overtake.min_gap"] and len(names) == 11
    theta = default_params("vpmpcc", "oval").theta
    x0 = problem.point(theta)
    assert problem.theta(x0) == theta
    assert problem.overtake_values(x0) == {"look_ahead": 15.0, "min_gap": 0.3}
    x = np.array([*x0[:-2], 0.001, 0.0])
    assert problem.theta(x) == theta
    scenario = problem.scenario(0, x)
    assert (scenario.overtake.look_ahead, scenario.overtake.min_gap, scenario.overtake.clearance) == (0.001, 0.0, 0.3)
    out = ClosedLoopEvaluator(problem, SetupCache())(tuple(x))
    assert out.failed and out.reason == "contact (against vtapp 0.5, 1 s ahead)" and out.J == problem.objective.J_fail
