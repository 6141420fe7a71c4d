"""The F1TENTH gym's car: linear tyres, the gym's drive limit and speed servo, the ``f1tenth_gym`` preset."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vpbo.control import Command
from vpbo.errors import ConfigError
from vpbo.planner import PlannerSpec
from vpbo.planner.dynamics import DYNAMIC_PARAMS, MIN_STEER_LAG
from vpbo.planner.theta import default_params
from vpbo.sim import SimConfig, Simulator
from vpbo.sim.dynamics import dynamic_rhs
from vpbo.vehicle import G, VehicleParams

GYM = VehicleParams.preset("f1tenth_gym")


def test_preset_holds_the_gyms_default_car() -> None:
    """The numbers of f1tenth_gym v1.0.0's ``F110Env.default_config``."""
    assert (GYM.mass, GYM.l_f, GYM.l_r, GYM.inertia_z, GYM.mu) == (3.74, 0.15875, 0.17145, 0.04712, 1.0489)
    assert (GYM.c_sf, GYM.c_sr, GYM.steer_max, GYM.steer_rate_max) == (4.718, 5.4562, 0.4189, 3.2)
    assert (GYM.accel_max, GYM.brake_max, GYM.v_max, GYM.accel_switch_speed) == (9.51, 9.51, 20.0, 7.319)
    assert GYM.tyre_model == "linear" and GYM.steer_time_constant == 0.0 and GYM.drag == 0.0
    assert GYM.steer_servo == "bang_bang" and GYM.steer_delay == 0.02  # its servo behind a two-step buffer
    # The gym's speed controller: gain 10 a_max / v_max accelerating, 10 a_max / |v_min| (v_min = -5) braking.
    assert GYM.speed_time_constant == pytest.approx(1.0 / (10 * 9.51 / 20), rel=1e-12)
    assert GYM.brake_tau == pytest.approx(1.0 / (10 * 9.51 / 5), rel=1e-12)
    assert VehicleParams.load("f1tenth_gym") == GYM
    assert VehicleParams().tyre_model == "pacejka"  # the default car keeps its Magic Formula


def test_linear_cornering_stiffness_and_understeer_gradient_by_hand() -> None:
    """C = mu C_S F_z; K = m / L (l_r / C_f - l_f / C_r) = (1 / C_Sf - 1 / C_Sr) / (mu g) for linear tyres."""
    wb = 0.15875 + 0.17145
    fz_f, fz_r = 3.74 * G * 0.17145 / wb, 3.74 * G * 0.15875 / wb
    c_f, c_r = GYM.cornering_stiffness()
    assert c_f == pytest.approx(1.0489 * 4.718 * fz_f, rel=1e-12)
    assert c_r == pytest.approx(1.0489 * 5.4562 * fz_r, rel=1e-12)
    k = (1 / 4.718 - 1 / 5.4562) / (1.0489 * G)
    assert k == pytest.approx(0.0027869, rel=1e-4)
    assert GYM.understeer_gradient() == pytest.approx(k, rel=1e-12)
    # Rear slip per lateral acceleration: m l_f / (L C_r) = 1 / (mu C_Sr g).
    assert GYM.rear_slip_gain() == pytest.approx(1 / (1.0489 * 5.4562 * G), rel=1e-12)
    # Linear tyres: the steady-state steering beyond the kinematic angle is K a_y at every a_y.
    a = np.array([-9.0, -1.0, 0.0, 0.5, 3.0, 9.9])
    np.testing.assert_allclose(GYM.steady_state_steer_offset(a), k * a, rtol=1e-12, atol=0)
    curve = GYM.understeer_curve(points=5)
    assert curve[-1][0] == pytest.approx(0.97 * 1.0489 * G) and curve[-1][1] == pytest.approx(k * curve[-1][0])
    assert GYM.a_lat_max == pytest.approx(1.0489 * G)


def test_linear_tyre_force_in_the_plant() -> None:
    """At vy = r = 0, speed held: F_yf = mu C_Sf F_zf delta, F_yr = 0, so vy' and r' follow by hand (the gym's
    single-track model: small-angle slips, the lateral forces across the velocity, no cos(delta))."""
    delta, vx = 0.02, 5.0
    state = np.array([0.0, 0.0, 0.0, vx, 0.0, 0.0, delta])
    d = dynamic_rhs(state, np.array([vx, delta]), GYM)
    fz_f = GYM.mass * G * GYM.l_r / GYM.wheelbase
    fyf = 1.0489 * 4.718 * fz_f * delta
    assert d[4] == pytest.approx(fyf / GYM.mass, rel=1e-9)
    assert d[5] == pytest.approx(GYM.l_f * fyf / GYM.inertia_z, rel=1e-9)
    # Unsaturated: ten times the slip, ten times the force (the Magic Formula would saturate).
    d10 = dynamic_rhs(np.array([0.0, 0.0, 0.0, vx, 0.0, 0.0, 0.2]), np.array([vx, 0.2]), GYM)
    assert d10[4] == pytest.approx(10 * d[4], rel=1e-9)


def test_braking_shifts_the_load_and_exerts_no_yaw_moment() -> None:
    """Braking at a = -a_max from 10 m/s with delta = 0.02: F_zf = m (g l_r + a_max h) / L, F_zr = m (g l_f - a_max
    h) / L (the gym's ACCL h in each axle's force), the brake acts along the velocity at the CG, so r' =
    l_f F_yf / I_z and vx' = -a_max (the gym's dynamics; a front brake force turned with the wheel would add
    a moment l_f F_xf sin(delta))."""
    delta, v = 0.02, 10.0
    d = dynamic_rhs(np.array([0.0, 0.0, 0.0, v, 0.0, 0.0, delta]), np.array([0.0, delta]), GYM)
    fz_f = GYM.mass * (G * GYM.l_r + 9.51 * GYM.h_cg) / GYM.wheelbase
    fyf = 1.0489 * 4.718 * fz_f * delta
    assert d[3] == pytest.approx(-9.51, rel=1e-9)
    assert d[5] == pytest.approx(GYM.l_f * fyf / GYM.inertia_z, rel=1e-9)
    # Under this braking the rear keeps 55 % of its load: the car oversteers (l_f C_f > l_r C_r).
    fz_r = GYM.mass * (G * GYM.l_f - 9.51 * GYM.h_cg) / GYM.wheelbase
    assert fz_r / (GYM.mass * G * GYM.l_f / GYM.wheelbase) == pytest.approx(0.548, abs=0.001)
    assert GYM.l_f * 4.718 * fz_f > GYM.l_r * 5.4562 * fz_r


def test_gym_drive_limit_and_speed_servo() -> None:
    """Drive limit a_max min(1, v_switch / v); the servo brakes with its own time constant."""
    assert float(GYM.drive_accel_limit(5.0)) == pytest.approx(9.51)
    assert float(GYM.drive_accel_limit(15.0)) == pytest.approx(9.51 * 7.319 / 15.0, rel=1e-12)
    state = np.array([0.0, 0.0, 0.0, 15.0, 0.0, 0.0, 0.0])
    assert dynamic_rhs(state, np.array([20.0, 0.0]), GYM)[3] == pytest.approx(9.51 * 7.319 / 15.0, rel=1e-9)
    state = np.array([0.0, 0.0, 0.0, 6.0, 0.0, 0.0, 0.0])
    # 0.3 m/s below: accelerating 0.3 / 0.2103 s, braking 0.3 / 0.0526 s (the gym's gains).
    assert dynamic_rhs(state, np.array([6.3, 0.0]), GYM)[3] == pytest.approx(0.3 * 10 * 9.51 / 20, rel=1e-9)
    assert dynamic_rhs(state, np.array([5.7, 0.0]), GYM)[3] == pytest.approx(-0.3 * 10 * 9.51 / 5, rel=1e-9)


def test_steady_state_yaw_rate_of_the_linear_car() -> None:
    """Constant speed and steering: r = v delta / (L + K v^2) (the linear single-track model, e.g. Gillespie)."""
    sim = Simulator(GYM.with_overrides(steer_servo="lag", steer_delay=0.0), None, SimConfig(load_transfer=False))
    v, delta = 6.0, 0.05
    sim.reset(0.0, 0.0, 0.0, v)
    for _ in range(80):
        sim.step(Command(v, delta), 0.05)
    r = sim.state.r
    k = GYM.understeer_gradient()
    assert r == pytest.approx(v * delta / (GYM.wheelbase + k * v * v), rel=0.01)
    assert abs(r - v * delta / GYM.wheelbase) > 0.1 * r  # distinguishable from the kinematic value


def test_gym_steering_servo_and_buffer() -> None:
    """Two steps (0.02 s) of dead time, then full rate, 3.2 rad/s x 0.01 s = 0.032 rad a step, dithering
    between the two grid values around the command (the gym's ``pid_steer`` and steering buffer)."""
    sim = Simulator(GYM, None, SimConfig(dt=0.01))
    sim.reset(0.0, 0.0, 0.0, 3.0)
    seen = [sim.step(Command(3.0, 0.1), 0.01).state.delta for _ in range(9)]
    np.testing.assert_allclose(seen, [0.0, 0.0, 0.032, 0.064, 0.096, 0.128, 0.096, 0.128, 0.096], atol=1e-12)
    lag = Simulator(VehicleParams(), None, SimConfig(dt=0.01))  # the default car: first-order lag, no dead time
    lag.reset(0.0, 0.0, 0.0, 3.0)
    first = lag.step(Command(3.0, 0.1), 0.01).state.delta
    assert 0.0 < first < 0.032 and first == pytest.approx(0.1 * (1 - math.exp(-0.01 / 0.15)), rel=0.01)


def test_planner_settings_come_from_the_gym_car() -> None:
    dyn = PlannerSpec.for_vehicle(GYM)
    assert dyn.model == "dynamic" and dyn.delay_compensation == pytest.approx(0.02)
    linear = dict(zip(DYNAMIC_PARAMS, dyn.vehicle_dynamics))
    assert linear["linear"] == 1.0 and linear["cs_f"] == pytest.approx(1.0489 * 4.718)
    assert linear["accel_switch"] == pytest.approx(7.319) and linear["tau_steer"] == MIN_STEER_LAG
    spec = PlannerSpec.for_vehicle(GYM, additions=("slip", "boundary", "step_regularization", "plant_delay"))
    assert spec.wheelbase == pytest.approx(0.3302) and spec.rear_to_cg == 0.17145
    assert spec.a_y_max == pytest.approx(0.85 * 1.0489 * G)
    assert spec.accel_max == 9.51 and spec.brake_max == 9.51 and spec.steer_rate_max == 3.2
    assert spec.delay_compensation == pytest.approx(0.02)  # no servo lag: the steering buffer alone
    assert spec.understeer_gradient == pytest.approx(GYM.understeer_gradient())
    assert spec.slip_gain == pytest.approx(GYM.rear_slip_gain())
    assert PlannerSpec.for_vehicle(GYM, latency=0.03).delay_compensation == pytest.approx(0.05)
    assert spec.replace(delay_compensation=0.0) != dyn


def test_shipped_params_are_chosen_per_vehicle() -> None:
    gym = default_params("vpmpcc", "four_corners", GYM)
    assert gym.info["vehicle"] == "f1tenth_gym" and gym != default_params("vpmpcc", "four_corners")
    assert default_params("vpmpcc", "four_corners", VehicleParams()) == default_params("vpmpcc", "four_corners")
    assert default_params("vpmpcc", "four_corners").track == "four_corners"
    other = GYM.with_overrides(mass=3.9)  # not the preset: the default car's parameters
    assert default_params("vpmpcc", None, other) == default_params("vpmpcc")


def test_vehicle_file_may_name_its_preset(tmp_path) -> None:
    path = tmp_path / "car.yaml"
    path.write_text("preset: f1tenth_gym\nmass: 3.9\n")
    car = VehicleParams.load(path)
    assert car == GYM.with_overrides(mass=3.9)
    path.write_text("tyre_model: slick\n")
    with pytest.raises(ConfigError, match="tyre_model"):
        VehicleParams.load(path)
    path.write_text("preset: kart\n")
    with pytest.raises(ConfigError, match="unknown vehicle preset"):
        VehicleParams.load(path)
