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
    envelope_speed,
    follow_speed,
    grip_brake_run,
    lateral_speed,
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


def test_profile_prediction_runs_on_the_profile_clock(reference) -> None:  # noqa: ANN001
    """A car at the profile's speed reaches, at stage k, the arc length whose profile time is k T_s later; at half
    that speed, k T_s / 2 later; across the start line the arc length keeps growing (unwrapped)."""
    curve = reference.curve
    nodes = np.append(curve.s, curve.length)
    times = np.append(reference.t, reference.lap_time)
    for s0, c in ((5.0, 1.0), (5.0, 0.5), (curve.length - 1.0, 1.0)):
        v0 = float(reference.speed(s0))
        s = predict_on_profile(s0, c * v0, T_S, 6, reference)
        t0 = float(np.interp(s0 % curve.length, nodes, times))
        t_k = np.interp(np.mod(s, curve.length), nodes, times)
        t_k = np.where(t_k < t0 - 1e-9, t_k + reference.lap_time, t_k)
        np.testing.assert_allclose(t_k - t0, c * T_S * np.arange(6), atol=1e-9)
        assert np.all(np.diff(s) > 0.0)
    # the first step is T_s v to first order: within the speed change over it
    v0 = float(reference.speed(5.0))
    step = predict_on_profile(5.0, v0, T_S, 2, reference)[1] - 5.0
    assert step == pytest.approx(T_S * v0, rel=0.05)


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
    cfg = OvertakeSettings(profile_prediction=False, max_curvature=10.0, pass_gap=0.0)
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


def test_following_never_asks_for_more_braking_than_the_envelope(reference) -> None:  # noqa: ANN001
    """Behind a car too close ahead the follow speed would drop at once (to ``v_o / 2`` here); the RVP speeds of
    the stages are floored at what braking at ``brake_decel`` from the commanded speed reaches,
    ``v_cmd − b T_s k`` (5 − 0.65 k m/s), so the plan is not asked for a stop it cannot make."""
    cfg = OvertakeSettings(profile_prediction=False)
    rows = OpponentRows(reference, CAR, T_S, cfg)
    s0, v_cmd, s_opp, v_opp = 10.0, 5.0, 10.9, 1.0
    P = _stage_params(reference, s0, v_cmd)
    x0, X = _offset_states(reference, P, 0.0)
    x0 = np.append(x0, v_cmd)  # the previous speed command
    assert rows.begin(Observation(t=0.0, x=float(x0[0]), y=float(x0[1]), psi=0.0, vx=v_cmd),
                      (_opponent(reference, s_opp, v_opp),))
    Q = rows.apply(P, x0, X)
    k = np.arange(7)
    np.testing.assert_allclose(Q[STAGE.v_rvp, :7], v_cmd - cfg.brake_decel * T_S * k, atol=1e-12)
    assert np.all(Q[STAGE.v_rvp] >= 0.5 * v_opp - 1e-12)
    assert rows.modes == {1: "follow"}


def test_lateral_speed_is_the_least_squares_slope() -> None:
    """Offsets 0.10, 0.16, 0.20 m at 0, 0.05, 0.1 s: slope Σ(t - t̄)(d - d̄) / Σ(t - t̄)² = 0.005 / 0.005 = 1.0 m/s;
    fewer than three sightings give 0."""
    assert lateral_speed([0.0, 0.05, 0.1], [0.10, 0.16, 0.20]) == pytest.approx(1.0, rel=1e-12)
    assert lateral_speed([0.0, 0.05], [0.0, 0.05]) == 0.0


def _cap_behind_a_car_moving_across(reference, rate: float, ahead: float) -> float:  # noqa: ANN001
    """The speed command [m/s] out of a tick (5 m/s asked) with the ego 0.5 m left of the line at 5 m/s and a car
    ``ahead`` [m] ahead (CG to CG, at the last sighting) at 3 m/s, seen at 0, 0.05 and 0.1 s moving left at
    ``rate`` [m/s] (its offset -0.1 + rate (t - 0.1), 0.1 m right of the line at the last sighting)."""
    cfg = OvertakeSettings(profile_prediction=False)
    rows = OpponentRows(reference, CAR, T_S, cfg)
    rows.modes = {1: "follow"}
    s0, v_cmd, v_opp = 10.0, 5.0, 3.0
    P = _stage_params(reference, s0, v_cmd)
    x0, X = _offset_states(reference, P, 0.5)
    x0 = np.append(x0, v_cmd)
    obs = Observation(t=0.0, x=float(x0[0]), y=float(x0[1]), psi=0.0, vx=v_cmd)
    for t in (0.0, 0.05, 0.1):
        s_o = s0 + CAR.rear_to_cg + ahead + v_opp * (t - 0.1)
        (x, y), (tx, ty) = (np.asarray(a, dtype=float) for a in reference.curve.frame(np.array(s_o)))
        d = -0.1 + rate * (t - 0.1)
        car = TrackedCar(car=1, t=t, x=float(x - d * ty), y=float(y + d * tx), psi=0.0, speed=v_opp,
                         length=CAR.car_length, width=CAR.car_width)
        assert rows.begin(obs, (car,))
        rows.apply(P, x0, X)
        out = rows.end(ControlOutput(command=Command(v_cmd, 0.0)))
    return out.command.v


def test_a_car_moving_across_ahead_caps_the_speed_before_it_overlaps(reference) -> None:  # noqa: ANN001
    """The ego (0.5 m left of the line, 5 m/s) behind a car 1.2 m ahead (CG to CG; its tail 0.62 m ahead of the
    ego's nose) at 3 m/s, 0.6 m to its right: the lanes overlap below 0.5 (0.31 + 0.31) + 0.25 / 2 = 0.435 m, so
    not now. Moving left at 1 m/s the car is within it by the ego's braking time 0.15 + (5 - 3) / 6.5 = 0.46 s
    (stage 5: -0.1 + 0.5 = 0.4 m), so the envelope caps the command: reacting 0.15 s and braking at 6.5 m/s²
    from v the ego closes (v - 3) 0.15 + (v - 3)² / 13 on the 0.62 - 0.3 = 0.32 m it may, v = 4.29 m/s (the 0.1 s
    stages sample the closest approach: within 0.05 m/s). Standing, moving away, or moving at 0.1 m/s (0.55 m
    off at stage 5) it does not; nor beside the ego (CG 0.5 m ahead: the nose past its tail)."""
    u = -0.15 * 6.5 + np.sqrt((0.15 * 6.5) ** 2 + 2.0 * 6.5 * 0.32)
    assert 3.0 + u == pytest.approx(4.286, abs=1e-3)
    assert _cap_behind_a_car_moving_across(reference, 1.0, 1.2) == pytest.approx(3.0 + u, abs=0.05)
    for rate in (0.0, -1.0, 0.1):
        assert _cap_behind_a_car_moving_across(reference, rate, 1.2) == 5.0
    assert _cap_behind_a_car_moving_across(reference, 1.0, 0.5) == 5.0


def test_passing_the_cap_brakes_no_harder_than_the_grip_left(reference) -> None:  # noqa: ANN001
    """The floor of the cap is the speed less what the grip left beside the lateral acceleration brakes over a
    stage: at 10 m/s on a straight 10 − a_x,max t_s (10 − 0.75 = 9.25 m/s with the preset's 0.85 μ g, μ = 0.9), at
    0.8 of the lateral limit 10 − 0.6 a_x,max t_s, at the limit and beyond 10 − 0.25 a_x,max t_s. A car on the line
    1.2 m ahead (CG to CG; its tail 0.62 m ahead of the ego's nose) at 3 m/s caps an ego at 10 m/s behind it below
    5 m/s: following, the command is that cap; passing it (on the left), the floor. Alongside (0.3 m ahead, CG to CG)
    the cap is not floored in a pass either."""
    rows = OpponentRows(reference, CAR, T_S, OvertakeSettings(profile_prediction=False))
    a_x, a_y = CAR.a_x_max, CAR.a_y_max
    assert a_x == pytest.approx(0.85 * 0.9 * 9.81, rel=1e-3)
    for r, share in ((0.0, 1.0), (0.8 * a_y / 10.0, 0.6), (a_y / 10.0, 0.25), (-2.0 * a_y / 10.0, 0.25)):
        obs = Observation(t=0.0, x=0.0, y=0.0, psi=0.0, vx=10.0, yaw_rate=r)
        assert rows.brake_floor(obs) == pytest.approx(10.0 - share * a_x * T_S, rel=1e-12)
    assert rows.brake_floor(Observation(t=0.0, x=0.0, y=0.0, psi=0.0, vx=0.5)) == 0.0
    s0 = 10.0
    P = _stage_params(reference, s0, 10.0)
    x0, X = _offset_states(reference, P, 0.0)
    x0 = np.append(x0, 10.0)
    obs = Observation(t=0.0, x=float(x0[0]), y=float(x0[1]), psi=0.0, vx=10.0)
    commands = {}
    for mode, ahead in (("follow", 1.2), ("left", 1.2), ("left", 0.3)):
        rows = OpponentRows(reference, CAR, T_S, OvertakeSettings(profile_prediction=False, speed_margin=100.0))
        rows.modes = {1: mode}
        assert rows.begin(obs, (_opponent(reference, s0 + CAR.rear_to_cg + ahead, 3.0),))
        rows.apply(P, x0, X)
        assert rows.modes == {1: mode}
        commands[mode, ahead] = rows.end(ControlOutput(command=Command(10.0, 0.0))).command.v
    assert commands["follow", 1.2] < 5.0
    assert commands["left", 1.2] == pytest.approx(10.0 - a_x * T_S, rel=1e-12)
    assert commands["left", 0.3] < 5.0


def test_the_follow_floor_brakes_within_the_grip_left_in_a_bend(reference) -> None:  # noqa: ANN001
    """On a straight the lowest follow speeds drop at brake_decel per stage (10 − 0.65 k m/s at 6.5 m/s² and
    t_s = 0.1 s); in a bend at the lateral limit (10² · 0.1 = 10 m/s² against a_y,max = 0.85 · 0.9 · 9.81 = 7.50)
    at a quarter of a_x,max (0.188 m/s per stage) while v² κ is at or above a_y,max, then at
    sqrt(1 − (v² κ / a_y,max)²) a_x,max; out of the bend at brake_decel again. Behind a car 1.2 m ahead the RVP
    speeds are the floor along the reference line's own curvature."""
    rows = OpponentRows(reference, CAR, T_S, OvertakeSettings(profile_prediction=False))
    a_x, a_y = CAR.a_x_max, CAR.a_y_max

    def brake_run(v0: float, kappa: np.ndarray) -> np.ndarray:
        return grip_brake_run(v0, kappa, a_x, a_y, 6.5, T_S)

    np.testing.assert_allclose(brake_run(10.0, np.zeros(N)), np.maximum(10.0 - 0.65 * np.arange(N), 0.0),
                               rtol=0, atol=1e-12)
    kappa = np.r_[np.full(12, 0.1), np.zeros(N - 12)]
    run = brake_run(10.0, kappa)
    v, want = 10.0, []
    for k in range(N):
        want.append(v)
        over = v * v * kappa[k] / a_y
        share = 0.25 if over >= 1.0 else max(np.sqrt(1.0 - over ** 2), 0.25)
        v = max(v - min(6.5, share * a_x) * T_S, 0.0)
    np.testing.assert_allclose(run, want, rtol=0, atol=1e-12)
    assert run[1] == pytest.approx(10.0 - 0.25 * a_x * T_S, abs=1e-12)  # 10 m/s in the bend: beyond the limit
    assert run[12] - run[13] == pytest.approx(0.65, abs=1e-12)  # out of the bend
    # v_k = 10 − 0.188 k is at or above sqrt(a_y,max / κ) = 8.663 m/s through k = 7 (8.687), so the quarter share
    # brakes the first eight stages; then the share grows, and still the bend sheds less than brake_decel would
    np.testing.assert_allclose(run[:9], 10.0 - 0.25 * a_x * T_S * np.arange(9), rtol=0, atol=1e-12)
    assert 0.25 * a_x * T_S * 4 < run[8] - run[12] < 0.65 * 4
    s0 = 10.0
    P = _stage_params(reference, s0, 10.0)
    x0, X = _offset_states(reference, P, 0.0)
    x0 = np.append(x0, 10.0)
    obs = Observation(t=0.0, x=float(x0[0]), y=float(x0[1]), psi=0.0, vx=10.0)
    rows.modes = {1: "follow"}
    assert rows.begin(obs, (_opponent(reference, s0 + CAR.rear_to_cg + 1.2, 3.0),))
    Q = rows.apply(P, x0, X)
    s_cg = P[STAGE.ref_s] + CAR.rear_to_cg
    floor = brake_run(10.0, rows._clock.at(rows._clock.kappa, s_cg))
    assert np.all(Q[STAGE.v_rvp] >= floor - 1e-12)
    np.testing.assert_allclose(Q[STAGE.v_rvp, :-1], floor[:-1], rtol=0, atol=1e-12)  # the car 1.2 m ahead: it binds
    assert floor[1] == pytest.approx(10.0 - 0.25 * a_x * T_S, abs=1e-12)  # the stages are in a bend at the limit


def _beside_the_lane(reference, v_cmd: float) -> tuple[OpponentRows, np.ndarray, np.ndarray]:  # noqa: ANN001
    """The rows, the stage parameters and their result for an ego 0.6 m left of the line (out of the lane of a car
    on the line: 0.6 > 0.435 m) whose last command is ``v_cmd`` [m/s], its stages at 5 m/s, behind a car 1.2 m ahead
    (CG to CG) at 3 m/s that it does not pass (``speed_margin`` out of reach); the oval's bend ahead is a hairpin,
    and ``return_gap`` 0 keeps the rows to the overlapping stages."""
    cfg = OvertakeSettings(profile_prediction=False, speed_margin=10.0, return_gap=0.0)
    rows = OpponentRows(reference, CAR, T_S, cfg)
    s0 = 10.0
    P = _stage_params(reference, s0, 5.0)
    x0, X = _offset_states(reference, P, 0.6)
    x0 = np.append(x0, v_cmd)
    assert rows.begin(Observation(t=0.0, x=float(x0[0]), y=float(x0[1]), psi=0.0, vx=v_cmd),
                      (_opponent(reference, s0 + CAR.rear_to_cg + 1.2, 3.0),))
    return rows, P, rows.apply(P, x0, X)


def test_too_fast_to_get_in_behind_a_car_the_ego_keeps_its_side(reference) -> None:  # noqa: ANN001
    """Beside the lane of a car it follows, the ego turns in behind it only at a speed from which it can brake
    behind it: here the envelope speed of the 0.62 - 0.3 = 0.32 m it may close, 4.29 m/s (the continuous value; the
    0.1 s stages give 4.31, see the test of the car moving across). At 5 m/s it keeps its side instead: the left
    row at the stages where the CGs are within the reach is raised to the car's offset plus the half widths and the
    clearance (0.31 + 0.25 = 0.56 m), the RVP speeds drop to the follow speeds, and the pass is marked as given up
    (backing). At 4.2 m/s it follows, the rows untouched."""
    rows, P, Q = _beside_the_lane(reference, 5.0)
    assert rows.modes == {1: "left"} and rows.backing == {1}
    k = np.arange(N)
    rel = (10.0 + 5.0 * T_S * k + CAR.rear_to_cg) - (10.0 + CAR.rear_to_cg + 1.2 + 3.0 * T_S * k)
    over = np.abs(rel) < CAR.car_length + rows.settings.gap
    assert over.any()
    np.testing.assert_allclose(Q[STAGE.bound_lo, over], CAR.car_width + rows.settings.clearance, atol=1e-6)
    np.testing.assert_array_equal(Q[STAGE.bound_lo, ~over], P[STAGE.bound_lo, ~over])
    assert np.all(Q[STAGE.v_rvp] <= P[STAGE.v_rvp]) and Q[STAGE.v_rvp, -1] < P[STAGE.v_rvp, -1]
    rows, P, Q = _beside_the_lane(reference, 4.2)
    assert rows.modes == {1: "follow"} and not rows.backing
    np.testing.assert_array_equal(Q[STAGE.bound_lo], P[STAGE.bound_lo])


def test_a_plan_that_stops_progressing_is_stalled(reference) -> None:  # noqa: ANN001
    """A plan progressing at the profile's speed is not stalled; one whose last third gains less than a tenth
    of what the profile's speed would give (here none) is."""
    rows = OpponentRows(reference, CAR, T_S)
    v = float(reference.speed(10.0))
    X = np.zeros((4, N + 1))
    X[3] = 10.0 + v * T_S * np.arange(N + 1)
    assert not rows.stalled(X)
    X[3, 2 * (N + 1) // 3:] = X[3, 2 * (N + 1) // 3]
    assert rows.stalled(X)


def _straight(reference, length: float = 15.0, kappa: float = 0.1) -> float:  # noqa: ANN001
    """An arc length [m] of ``reference`` followed by ``length`` [m] of line with |curvature| < ``kappa`` [1/m]."""
    s = np.arange(0.0, reference.curve.length, 0.25)
    flat = np.abs(np.interp(s, reference.s, reference.kappa)) < kappa
    run = int(length / 0.25)
    for i in range(s.size):
        if np.take(flat, np.arange(i, i + run), mode="wrap").all():
            return float(s[i])
    raise AssertionError("no straight")


def _decide(rows: OpponentRows, s0: float, room_left: float, v_free: float, v_opp: float = 3.0,
            m: int = 31) -> str:
    """The mode for an opponent on the line 2 m ahead of the ego's CG at ``s0``, the ego's free run at ``v_free``,
    the opponent at ``v_opp``, with ``room_left`` of room on its left in the stages of ``P`` (the right closed)."""
    cfg, side = rows.settings, CAR.car_width + rows.settings.clearance
    P = np.zeros((len(STAGE), N))
    P[STAGE.ref_s] = s0 - CAR.rear_to_cg + v_free * T_S * np.arange(N)
    P[STAGE.v_rvp] = v_free
    P[STAGE.bound_hi] = side + room_left
    P[STAGE.bound_lo] = -side + 0.01  # the right closed
    opp = Predicted(car=1, s=s0 + 2.0, d=0.0, v=v_opp, length=CAR.car_length, width=CAR.car_width)
    s_opp, s_free = predict_progress(opp.s, v_opp, T_S, m), predict_progress(s0, v_free, T_S, m)
    over = overlap_stages(s_opp[:N], s_free[:N], CAR.car_length + cfg.gap)
    return rows.decide(opp, P, over, 0.0, s_opp, s_free)


def test_decision_start_and_abort() -> None:
    """On a straight of four_corners, a pass starts when the free run gets past within the pass time (2 m and the
    reach of 0.98 m in 1 s at 6 vs 3 m/s), not when it does not (3.5 vs 3 m/s: 0.75 m in 1.5 s); once started it
    goes on while the side's room in the stages stays above -abort_room; below it, it ends in follow unless a new
    pass can start."""
    cfg = OvertakeSettings(abort_room=0.2, speed_margin=0.3, pass_time=1.5, max_curvature=0.05)
    reference = make_setup(load_track("four_corners"), "vtapp").reference
    rows = OpponentRows(reference, CAR, T_S, cfg)
    s0 = _straight(reference, length=10.0, kappa=0.05)
    assert _decide(rows, s0, 0.5, v_free=3.5) == "follow"
    mode = _decide(rows, s0, 0.5, v_free=6.0)
    assert mode in ("left", "right")
    rows.modes = {1: "left"}
    assert _decide(rows, s0, -0.15, v_free=6.0) == "left"  # within the abort room
    assert _decide(rows, s0, -0.25, v_free=3.5) == "follow"  # closed, and no new pass to start


def test_no_pass_starts_on_the_outside_of_a_bend_it_would_not_be_past_by() -> None:
    """A pass on the outside of the first bend ahead (every bend counts as a fast one here) starts only when the
    free run is past the car by the reach before it gets to the bend: with the bend 10 m ahead of the ego's CG, at
    6 vs 3 m/s the free run is past (2 m and the reach of 0.98 m in 1 s, 6 m) before it; with the bend 3 m ahead it
    is not, and the ego follows, since the pass would be given up at the bend (the rule of the abort).

    The bend of ``four_corners`` turns left, and the right of its line before it has 0.46 m: a narrow car (0.1 m) at
    0.1 m left of the line, no clearance, leaves 0.2 m there; the left is out of the lateral reach of the ego, 0.5 m
    right of the line (0.805 m to move against 1.5 m/s over the 0.4 s to the first overlap)."""
    cfg = OvertakeSettings(speed_margin=0.3, pass_time=2.0, max_curvature=0.05, hairpin_curvature=100.0,
                           clearance=0.0)
    reference = make_setup(load_track("four_corners"), "vtapp").reference
    rows = OpponentRows(reference, CAR, T_S, cfg)
    s = _straight(reference, length=10.0, kappa=cfg.max_curvature) + np.arange(0.0, 30.0, 0.05)
    kappa = np.interp(s, reference.s, reference.kappa)
    first = int(np.argmax(np.abs(kappa) > cfg.max_curvature))
    s_bend = float(s[first])
    assert s_bend - s[0] >= 10.0 and kappa[first] > 0.0
    for ahead, expected in ((10.0, "right"), (3.0, "follow")):
        s0 = s_bend - ahead
        P = np.zeros((len(STAGE), N))
        P[STAGE.ref_s] = s0 - CAR.rear_to_cg + 6.0 * T_S * np.arange(N)
        P[STAGE.v_rvp] = 6.0
        P[STAGE.bound_lo], P[STAGE.bound_hi] = -2.0, 2.0
        opp = Predicted(car=1, s=s0 + 2.0, d=0.1, v=3.0, length=CAR.car_length, width=0.1)
        s_opp, s_free = predict_progress(opp.s, 3.0, T_S, 31), predict_progress(s0, 6.0, T_S, 31)
        over = overlap_stages(s_opp[:N], s_free[:N], 0.5 * (CAR.car_length + opp.length) + cfg.gap)
        rows.reset()
        assert rows.decide(opp, P, over, -0.5, s_opp, s_free) == expected, ahead


@pytest.mark.parametrize("return_gap", [0.0, 1.0])
def test_in_a_hairpin_the_rows_stay_until_the_ego_leads_by_the_return_gap(return_gap: float) -> None:
    """Passing on the left in a hairpin of ``four_corners`` (curvature above 0.25 1/m along the 2.5 m of stages), the
    ego's CG 0.5 m ahead of the car's and gaining 0.05 m per stage (1 against 0.5 m/s): the cars overlap (CGs within
    the reach, half lengths and ``gap``, 0.98 m) at stages 0-9, where the row is at d_o + w + clearance; with
    ``return_gap`` 1.0 m it stays at every stage (within 1.98 m), the pass going on. On a straight of ``oval`` the
    return gap changes nothing."""
    reach = CAR.car_length + OvertakeSettings().gap
    k = np.arange(N)
    for track in ("four_corners", "oval"):
        reference = make_setup(load_track(track), "vtapp").reference
        s = np.arange(0.0, reference.curve.length, 0.05)
        kappa = np.abs(np.interp(s, reference.s, reference.kappa))
        bent = kappa > 0.25 if track == "four_corners" else kappa < 0.05
        run = int(3.0 / 0.05)
        i = next(j for j in range(s.size - run) if bent[j: j + run].all())
        cfg = OvertakeSettings(profile_prediction=False, return_gap=return_gap)
        rows = OpponentRows(reference, CAR, T_S, cfg)
        s0 = float(s[i])
        P = _stage_params(reference, s0, 1.0)
        x0, X = _offset_states(reference, P, 0.6)
        rows.modes = {1: "left"}
        obs = Observation(t=0.0, x=float(x0[0]), y=float(x0[1]), psi=0.0, vx=1.0)
        assert rows.begin(obs, (_opponent(reference, s0 + CAR.rear_to_cg - 0.5, 0.5),))
        Q = rows.apply(P, x0, X)
        assert rows.modes == {1: "left"}
        lead = 0.5 + 0.05 * k
        rows_at = lead < reach + (return_gap if track == "four_corners" else 0.0)
        assert (lead < reach)[:10].all() and not (lead < reach)[10:].any()
        np.testing.assert_allclose(Q[STAGE.bound_lo, rows_at], CAR.car_width + cfg.clearance, atol=1e-6)
        np.testing.assert_array_equal(Q[STAGE.bound_lo, ~rows_at], P[STAGE.bound_lo, ~rows_at])


def test_envelope_speed() -> None:
    """The speed whose reaction-then-braking run just reaches the gap: at a constant gap g far out, the stopping
    distance v τ + v² / 2b = g (b = 5 m/s², τ = 0.2 s, g = 10 m: v = -1 + sqrt(1 + 100)); a negative gap gives 0."""
    gaps = np.full(40, 10.0)
    assert envelope_speed(gaps, 0.1, 5.0, 0.2) == pytest.approx(-1.0 + np.sqrt(1.0 + 100.0), rel=1e-12)
    assert envelope_speed(np.array([0.0, -0.1, 5.0]), 0.1, 5.0, 0.2) == 0.0
    # a gap that grows as fast as the car drives allows any speed that keeps it (here 5 m + 4 m/s · t)
    growing = 5.0 + 4.0 * 0.1 * np.arange(40)
    assert envelope_speed(growing, 0.1, 5.0, 0.2) > 4.0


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
def test_behind_a_085_vtapp_the_planner_races_without_contact() -> None:
    """Behind VTAPP at 0.85 pace, 1 s ahead on four_corners, the planner races 3 laps of the leader with no contact
    and no failure (following until it passes)."""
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
