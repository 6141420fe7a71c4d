"""Scoring a race: the objective of every lap and how the laps combine into ``J``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vpbo.objective import ObjectiveConfig
from vpbo.race import LOG_FIELDS, LapResult, RaceLog
from vpbo.tuning.scoring import score_race
from vpbo.tuning.settings import LapSettings

R = 10.0


M = 400


CHORD = 2.0 * R * math.sin(math.pi / M)


def _lap(index: int, lap_time: float, failure: str | None = None) -> LapResult:
    nan = float("nan")
    done = failure is None
    return LapResult(index, done, failure, lap_time if done else nan, nan, nan, nan, nan, nan, nan, nan, nan,
                     nan, 0, nan)


def _circle_log(lap_times, d_per_lap, failure_at=None, jump_at=None) -> RaceLog:
    """Laps around a circle of radius R, M samples per lap; lap i sits at distance d_per_lap[i]."""
    n = len(d_per_lap)
    k = np.arange(n * M)
    ang = 2.0 * np.pi * k / M
    rows = np.zeros((n * M, len(LOG_FIELDS)))
    rows[:, LOG_FIELDS.index("x")] = R * np.cos(ang)
    rows[:, LOG_FIELDS.index("y")] = R * np.sin(ang)
    rows[:, LOG_FIELDS.index("lap")] = k // M
    rows[:, LOG_FIELDS.index("d")] = np.repeat(d_per_lap, M)
    if jump_at is not None:
        rows[jump_at * M + M // 2, LOG_FIELDS.index("x")] += 0.7
    laps = []
    for i in range(n):
        laps.append(_lap(i, lap_times[i], "off_track" if i == failure_at else None))
    return RaceLog("test", "circle", 2 * np.pi * R, rows, tuple(laps))


OBJ = ObjectiveConfig(kind="ofr", t_lb=9.0, D_ref=62.0, D_lb=55.0, J_fail=9.0, d_tol=0.5, d_ub=0.6)


def _ofr(T: float, length: float, max_d: float) -> float:
    L = T + 20.0 * min(T - 9.0, 0.0)
    I = 10.0 * math.tanh(0.5 * (length - 62.0))  # noqa: E741
    B = -100.0 * math.log(1.0 / max(max_d / 0.5, 1.0))
    return L + I + B


def test_score_takes_the_worst_timed_lap():
    log = _circle_log([12.0, 10.0, 11.0], [0.1, 0.2, 0.75])
    score = score_race(log, OBJ, LapSettings(1, 2, "max"))
    J, failed, reason, failed_lap, terms, scores = (score.J, score.failed, score.reason, score.failed_lap,
                                                    score.terms, score.laps)
    # timed laps have M steps (the previous lap's last sample is prepended), the first lap M - 1
    j1 = _ofr(10.0, M * CHORD, 0.2)
    j2 = _ofr(11.0, M * CHORD, 0.75)  # B = 100 log 1.5 = 40.5 s
    assert not failed and reason is None and failed_lap is None
    assert scores[1].J == pytest.approx(j1, abs=1e-9) and scores[2].J == pytest.approx(j2, abs=1e-9)
    assert scores[0].terms["trajectory_length"] == pytest.approx((M - 1) * CHORD)
    assert J == pytest.approx(max(j1, j2)) and terms["T_lap"] == 11.0
    assert not scores[0].timed and scores[1].timed
    J_mean = score_race(log, OBJ, LapSettings(1, 2, "mean")).J
    assert J_mean == pytest.approx(0.5 * (j1 + j2))


@pytest.mark.parametrize(
    ("log", "reason", "lap"),
    [
        (_circle_log([12.0], [0.1], failure_at=0), "off_track", 0),  # warm-up lap crashed
        (_circle_log([12.0, 10.0], [0.1, 0.1], failure_at=1), "off_track", 1),
        (_circle_log([12.0, 10.0], [0.1, 0.1]), "unfinished", 2),  # the race stopped early
        (_circle_log([12.0, 10.0, 11.0], [0.1, 0.1, 0.1], jump_at=2), "drift", 2),
    ],
)
def test_any_failed_lap_fails_the_evaluation(log, reason, lap):
    score = score_race(log, OBJ, LapSettings(1, 2))
    J, failed, got_reason, failed_lap = score.J, score.failed, score.reason, score.failed_lap
    assert failed and J == OBJ.J_fail and got_reason == reason and failed_lap == lap


def test_short_lap_fails():
    obj = ObjectiveConfig(kind="ofr", t_lb=9.0, D_ref=70.0, D_lb=65.0, J_fail=9.0)
    score = score_race(_circle_log([12.0, 10.0, 11.0], [0.1] * 3), obj, LapSettings(1, 2))
    failed, reason = score.failed, score.reason
    assert failed and reason == "short"
