"""The planner's opponent logic: prediction, the rows at overlapping stages, the decision, following."""

from __future__ import annotations

import numpy as np
import pytest

from vpbo.control import Command, ControlOutput, Observation, TrackedCar
from vpbo.planner.ocp import STAGE
from vpbo.planner.opponents import (
    OpponentRows,
    OvertakeSettings,
    Predicted,
    follow_speed,
    overlap_stages,
    predict_on_profile,
    predict_progress,
)
from vpbo.planner.spec import CarLimits
from vpbo.race import make_setup
from vpbo.track import load_track

T_S = 0.1
N = 25
CAR = CarLimits()


@pytest.fixture(scope="module")
def reference():  # noqa: ANN201
    return make_setup(load_track("oval"), "vtapp").reference


def test_constant_progress_prediction() -> None:
    """s + v k T_s: 10 m at 2 m/s, 0.1 s apart."""
    np.testing.assert_allclose(predict_progress(10.0, 2.0, 0.1, 4), [10.0, 10.2, 10.4, 10.6], atol=1e-12)


def test_profile_prediction_first_step_and_scale(reference) -> None:  # noqa: ANN001
    """The first step is T_s v; a car at the profile's own speed follows the profile (ratio 1)."""
    s0 = 5.0
    v0 = float(reference.speed(s0))
    s = predict_on_profile(s0, 0.5 * v0, T_S, 5, reference)
    assert s[1] - s[0] == pytest.approx(T_S * 0.5 * v0, rel=1e-12)
    full = predict_on_profile(s0, v0, T_S, 5, reference)
    for k in range(1, 5):
        assert full[k] - full[k - 1] == pytest.approx(T_S * float(reference.speed(full[k - 1])), rel=1e-9)


def test_overlap_stages() -> None:
    """|s_o - s_ego| < reach, stage by stage."""
    np.testing.assert_array_equal(overlap_stages(np.array([5.0, 5.0, 5.0]), np.array([3.9, 4.1, 6.0]), 1.0),
                                  [False, True, False])


@pytest.mark.parametrize(("excess", "expected"), [(2.0, np.sqrt(16.0 + 2 * 4.0 * 2.0)), (0.0, 4.0), (-0.5, 3.0),
                                                  (-3.0, 2.0)])
def test_follow_speed(excess: float, expected: float) -> None:
    """sqrt(v_o² + 2 b excess) above the gap to keep, v_o + k excess below it, never under v_o / 2 (v_o = 4 m/s,
    b = 4 m/s², k = 2 1/s)."""
    cfg = OvertakeSettings(follow_decel=4.0, cap_gain=2.0)
    assert float(follow_speed(4.0, np.array([excess]), cfg)[0]) == pytest.approx(expected, rel=1e-12)


def _stage_params(reference, s0: float, v: float, room: float = 1.0) -> np.ndarray:  # noqa: ANN001
    """Per-stage parameters of an ego whose stages advance at ``v`` from ``s0`` on ``reference``."""
    s = s0 + v * T_S * np.arange(N)
    P = np.zeros((len(STAGE), N))
    pos, tan = reference.curve.frame(s)
    P[STAGE.span("ref_x", "ref_y")], P[STAGE.span("tan_x", "tan_y")], P[STAGE.ref_s] = pos.T, tan.T, s
    P[STAGE.v_rvp] = v
    P[STAGE.bound_lo], P[STAGE.bound_hi] = -room, room
    P[STAGE.corr_lo], P[STAGE.corr_hi] = -0.5 * room, 0.5 * room
    return P


def _offset_states(reference, P: np.ndarray, e: float) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
    """x0 (4,) and warm start X (4, N) on the stages of ``P``, ``e`` to the left of the line."""
    tan = P[STAGE.span("tan_x", "tan_y")]
    xy = P[STAGE.span("ref_x", "ref_y")] + e * np.array([-tan[1], tan[0]])
    X = np.vstack([xy, np.zeros(N), P[STAGE.ref_s]])
    return X[:, 0].copy(), X


def _opponent(reference, s: float, speed: float) -> TrackedCar:  # noqa: ANN001
    x, y = (float(c) for c in reference.curve.position(s))
    return TrackedCar(car=1, t=0.0, x=x, y=y, psi=0.0, speed=speed, length=CAR.car_length, width=CAR.car_width)


@pytest.mark.parametrize("side", ["left", "right"])
def test_pass_rows_at_the_overlapping_stages(reference, side: str) -> None:  # noqa: ANN001
    """Passing left raises bound_lo to d_o + (w_ego + w_o)/2 + clearance at exactly the stages where the CGs are
    within the half lengths plus the gap (right: lowers bound_hi to d_o − ...); the other stages keep the track's."""
    cfg = OvertakeSettings(profile_prediction=False, max_curvature=10.0)
    rows = OpponentRows(reference, CAR, T_S, cfg)
    s0, v_ego, s_opp, v_opp = 10.0, 5.0, 13.0, 3.0
    P = _stage_params(reference, s0, v_ego)
    x0, X = _offset_states(reference, P, 0.6 if side == "left" else -0.6)
    obs = Observation(t=0.0, x=float(x0[0]), y=float(x0[1]), psi=0.0, vx=v_ego)
    rows.modes = {1: side}
    assert rows.begin(obs, (_opponent(reference, s_opp, v_opp),))
    Q = rows.apply(P, x0, X)
    k = np.arange(N)
    gap = (s_opp + v_opp * T_S * k) - (s0 + v_ego * T_S * k + CAR.rear_to_cg)
    over = np.abs(gap) < CAR.car_length + cfg.gap
    assert over.any() and not over.all()
    need = CAR.car_width + cfg.clearance
    if side == "left":
        np.testing.assert_allclose(Q[STAGE.bound_lo, over], need, atol=1e-6)
        np.testing.assert_array_equal(Q[STAGE.bound_lo, ~over], -1.0)
        np.testing.assert_array_equal(Q[STAGE.bound_hi], 1.0)
    else:
        np.testing.assert_allclose(Q[STAGE.bound_hi, over], -need, atol=1e-6)
        np.testing.assert_array_equal(Q[STAGE.bound_hi, ~over], 1.0)
        np.testing.assert_array_equal(Q[STAGE.bound_lo], -1.0)
    np.testing.assert_array_equal(Q[STAGE.corr_lo, over], Q[STAGE.bound_lo, over])
    np.testing.assert_array_equal(Q[STAGE.v_rvp], P[STAGE.v_rvp])
    assert rows.modes == {1: side}


def test_rows_move_a_little_per_tick_from_the_warm_start(reference) -> None:  # noqa: ANN001
    """A pass row is at most ``shift`` beyond the warm start's contouring error (here 0 on the line)."""
    cfg = OvertakeSettings(profile_prediction=False, max_curvature=10.0, shift=0.1)
    rows = OpponentRows(reference, CAR, T_S, cfg)
    P = _stage_params(reference, 10.0, 5.0)
    x0, X = _offset_states(reference, P, 0.0)
    rows.modes = {1: "left"}
    rows.begin(Observation(t=0.0, x=float(x0[0]), y=float(x0[1]), psi=0.0, vx=5.0),
               (_opponent(reference, 13.0, 3.0),))
    Q = rows.apply(P, x0, X)
    changed = Q[STAGE.bound_lo] != -1.0
    assert changed.any()
    np.testing.assert_allclose(Q[STAGE.bound_lo, changed], 0.1, atol=1e-6)


def _decide(rows: OpponentRows, room_left: float, speed: float = 3.0) -> str:
    """The mode for an opponent on the line over stages 5..9 of 25, with ``room_left`` of room on its left."""
    cfg, side = rows.settings, CAR.car_width + rows.settings.clearance
    P = np.zeros((len(STAGE), N))
    P[STAGE.ref_s] = 10.0 + 0.5 * np.arange(N)
    P[STAGE.v_rvp] = 5.0
    P[STAGE.bound_hi] = side + room_left
    P[STAGE.bound_lo] = -side - 0.01 - cfg.min_room  # the right is closed
    over = np.zeros(N, dtype=bool)
    over[5:10] = True
    opp = Predicted(car=1, s=13.0, d=0.0, v=speed, length=CAR.car_length, width=CAR.car_width)
    return rows.decide(opp, P, over, side)


def test_decision_with_hysteresis(reference) -> None:  # noqa: ANN001
    """From follow, a pass starts with room >= min_room + hysteresis; once passing, it goes on down to -abort_room;
    no pass when the ego is not faster by speed_margin."""
    cfg = OvertakeSettings(min_room=0.05, hysteresis=0.1, abort_room=0.2, speed_margin=0.3, max_curvature=10.0)
    rows = OpponentRows(reference, CAR, T_S, cfg)
    assert _decide(rows, 0.1) == "follow"  # open, but not by the hysteresis
    assert _decide(rows, 0.2) == "left"
    assert _decide(rows, 0.1) == "left"
    assert _decide(rows, -0.15) == "left"  # within the abort room
    assert _decide(rows, -0.25) == "follow"
    assert _decide(rows, 0.5, speed=4.8) == "follow"  # 5.0 is not faster than 4.8 + 0.3
    assert _decide(rows, 0.5, speed=4.6) == "left"


def test_alone_nothing_changes(reference) -> None:  # noqa: ANN001
    """No opponent: begin() is False and apply() returns P itself; a car 2 m behind is seen but changes nothing,
    and the command goes through uncapped."""
    rows = OpponentRows(reference, CAR, T_S)
    P = _stage_params(reference, 10.0, 5.0)
    x0, X = _offset_states(reference, P, 0.0)
    obs = Observation(t=0.0, x=float(x0[0]), y=float(x0[1]), psi=0.0, vx=5.0)
    assert not rows.begin(obs, ())
    assert rows.apply(P, x0, X) is P
    assert rows.begin(obs, (_opponent(reference, 8.0, 3.0),))
    assert rows.apply(P, x0, X) is P
    out = ControlOutput(command=Command(7.0, 0.1))
    assert rows.end(out) is out
    assert not rows.active


@pytest.mark.codegen
def test_alone_step_with_opponents_is_step(reference) -> None:  # noqa: ANN001
    """A planner alone in a multi-car race (step_with_opponents with no opponents) drives the same race, to the
    last bit, as run_race (step)."""
    from vpbo.planner.theta import default_params
    from vpbo.race import RaceConfig, make_controller
    from vpbo.race.multi import MultiRaceConfig, RaceCar, run_multi_race

    setup = make_setup(load_track("oval"), "vpmpcc")
    theta = default_params("vpmpcc", "oval", setup.vehicle).theta
    alone = setup.race(theta, 1)
    ego = make_controller(setup, theta)
    race = run_multi_race([RaceCar(name="ego", controller=ego, vehicle=setup.vehicle, reference=setup.reference)],
                          setup.track, MultiRaceConfig(race=RaceConfig(laps=1, lap_timeout=setup.race_config(1)
                                                                       .lap_timeout)))
    log = race.logs[0]
    for name in ("t", "x", "y", "psi", "vx", "vy", "v_cmd", "delta_cmd", "progress"):
        np.testing.assert_array_equal(log.column(name), alone.column(name), err_msg=name)


@pytest.mark.slow
@pytest.mark.codegen
def test_behind_a_085_vtapp_the_planner_follows_without_contact() -> None:
    """Behind VTAPP at 0.85 pace, 1 s ahead on four_corners, the planner races 3 laps of the leader with no contact
    and no failure (where it finds no straight to pass on, it follows)."""
    from vpbo.planner.theta import default_params
    from vpbo.race import make_controller
    from vpbo.race.multi import MultiRaceConfig, RaceCar, StartSlot, run_multi_race
    from vpbo.race.opponents import OpponentSpec, make_opponent

    setup = make_setup(load_track("four_corners"), "vpmpcc")
    ego = make_controller(setup, default_params("vpmpcc", "four_corners", setup.vehicle).theta)
    ctrl, ref = make_opponent(OpponentSpec.parse("vtapp:0.85"), setup)
    cars = [RaceCar(name="ego", controller=ego, vehicle=setup.vehicle, reference=setup.reference),
            RaceCar(name="vtapp", controller=ctrl, vehicle=setup.vehicle, reference=ref, slot=StartSlot(1.0, "s"))]
    race = run_multi_race(cars, setup.track, MultiRaceConfig(race=setup.race_config(3)))
    assert not race.contacts
    assert all(lap.failure is None for lap in race.logs[0].laps)
    assert race.logs[0].completed_laps >= 2
