"""Simulator (vpbo.sim.simulator, vpbo.sim.config): stepping, latency, events, resets, settings, noise."""


from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from helpers_sim import PERIOD, VP, drive, follow_centerline
from vpbo._config import from_mapping
from vpbo.control import Command
from vpbo.errors import ConfigError
from vpbo.sim import SimConfig, Simulator
from vpbo.track import load_track
from vpbo.vehicle import G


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
    assert SimConfig.from_dict({"latency": 0.02, "mu_scale": 0.8}, "sim.yaml") == cfg
    with pytest.raises(ConfigError, match=r"^sim.yaml: dt: must be a number > 0, got -0.01$"):
        SimConfig.from_dict({"dt": -0.01}, "sim.yaml")
    with pytest.raises(ConfigError, match=r"^sim.yaml: seed: expected an integer"):
        SimConfig.from_dict({"seed": 1.5}, "sim.yaml")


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
