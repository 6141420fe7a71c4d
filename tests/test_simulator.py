"""Tests of the dynamic single-track simulator."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import quad

from vpbo._config import from_mapping
from vpbo.control import Command
from vpbo.errors import ConfigError
from vpbo.sim import CarState, SimConfig, Simulator, StepResult, dynamic_rhs, scaled_vehicle
from vpbo.sim.simulator import _TrackIndex
from vpbo.track import Track, load_track
from vpbo.vehicle import G, VehicleParams

VP = VehicleParams()
PERIOD = 0.05


def drive(sim: Simulator, commands: list[tuple[float, float]], period: float = PERIOD
          ) -> tuple[list[CarState], StepResult | None]:
    """Step through ``commands``; returns the states and the event step, if any."""
    states = []
    for v, delta in commands:
        res = sim.step(Command(v, delta), period)
        states.append(res.state)
        if res.event is not None:
            return states, res
    return states, None


def follow_centerline(sim: Simulator, track: Track, speed: float, t_end: float
                      ) -> tuple[list[CarState], StepResult | None]:
    """Pure pursuit of the centerline, 1 m look-ahead from the rear axle."""
    vp = sim.vehicle
    states = []
    for _ in range(round(t_end / PERIOD)):
        st = sim.state
        s = sim.track_s
        assert s is not None
        gx, gy = (float(a) for a in track.centerline.position(s + 1.0))
        rx, ry = st.rear_axle_position(vp.l_r)
        alpha = math.atan2(gy - ry, gx - rx) - st.psi
        delta = math.atan2(2.0 * vp.wheelbase * math.sin(alpha), math.hypot(gx - rx, gy - ry))
        res = sim.step(Command(speed, delta), PERIOD)
        states.append(res.state)
        if res.event is not None:
            return states, res
    return states, None


# ---------------------------------------------------------------- basics
def test_standing_still_stays_still() -> None:
    sim = Simulator(VP)
    states, ev = drive(sim, [(0.0, 0.0)] * 100)
    assert ev is None
    assert states[-1].t == pytest.approx(5.0)
    assert np.all(states[-1].as_array() == 0.0)


def test_standing_still_with_steering_only_turns_the_wheels() -> None:
    sim = Simulator(VP)
    states, ev = drive(sim, [(0.0, 0.3)] * 40)
    assert ev is None
    a = states[-1].as_array()
    assert np.all(a[:6] == 0.0)
    assert a[6] == pytest.approx(0.3, abs=1e-3)


def test_straight_line_reaches_and_holds_speed() -> None:
    v_cmd, v_probe = 5.0, 4.0
    sim = Simulator(VP)
    states, ev = drive(sim, [(v_cmd, 0.0)] * 400, period=0.01)
    assert ev is None
    t = np.array([s.t for s in states])
    vx = np.array([s.vx for s in states])
    # Until about 4.3 m/s the servo asks for more than the drive limit, so the
    # time to 4 m/s is the integral of dv / (min(drive limit, mu g) - drag v^2 / m).
    kd = VP.drag / VP.mass

    def accel(v: float) -> float:
        return min(float(VP.drive_accel_limit(v)), VP.mu * G) - kd * v * v

    assert (v_cmd - v_probe) / VP.speed_time_constant > accel(v_probe)
    t_expected, _ = quad(lambda v: 1.0 / accel(v), 0.0, v_probe, points=[0.3])
    k = int(np.argmax(vx >= v_probe))
    t_cross = t[k - 1] + (v_probe - vx[k - 1]) / (vx[k] - vx[k - 1]) * (t[k] - t[k - 1])
    assert t_cross == pytest.approx(t_expected, rel=0.01)
    # Held speed: the proportional servo balances drag, (v_cmd - v) / T_v = kd v^2.
    tau = VP.speed_time_constant
    v_hold = (-1.0 + math.sqrt(1.0 + 4.0 * tau * kd * v_cmd)) / (2.0 * tau * kd)
    assert v_cmd - v_hold < 0.01
    assert states[-1].vx == pytest.approx(v_hold, abs=1e-6)
    assert all(s.y == 0.0 and s.vy == 0.0 and s.r == 0.0 for s in states)
    assert states[-1].x == pytest.approx(sum(0.01 * s.vx for s in states), abs=0.05)


def test_speed_command_is_clipped() -> None:
    sim = Simulator(VP)
    sim.reset(0.0, 0.0, 0.0, 2.0)
    states, _ = drive(sim, [(-3.0, 0.0)] * 40)
    assert states[-1].vx == pytest.approx(0.0, abs=1e-6)
    assert min(s.vx for s in states) > -1e-9


def test_mirror_symmetry() -> None:
    cmds = [(1.0 + 0.2 * k, 0.25 * math.sin(0.15 * k)) for k in range(100)]
    left, _ = drive(Simulator(VP), cmds)
    right, _ = drive(Simulator(VP), [(v, -d) for v, d in cmds])
    a, b = left[-1].as_array(), right[-1].as_array()
    assert abs(a[1]) > 1.0
    mirror = np.array([1.0, -1.0, -1.0, 1.0, -1.0, -1.0, -1.0])
    assert np.max(np.abs(a - mirror * b)) < 1e-9


def test_step_splits_any_duration_and_keeps_time() -> None:
    sim = Simulator(VP)
    for _ in range(30):
        sim.step(Command(2.0, 0.1), 0.033)
    assert sim.state.t == pytest.approx(0.99, abs=1e-12)


# ---------------------------------------------------------------- turning
@pytest.mark.parametrize("speed", [0.25, 0.5])
@pytest.mark.parametrize("delta", [0.15, 0.35])
def test_low_speed_turning_radius_is_kinematic(speed: float, delta: float) -> None:
    sim = Simulator(VP)
    sim.reset(0.0, 0.0, 0.0, speed)
    states, ev = drive(sim, [(speed, delta)] * 200)
    assert ev is None
    st = states[-1]
    # rear-axle speed over yaw rate is the rear-axle radius, L / tan(delta) kinematically
    r_rear = math.hypot(st.vx, st.vy - VP.l_r * st.r) / abs(st.r)
    assert r_rear == pytest.approx(VP.wheelbase / math.tan(delta), rel=0.02)
    # the same from the path: fit a circle to the rear-axle positions
    pts = np.array([s.rear_axle_position(VP.l_r) for s in states[100:]])
    a = np.column_stack([2.0 * pts, np.ones(len(pts))])
    cx, cy, c = np.linalg.lstsq(a, np.sum(pts**2, axis=1), rcond=None)[0]
    assert math.sqrt(c + cx * cx + cy * cy) == pytest.approx(r_rear, rel=0.005)


def _constant_steer_ramp(vp: VehicleParams, delta: float, v0: float, v1: float, rate: float
                         ) -> np.ndarray:
    """Constant steering, slowly rising speed; rows of (speed, yaw rate, a_y)."""
    sim = Simulator(vp)
    sim.reset(0.0, 0.0, 0.0, v0)
    drive(sim, [(v0, delta)] * 40)
    rows = []
    n = round((v1 - v0) / rate / PERIOD)
    for k in range(n):
        res = sim.step(Command(v0 + rate * PERIOD * k, delta), PERIOD)
        assert res.event is None, res.event
        st = res.state
        rows.append((st.speed, st.r, st.speed * st.r))
    return np.array(rows)


def test_lateral_acceleration_saturates_near_the_tyre_peak() -> None:
    rows = _constant_steer_ramp(VP, 0.25, 1.0, 12.0, 0.1)
    ay = rows[:, 2]
    peak = VP.mu * min(VP.d_f, VP.d_r) * G
    # The sum of both axles' forces never exceeds mu d m g.
    assert np.max(ay) <= peak * (1.0 + 1e-9)
    # The front tyre peaks at about 0.42 rad of slip, close to steer_max, and
    # at 0.25 rad of steering cos(delta) and the drive force against the
    # front tyre's drag cost some more: the plateau sits at 0.85-1.0 of the peak.
    assert 0.85 * peak <= np.max(ay) <= peak
    # Saturated: the speed still rises by half, a_y changes by less than 3 %.
    k = int(np.argmax(ay))
    assert rows[-1, 0] > 1.5 * rows[k, 0]
    assert abs(ay[-1] - ay[k]) < 0.03 * peak


def _excess_steer_slope(vp: VehicleParams, delta: float) -> float:
    """Slope of (delta - kinematic steer for the measured radius) against a_y."""
    rows = _constant_steer_ramp(vp, delta, 2.0, 6.0, 0.2)
    speed, r, ay = rows.T
    radius_cg = speed / r
    kinematic = np.arctan(vp.wheelbase / np.sqrt(radius_cg**2 - vp.l_r**2))
    sel = (ay > 0.5) & (ay < 2.0)
    assert np.count_nonzero(sel) > 50
    return float(np.polyfit(ay[sel], delta - kinematic[sel], 1)[0])


def _expected_gradient(vp: VehicleParams) -> float:
    fz_f = vp.mass * G * vp.l_r / vp.wheelbase
    fz_r = vp.mass * G * vp.l_f / vp.wheelbase
    c_f = vp.b_f * vp.c_f * vp.mu * vp.d_f * fz_f
    c_r = vp.b_r * vp.c_r * vp.mu * vp.d_r * fz_r
    return vp.mass / vp.wheelbase * (vp.l_r / c_f - vp.l_f / c_r)


def test_understeer_gradient_sign_and_size() -> None:
    k_expected = _expected_gradient(VP)
    assert k_expected > 0.0  # C_f = 135 N/rad < C_r = 209 N/rad, equal axle loads
    slope = _excess_steer_slope(VP, 0.06)
    assert slope > 0.0
    # The Magic Formula softens with slip, so the measured slope is a little above K.
    assert slope == pytest.approx(k_expected, rel=0.3)


def test_swapped_tyres_oversteer() -> None:
    vp = dataclasses.replace(VP, b_f=VP.b_r, c_f=VP.c_r, e_f=VP.e_r,
                             b_r=VP.b_f, c_r=VP.c_f, e_r=VP.e_f)
    k_expected = _expected_gradient(vp)
    assert k_expected < 0.0
    slope = _excess_steer_slope(vp, 0.03)
    assert slope < 0.0
    assert slope == pytest.approx(k_expected, rel=0.3)


# ---------------------------------------------------------------- numerics
def _manoeuvre(dt: float) -> np.ndarray:
    sim = Simulator(VP, config=SimConfig(dt=dt))
    sim.reset(0.0, 0.0, 0.0, 1.0)
    cmds = [(1.0 + 0.08 * k, 0.2 * math.sin(2.0 * math.pi * k * PERIOD)) for k in range(100)]
    states, ev = drive(sim, cmds)
    assert ev is None
    assert states[-1].t == pytest.approx(5.0)
    return states[-1].as_array()


def test_rk4_converges() -> None:
    a, b, c = _manoeuvre(0.01), _manoeuvre(0.005), _manoeuvre(0.0025)
    assert math.hypot(*(a[:2] - b[:2])) < 0.01
    assert math.hypot(*(b[:2] - c[:2])) < math.hypot(*(a[:2] - b[:2]))


def test_substep_respects_rk4_stability() -> None:
    assert Simulator(VP).substep == 0.01
    stiff = Simulator(VP, config=SimConfig(stiffness_scale=2.0, inertia_scale=0.5))
    assert stiff.substep < 0.006
    sim = stiff
    sim.reset(0.0, 0.0, 0.0, 0.0)
    states, ev = drive(sim, [(3.0, 0.3 * math.sin(0.2 * k)) for k in range(100)])
    assert ev is None and np.all(np.isfinite(states[-1].as_array()))


def test_friction_ellipse_bounds_the_acceleration() -> None:
    rng = np.random.default_rng(7)
    n = 400
    state = np.column_stack([
        np.zeros((n, 2)), rng.uniform(-3, 3, n), rng.uniform(1.0, 12.0, n),
        rng.uniform(-2.0, 2.0, n), rng.uniform(-4.0, 4.0, n), rng.uniform(-0.42, 0.42, n),
    ])
    cmd = np.column_stack([rng.uniform(0.0, 15.0, n), rng.uniform(-0.42, 0.42, n)])
    d = dynamic_rhs(state, cmd, VP)
    assert d.shape == (n, 7)
    vx, vy, r = state[:, 3], state[:, 4], state[:, 5]
    ax = d[:, 3] - vy * r + VP.drag / VP.mass * vx * np.abs(vx)
    ay = d[:, 4] + vx * r
    assert np.all(np.hypot(ax, ay) <= VP.mu * G * (1.0 + 1e-9))
    # broadcasting over a leading axis, and kinematic positions
    one = dynamic_rhs(state[:3].reshape(3, 1, 7), cmd[0], VP)
    assert one.shape == (3, 1, 7)
    c, s = np.cos(state[:, 2]), np.sin(state[:, 2])
    assert np.allclose(d[:, 0], vx * c - vy * s) and np.allclose(d[:, 1], vx * s + vy * c)
    assert np.allclose(d[:, 2], r)


def test_dynamic_rhs_at_rest_is_zero() -> None:
    assert np.all(dynamic_rhs(np.zeros(7), np.zeros(2), VP) == 0.0)
    with pytest.raises(ConfigError):
        dynamic_rhs(np.zeros(6), np.zeros(2), VP)


# ---------------------------------------------------------------- actuators
def _steer_response(latency: float) -> np.ndarray:
    sim = Simulator(VP, config=SimConfig(latency=latency))
    sim.reset(0.0, 0.0, 0.0, 2.0)
    states, _ = drive(sim, [(2.0, 0.0)] * 20 + [(2.0, 0.3)] * 30, period=0.05)
    return np.array([s.delta for s in states])


def test_latency_delays_a_step_command() -> None:
    prompt = _steer_response(0.0)
    late = _steer_response(0.1)
    assert np.all(prompt[:20] == 0.0) and prompt[20] > 0.0
    assert np.all(late[:22] == 0.0) and late[22] > 0.0
    assert np.max(np.abs(late[22:] - prompt[20:-2])) < 1e-12


def test_steering_servo_lag_and_rate_limit() -> None:
    sim = Simulator(VP)
    sim.reset(0.0, 0.0, 0.0, 1.0)
    states, _ = drive(sim, [(1.0, 0.1)] * 10, period=0.01)
    d = np.array([s.delta for s in states])
    # first order, 0.15 s lag, rate 0.1 / 0.15 < 3.2 rad/s: 0.1 (1 - exp(-t / 0.15))
    t = np.arange(1, 11) * 0.01
    assert np.allclose(d, 0.1 * (1.0 - np.exp(-t / 0.15)), rtol=1e-6)
    sim.reset(0.0, 0.0, 0.0, 1.0)
    drive(sim, [(1.0, -5.0)] * 40)
    d0 = sim.state.delta
    assert d0 == pytest.approx(-VP.steer_max, abs=1e-5)
    states, _ = drive(sim, [(1.0, 5.0)] * 10, period=0.01)
    d = np.array([s.delta for s in states])
    # clipped to steer_max, then rate-limited while (0.4189 - delta) / 0.15 > 3.2 rad/s
    assert np.allclose(d - d0, 3.2 * t, rtol=1e-9)
    sim.reset(0.0, 0.0, 0.0, 1.0)
    states, _ = drive(sim, [(1.0, 5.0)] * 200)
    assert max(s.delta for s in states) <= VP.steer_max


# ---------------------------------------------------------------- events
def test_off_track_fires_when_driving_straight_off() -> None:
    track = load_track("four_corners")
    coarse = Simulator(VP, track)
    coarse.reset_on_track(0.0, 0.0, 8.0)
    states, ev = drive(coarse, [(8.0, 0.0)] * 200)
    assert ev is not None and ev.event is not None
    assert ev.event.kind == "off_track"
    st = ev.state
    assert not track.footprint_inside(st.x, st.y, st.psi, VP.length, VP.width)
    assert track.footprint_inside(states[0].x, states[0].y, states[0].psi, VP.length, VP.width)
    # Caught within one check distance (0.25 m) and a sub-step of the true exit.
    fine = Simulator(VP, track, SimConfig(track_check_distance=0.005))
    fine.reset_on_track(0.0, 0.0, 8.0)
    _, ev_fine = drive(fine, [(8.0, 0.0)] * 200)
    assert ev_fine is not None and ev_fine.event is not None
    lag = ev.event.t - ev_fine.event.t
    assert 0.0 <= lag <= 0.25 / 8.0 + 0.01 + 1e-9
    assert "off track" in ev.event.message and f"t={ev.event.t:.3f}" in ev.event.message


def test_clean_slow_lap_stays_quiet() -> None:
    track = load_track("four_corners")
    sim = Simulator(VP, track)
    sim.reset_on_track(0.0, 0.0, 0.0)
    states, ev = follow_centerline(sim, track, 2.0, track.length / 2.0 + 3.0)
    assert ev is None
    travelled = sum(s.speed * PERIOD for s in states)
    assert travelled > track.length
    assert max(abs(s.slip_angle) for s in states) < 0.3


def test_spin_fires_on_a_violent_flick_on_low_grip() -> None:
    sim = Simulator(VP, config=SimConfig(mu_scale=0.5))
    sim.reset(0.0, 0.0, 0.0, 7.0)
    states, ev = drive(sim, [(7.0, 0.4)] * 12 + [(7.0, -0.4)] * 40)
    assert ev is not None and ev.event is not None
    assert ev.event.kind == "spin"
    assert ev.event.t < 2.6
    assert "spin" in ev.event.message
    # the same flick at full grip and moderate speed is survived
    calm = Simulator(VP)
    calm.reset(0.0, 0.0, 0.0, 3.0)
    _, ev2 = drive(calm, [(3.0, 0.4)] * 12 + [(3.0, -0.4)] * 40)
    assert ev2 is None


def test_spin_fires_on_body_slip() -> None:
    sim = Simulator(VP, config=SimConfig(spin_yaw_factor=1e6))
    sim.reset(0.0, 0.0, 0.0, 0.0)
    sim._x = (0.0, 0.0, 0.0, 3.0, 2.5, 0.0, 0.0)  # sliding sideways
    res = sim.step(Command(3.0, 0.0), PERIOD)
    assert res.event is not None and res.event.kind == "spin"
    assert "body slip" in res.event.message
    assert res.event.t == pytest.approx(0.01)


def test_non_finite_state_is_reported() -> None:
    sim = Simulator(VP)
    sim.reset(0.0, 0.0, 0.0, 1e200)
    res = sim.step(Command(1.0, 0.0), PERIOD)
    assert res.event is not None and res.event.kind == "non_finite"
    assert np.all(np.isfinite(res.state.as_array()))


@pytest.mark.parametrize(
    "cmd",
    [Command(float("nan"), 0.0), Command(1.0, float("inf")), Command(float("-inf"), 0.0)],
)
def test_non_finite_command_raises(cmd: Command) -> None:
    sim = Simulator(VP)
    with pytest.raises(ConfigError, match="finite"):
        sim.step(cmd, PERIOD)


def test_bad_step_and_reset_arguments() -> None:
    sim = Simulator(VP)
    for duration in (0.0, -0.1, float("nan")):
        with pytest.raises(ConfigError):
            sim.step(Command(1.0, 0.0), duration)
    with pytest.raises(ConfigError):
        sim.reset(float("nan"), 0.0, 0.0)
    with pytest.raises(ConfigError):
        sim.reset(0.0, 0.0, 0.0, -1.0)
    with pytest.raises(ConfigError, match="track"):
        sim.reset_on_track(1.0)


# ---------------------------------------------------------------- track helpers
def test_reset_on_track_follows_the_frenet_frame() -> None:
    track = load_track("four_corners")
    sim = Simulator(VP, track)
    st = sim.reset_on_track(20.0, 0.3, 1.5)
    s, d = track.project(np.array([st.x, st.y]))
    assert float(s) == pytest.approx(20.0, abs=1e-6)
    assert float(d) == pytest.approx(0.3, abs=1e-6)
    heading = float(track.centerline.heading(20.0))
    assert math.cos(st.psi - heading) == pytest.approx(1.0, abs=1e-12)
    assert st.vx == 1.5 and sim.track_s == pytest.approx(20.0, abs=1e-6)


@pytest.mark.parametrize("name", ["four_corners", "technical"])
def test_track_shortcut_is_conservative(name: str) -> None:
    track = load_track(name)
    index = _TrackIndex(track, VP.length, VP.width)
    rng = np.random.default_rng(11)
    n = 250
    s = rng.uniform(0.0, track.length, n)
    checked = 0
    for si, frac, dpsi in zip(s, rng.uniform(-1.0, 1.0, n), rng.uniform(-0.8, 0.8, n),
                              strict=True):
        w = float(track.width_left(si) if frac > 0 else track.width_right(si))
        d = frac * w
        x, y = (float(a) for a in track.centerline.to_cartesian(si, d))
        psi = float(track.centerline.heading(si)) + dpsi
        seg, s_loc, d_loc = index.locate(x, y, index.index_of(si + rng.uniform(-0.3, 0.3)))
        s_ref, d_ref = track.project(np.array([x, y]), s_hint=si)
        assert abs((s_loc - float(s_ref) + track.length / 2) % track.length
                   - track.length / 2) < 0.05
        assert d_loc == pytest.approx(float(d_ref), abs=0.005)
        if index.surely_inside(seg, d_loc, psi):
            checked += 1
            assert track.footprint_inside(x, y, psi, VP.length, VP.width, s_hint=s_loc)
    assert checked > 30


# ---------------------------------------------------------------- config, noise, mismatch
def test_sim_config_validation() -> None:
    with pytest.raises(ConfigError, match="dt"):
        SimConfig(dt=0.0)
    with pytest.raises(ConfigError, match="latency"):
        SimConfig(latency=-0.1)
    with pytest.raises(ConfigError, match="blend"):
        SimConfig(blend_speed_low=1.0, blend_speed_high=0.5)
    with pytest.raises(ConfigError, match="unknown key 'dtt'"):
        from_mapping(SimConfig, {"dtt": 0.01}, "sim.yaml")
    cfg = from_mapping(SimConfig, {"latency": 0.02, "mu_scale": 0.8}, "sim.yaml")
    assert cfg.latency == 0.02 and cfg.mu_scale == 0.8
    assert SimConfig.from_mapping({"latency": 0.02, "mu_scale": 0.8}, "sim.yaml") == cfg
    with pytest.raises(ConfigError, match=r"^sim.yaml: dt: must be positive"):
        SimConfig.from_mapping({"dt": -0.01}, "sim.yaml")
    with pytest.raises(ConfigError, match=r"^sim.yaml: seed: expected an integer"):
        SimConfig.from_mapping({"seed": 1.5}, "sim.yaml")


def test_observation_noise_is_seeded() -> None:
    cfg = SimConfig(noise_pos=0.05, noise_yaw=0.01, noise_speed=0.1, seed=4)
    sim = Simulator(VP, config=cfg)
    sim.reset(1.0, 2.0, 0.5, 3.0)
    obs = np.array([[o.x, o.y, o.psi, o.vx] for o in (sim.observe() for _ in range(2000))])
    assert np.allclose(obs.mean(axis=0), [1.0, 2.0, 0.5, 3.0], atol=0.01)
    assert np.allclose(obs.std(axis=0), [0.05, 0.05, 0.01, 0.1], rtol=0.1)
    sim.reset(1.0, 2.0, 0.5, 3.0)
    again = sim.observe()
    assert (again.x, again.psi) == (obs[0, 0], obs[0, 2])
    quiet = Simulator(VP)
    quiet.reset(1.0, 2.0, 0.5, 3.0)
    o = quiet.observe()
    assert (o.t, o.x, o.y, o.psi, o.vx, o.vy, o.yaw_rate, o.delta) == (
        0.0, 1.0, 2.0, 0.5, 3.0, 0.0, 0.0, 0.0)


def test_mismatch_scaling() -> None:
    cfg = SimConfig(mu_scale=0.8, mass_scale=2.0, inertia_scale=1.5, stiffness_scale=0.9)
    eff = Simulator(VP, config=cfg).effective_vehicle
    assert eff == scaled_vehicle(VP, cfg)
    assert eff.mu == pytest.approx(0.72) and eff.mass == pytest.approx(7.4)
    assert eff.inertia_z == pytest.approx(0.0825) and eff.b_f == pytest.approx(4.95)
    assert eff.b_r == pytest.approx(7.2)
    # the motor's force is that of the nominal car: half the acceleration
    heavy = Simulator(VP, config=SimConfig(mass_scale=2.0))
    light = Simulator(VP)
    for sim in (heavy, light):
        sim.reset(0.0, 0.0, 0.0, 2.0)
        sim.step(Command(6.0, 0.0), 0.01)
    a_heavy = (heavy.state.vx - 2.0) / 0.01
    a_light = (light.state.vx - 2.0) / 0.01
    assert a_heavy == pytest.approx(0.5 * a_light, rel=0.02)
    # lower grip, lower plateau
    low = _constant_steer_ramp(dataclasses.replace(VP, mu=VP.mu * 0.6), 0.25, 1.0, 8.0, 0.2)
    assert np.max(low[:, 2]) <= 0.6 * VP.mu * G * (1 + 1e-9)
