"""The dynamic single-track prediction model of the ``dynamics`` addition."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from vpbo.control import Command
from vpbo.errors import ParamsError
from vpbo.planner import PlannerSpec, codegen, dynamics
from vpbo.planner.ocp import GLOBAL, StageLayout, build_stage_functions
from vpbo.race import SetupOptions, make_setup
from vpbo.sim import SimConfig, Simulator
from vpbo.track import load_track
from vpbo.vehicle import VehicleParams

CAR = VehicleParams()
PREDICT = dynamics.predictor()


def _predict(x, v_cmd: float, d_cmd: float, t: float, car: VehicleParams = CAR) -> np.ndarray:
    return np.asarray(PREDICT(np.asarray(x, dtype=float), v_cmd, d_cmd, dynamics.dynamic_params(car), t)).ravel()


def test_layout_of_the_dynamic_model() -> None:
    """VPMPCC: [p_x, p_y, φ, s, v⁻, δ⁻, v_p⁻, v_x, v_y, r, δ] (11 states), 6 inputs, 21 + 25 global parameters."""
    lay = StageLayout("vpmpcc", True, "dynamic")
    assert (lay.nx, lay.nu, lay.nq) == (11, 6, len(GLOBAL) + 25)
    assert StageLayout("mpcc", True, "dynamic").nx == 10
    assert StageLayout("vpmpcc", True).nx == 7
    with pytest.raises(ParamsError, match="model: must be one of kinematic, dynamic"):
        StageLayout("vpmpcc", True, "bicycle")


def test_straight_line_at_constant_speed_is_exact() -> None:
    """Without drag, at the commanded speed and zero steering the car moves v t along its heading."""
    car = dataclasses.replace(CAR, drag=0.0)
    psi = 0.7
    x = _predict([1.0, 2.0, psi, 6.0, 0.0, 0.0, 0.0], 6.0, 0.0, 0.5, car)
    np.testing.assert_allclose(x, [1.0 + 3.0 * math.cos(psi), 2.0 + 3.0 * math.sin(psi), psi, 6.0, 0.0, 0.0, 0.0],
                               atol=1e-12)


def test_steering_servo_is_a_first_order_lag() -> None:
    """Standing still, a 0.05 rad step reaches 1 − e^{−t/τ} of it after t = τ = 0.15 s, to 0.5 %: the smooth
    rate limit R tanh(e / (τ R)) is below the linear lag by e² / (3 τ² R²) ≈ 0.4 % at e = 0.05 rad."""
    x = _predict([0, 0, 0, 0, 0, 0, 0], 0.0, 0.05, 0.15)
    assert x[6] == pytest.approx(0.05 * (1.0 - math.exp(-1.0)), rel=5e-3)
    assert x[6] < 0.05 * (1.0 - math.exp(-1.0))


def test_speed_servo_is_a_first_order_lag() -> None:
    """From 5 m/s a command of 5.5 m/s is reached to 1 − e^{−1} after τ_v = 0.1 s (no drag)."""
    car = dataclasses.replace(CAR, drag=0.0)
    x = _predict([0, 0, 0, 5.0, 0, 0, 0], 5.5, 0.0, 0.1, car)
    assert x[3] == pytest.approx(5.0 + 0.5 * (1.0 - math.exp(-1.0)), rel=1e-4)


def test_steady_cornering_matches_the_simulator() -> None:
    """After 3 s at 7 m/s and 0.05 rad the model's yaw rate, lateral velocity and speed are the plant's
    (same tyres, servos and load transfer; RK4 at 0.05 s against the plant's 0.01 s sub-steps): 1 %."""
    track = load_track("oval")
    sim = Simulator(CAR, track, SimConfig(check_track=False))
    sim.reset(0.0, 0.0, 0.0, 7.0)
    for _ in range(60):
        sim.step(Command(v=7.0, delta=0.05), 0.05)
    plant = sim.state
    x = np.array([0.0, 0.0, 0.0, 7.0, 0.0, 0.0, 0.0])
    for _ in range(30):
        x = _predict(x, 7.0, 0.05, 0.1)
    assert x[5] == pytest.approx(plant.r, rel=0.01)
    assert x[3] == pytest.approx(plant.vx, rel=0.01)
    assert x[4] == pytest.approx(plant.vy, rel=0.03, abs=0.005)
    # the kinematic model's yaw rate v tan δ / L is 9 % above it: the car understeers
    assert 7.0 * math.tan(0.05) / CAR.wheelbase > 1.05 * plant.r


def test_standing_start_is_stable() -> None:
    """From rest with full steering the 0.05 s RK4 steps stay finite and the yaw rate stays near the
    kinematic one (the slip angles are taken at v_x >= 4 m/s)."""
    x = np.zeros(7)
    for _ in range(40):
        x = _predict(x, 3.0, 0.35, 0.1)
        assert np.all(np.isfinite(x))
    assert 0.0 < x[5] < 1.2 * x[3] * math.tan(0.35) / CAR.wheelbase


def test_for_vehicle_fills_the_dynamic_model() -> None:
    spec = PlannerSpec.for_vehicle(CAR)
    assert spec.model == "dynamic"
    values = dict(zip(dynamics.DYNAMIC_PARAMS, spec.vehicle_dynamics))
    assert values["mass"] == CAR.mass and values["tau_steer"] == CAR.steer_time_constant
    assert values["mu_f"] == CAR.mu and values["linear"] == 0.0
    with pytest.raises(Exception, match="the dynamic model needs 25 finite vehicle_dynamics values"):
        PlannerSpec().replace(model="dynamic")


@pytest.mark.codegen
def test_generated_dynamic_code_matches_casadi() -> None:
    funcs = codegen.load_stage_functions("vpmpcc", True, model="dynamic")
    assert funcs.compiled and funcs.layout.model == "dynamic"
    stage, _, lay = build_stage_functions("vpmpcc", True, "dynamic")
    rng = np.random.default_rng(1)
    q = np.concatenate([np.abs(rng.normal(size=len(GLOBAL))) + 0.1,
                        dynamics.dynamic_params(CAR)])
    for _ in range(3):
        x = rng.normal(size=lay.nx) * 0.3
        x[7] = 5.0 + rng.normal()
        u = np.abs(rng.normal(size=lay.nu)) * 0.3
        p = rng.normal(size=lay.np_stage)
        np.testing.assert_allclose(np.asarray(funcs.stage(x, u, p, q)).ravel(),
                                   np.asarray(stage(x, u, p, q)).ravel(), rtol=1e-10, atol=1e-10)


def test_dynamic_planner_holds_a_circuit_the_kinematic_one_leaves() -> None:
    """circuit_1 (330 m, sweepers at 10-13 m/s), one lap from a standing start with the shipped generic θ:
    the dynamic planner completes it, the kinematic one (``without dynamics``) leaves the track."""
    track = load_track("circuit_1")
    from vpbo.planner.theta import default_params

    theta = default_params("vpmpcc", "circuit_1").theta
    dyn = make_setup(track, "vpmpcc")
    log = dyn.race(theta, 1)
    assert log.summary()["laps_completed"] == 1 and log.summary()["fallbacks"] == 0
    kinematic = make_setup(track, "vpmpcc", options=SetupOptions(additions=(
        "slip", "boundary", "step_regularization", "plant_delay")))
    assert kinematic.race(theta, 1).summary()["laps_completed"] == 0


def test_gym_car_under_braking_predicts_the_plant() -> None:
    """The f1tenth_gym car braking hard in a turn at 12 m/s: the model's v_x', v_y', r' are the plant's (the
    gym's single-track body: the brake along the velocity, no yaw moment from it) within 1 % (the model's
    slip angles are atan2, the plant's small-angle; both servos ask for -a_max)."""
    from vpbo.sim.dynamics import dynamic_rhs

    gym = VehicleParams.preset("f1tenth_gym")
    ca_state = [0.0, 0.0, 0.0, 12.0, -0.3, 0.6, 0.03]
    sym = dynamics.ca.SX.sym("x", 7)
    f = dynamics.ca.Function("f", [sym], [dynamics.rhs(sym, 0.0, 0.03, dynamics.dynamic_params(gym))])
    model = np.asarray(f(np.asarray(ca_state))).ravel()
    plant = dynamic_rhs(np.array(ca_state), np.array([0.0, 0.03]), gym)
    np.testing.assert_allclose(model[3:6], plant[3:6], rtol=0.01)
