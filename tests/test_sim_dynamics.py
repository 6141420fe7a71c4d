"""Plant dynamics (vpbo.sim.dynamics): kinematic limit, tyres, understeer, RK4, servos, mismatch scaling."""


from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from helpers_sim import PERIOD, VP, constant_steer_ramp, drive
from vpbo.control import Command
from vpbo.errors import ConfigError
from vpbo.sim import SimConfig, Simulator, dynamic_rhs, scaled_vehicle
from vpbo.vehicle import G, VehicleParams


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


def test_lateral_acceleration_saturates_near_the_tyre_peak() -> None:
    rows = constant_steer_ramp(VP, 0.25, 1.0, 12.0, 0.1)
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
    rows = constant_steer_ramp(vp, delta, 2.0, 6.0, 0.2)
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
    low = constant_steer_ramp(dataclasses.replace(VP, mu=VP.mu * 0.6), 0.25, 1.0, 8.0, 0.2)
    assert np.max(low[:, 2]) <= 0.6 * VP.mu * G * (1 + 1e-9)
