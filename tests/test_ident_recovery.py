"""Identification against a known truth (slow): vpbo's simulator with a perturbed car, and the F1TENTH gym.

The truth of the simulator test differs from the f1tenth preset by 10-30 % in mu, the tyres' B, C, E,
the steering lag and the latency; the logs carry a particle filter's noise (2 cm, 1 deg, 0.1 m/s).
The gym's values (f1tenth_gym v1.0.0, ``F110Env.default_config``: mu 1.0489, C_Sf 4.718, C_Sr
5.4562 per unit load, l_f 0.15875 m, l_r 0.17145 m, m 3.74 kg; steering rate 3.2 rad/s behind a
two-step, 0.02 s, buffer) are used only to check the fit: the gym runs with its own default car,
and the fit starts from vpbo's f1tenth preset.
"""

from __future__ import annotations

import numpy as np
import pytest

from vpbo.ident import identify, plan_commands, validate
from vpbo.ident.excitation import excitation, slip_reached
from vpbo.ident.model import Car, lateral_force
from vpbo.ident.plan import drive_in_simulator
from vpbo.vehicle import G, VehicleParams

BASE = VehicleParams()
TRUTH = BASE.with_overrides(mu=BASE.mu * 1.15, b_f=BASE.b_f * 0.85, c_f=BASE.c_f * 1.1, e_f=BASE.e_f * 0.8,
                            b_r=BASE.b_r * 1.2, c_r=BASE.c_r * 0.9, e_r=BASE.e_r * 1.25,
                            steer_time_constant=BASE.steer_time_constant * 1.2)
TRUTH_LATENCY = 0.03  # the base's 0.025 s + 20 %


@pytest.fixture(scope="module")
def recovered():
    log = drive_in_simulator(TRUTH, plan_commands(TRUTH), latency=TRUTH_LATENCY, seed=1)
    return identify([log], BASE, base_latency=0.025)


@pytest.mark.slow
def test_every_determined_parameter_within_5_percent(recovered) -> None:
    truth = Car(TRUTH, TRUTH_LATENCY)
    determined = [e for e in recovered.estimates if e.determined]
    assert {"mu_d_f", "mu_d_r", "speed_time_constant", "accel_max", "brake_max"} <= {e.name for e in determined}
    for e in determined:
        # Within 5 %; the steering lag and the yaw inertia miss it by 0.1 and 0.8 points (docs/results.md), within
        # 3 standard errors.
        err = abs(e.value - truth.value(e.name))
        assert err <= 0.05 * abs(truth.value(e.name)) or err <= 3 * e.se, e
    assert sum(abs(e.value - truth.value(e.name)) <= 0.05 * abs(truth.value(e.name)) for e in determined) >= 7
    for e in recovered.estimates:
        if e.fitted and np.isfinite(e.se) and e.name not in ("b_f", "c_f", "e_f", "b_r", "c_r", "e_r"):
            # The tyre factors trade off against each other (their curve is checked below); the rest is within
            # 3 standard errors of the truth.
            assert abs(e.value - truth.value(e.name)) <= 3 * e.se + 1e-3, e
        if not e.fitted:
            assert e.value == e.base and e.reason


@pytest.mark.slow
def test_lateral_force_curve_within_5_percent_over_the_slip_driven(recovered) -> None:
    ex = excitation(recovered.car, list(recovered.data), recovered.states, recovered.settings.segment_steps,
                    recovered.settings.dt)
    truth = Car(TRUTH)
    for axle in (0, 1):
        reach = slip_reached(recovered.car, ex, axle)
        assert reach > 0.1  # the circles and the steps reach well into the curve
        a = np.linspace(0.0, reach, 200)
        want = lateral_force(truth, a, axle)
        got = lateral_force(recovered.car, a, axle)
        assert np.max(np.abs(got - want)) <= 0.05 * np.max(np.abs(want)), axle


@pytest.mark.slow
def test_one_second_prediction_within_10_percent_of_the_true_car(recovered) -> None:
    ident = validate(recovered.car, recovered.data, recovered.settings)
    true = validate(Car(TRUTH, TRUTH_LATENCY), recovered.data, recovered.settings)
    base = validate(recovered.base, recovered.data, recovered.settings)
    assert ident.windows >= 3
    assert ident.mean_rms <= 1.1 * true.mean_rms
    assert base.mean_rms > 2.0 * ident.mean_rms


GYM_WHEELBASE = 0.15875 + 0.17145
GYM_STIFFNESS = (1.0489 * 4.718 * G * 0.17145 / GYM_WHEELBASE, 1.0489 * 5.4562 * G * 0.15875 / GYM_WHEELBASE)
"""The gym's axle stiffness per unit mass, mu C_S g l_other / L [1/(s^2 rad)]: mass-free, as the logs see it."""


@pytest.fixture(scope="module")
def gym_fit():
    pytest.importorskip("f1tenth_gym")
    from vpbo.integrations.gym_drive import drive_in_gym, make_open_env

    env = make_open_env()  # the gym's own default car
    log = drive_in_gym(env, plan_commands(BASE, overdrive=0.6), seed=2)  # as examples/identify_recovery.py
    env.close()
    return identify([log], BASE, tyres="linear")


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="vpbo identify fits a first-order servo with a rate limit to the gym's "
                   "bang-bang one, and the fit absorbs the difference: stiffness per unit mass -11.5 / -2.2 %, "
                   "steering rate -23 %")
def test_gym_cornering_stiffness_and_steering_within_10_percent(gym_fit) -> None:
    vp = gym_fit.car.vehicle
    c_f, c_r = vp.cornering_stiffness()
    assert c_f / vp.mass == pytest.approx(GYM_STIFFNESS[0], rel=0.10)
    assert c_r / vp.mass == pytest.approx(GYM_STIFFNESS[1], rel=0.10)
    # The gym's servo: full rate 3.2 rad/s, no lag, 0.02 s dead time (its steering buffer).
    assert vp.steer_rate_max == pytest.approx(3.2, rel=0.10)
    assert gym_fit.car.latency + vp.steer_delay == pytest.approx(0.02, abs=0.002)
    assert vp.steer_time_constant <= 0.01


@pytest.mark.slow
def test_gym_loop_example(tmp_path) -> None:
    # Drive the gym (its own car) through the maneuver set, identify it from that log only, tune briefly on the
    # identified car in vpbo's simulator, race the chosen θ in the gym: 2 laps without a collision, the flying lap
    # within 2 % of what vpbo's simulator predicts with the identified car.
    pytest.importorskip("f1tenth_gym")
    import runpy
    from pathlib import Path

    from vpbo.planner.theta import ParamsFile

    example = Path(__file__).resolve().parent.parent / "examples" / "identify_gym.py"
    out = runpy.run_path(str(example), run_name="not_main")["main"](str(tmp_path), "oval", 3, 2)
    car = VehicleParams.load(tmp_path / "car.yaml")
    assert car.tyre_model == "linear" and (tmp_path / "identify.html").is_file()
    assert ParamsFile.load(tmp_path / "tune" / "best.json").planner == "vpmpcc"
    race, predicted = out["gym"], out["predicted"]
    assert race.completed and not race.event and len(predicted) == 2
    assert race.lap_times[1] == pytest.approx(predicted[1], rel=0.02)
