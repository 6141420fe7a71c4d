"""Tests of the VTAPP baseline (velocity-tracking adaptive pure pursuit)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vpbo.baselines import Vtapp, VtappParams
from vpbo.control import Controller, Observation
from vpbo.errors import ParamsError
from vpbo.race import RaceConfig, RaceSetup, make_controller, make_setup, run_race
from vpbo.sim import SimConfig, Simulator
from vpbo.track import Track, load_track
from vpbo.vehicle import VehicleParams

CIRCLE_RADIUS = 6.0


@pytest.fixture(scope="module")
def circle_setup() -> RaceSetup:
    """A circular track of radius 6 m and width 2 m with its VTAPP set-up."""
    th = np.linspace(0.0, 2.0 * math.pi, 120, endpoint=False)
    xy = CIRCLE_RADIUS * np.column_stack([np.cos(th), np.sin(th)])
    track = Track.from_arrays("circle", xy, 1.0, 1.0)
    return make_setup(track, "vtapp")


@pytest.fixture(scope="module")
def oval_setup() -> RaceSetup:
    return make_setup(load_track("oval"), "vtapp")


def reference_radius(setup: RaceSetup) -> float:
    """Radius of the (circular) reference line [m]."""
    kappa = setup.reference.kappa
    assert np.ptp(kappa) < 5e-3 * np.mean(kappa)
    return float(1.0 / np.mean(kappa))


def on_circle(setup: RaceSetup, s: float, speed: float) -> Observation:
    """Steady kinematic cornering on the reference: rear axle on the line at ``s``."""
    curve = setup.reference.curve
    l_r = setup.vehicle.l_r
    radius = reference_radius(setup)
    rear = curve.position(s)
    psi = float(curve.heading(s))
    r = speed / radius
    return Observation(
        t=0.0, x=float(rear[0]) + l_r * math.cos(psi), y=float(rear[1]) + l_r * math.sin(psi),
        psi=psi, vx=speed, vy=l_r * r, yaw_rate=r,
    )


# ---------------------------------------------------------------- parameters
def test_params_validation() -> None:
    with pytest.raises(ParamsError):
        VtappParams(lookahead_min=2.0, lookahead_max=1.0)
    with pytest.raises(ParamsError):
        VtappParams(speed_scale=0.0)
    with pytest.raises(ParamsError):
        VtappParams(lookahead_gain=-0.1)
    with pytest.raises(ParamsError):
        VtappParams(pose_preview=float("nan"))


def test_lookahead_is_clipped_affine_in_speed() -> None:
    p = VtappParams(lookahead_base=0.5, lookahead_gain=0.25, lookahead_min=0.6, lookahead_max=3.0)
    assert p.lookahead(0.0) == pytest.approx(0.6)
    assert p.lookahead(4.0) == pytest.approx(1.5)
    assert p.lookahead(20.0) == pytest.approx(3.0)


def test_interface_and_factory(oval_setup: RaceSetup) -> None:
    ctl = make_controller(oval_setup)
    assert isinstance(ctl, Vtapp)
    assert isinstance(ctl, Controller)
    assert ctl.name == "vtapp"


# ---------------------------------------------------------------- geometry
@pytest.mark.parametrize("understeer", [True, False])
def test_steady_steering_on_circle(circle_setup: RaceSetup, understeer: bool) -> None:
    """On the line at steady state the pursuit arc is the circle itself."""
    vp = circle_setup.vehicle
    ctl = Vtapp(circle_setup.reference, vp, VtappParams(understeer=understeer))
    obs = on_circle(circle_setup, 3.0, 4.0)
    ctl.reset(obs)
    out = ctl.step(obs)
    radius = reference_radius(circle_setup)
    expected = math.atan(vp.wheelbase / radius)
    if understeer:
        expected += max(vp.understeer_gradient(), 0.0) * 4.0**2 / radius
    assert out.command.delta == pytest.approx(expected, abs=1e-3)
    assert out.status == "ok"
    assert math.isnan(out.cost)
    assert out.solve_time > 0.0
    assert out.command.v == pytest.approx(0.9 * float(circle_setup.reference.speed(3.0)), rel=1e-3)


def test_steering_is_clipped(circle_setup: RaceSetup) -> None:
    vp = circle_setup.vehicle
    ctl = Vtapp(circle_setup.reference, vp)
    assert ctl.steering(10.0, 5.0) == pytest.approx(vp.steer_max)
    assert ctl.steering(-10.0, 5.0) == pytest.approx(-vp.steer_max)


def test_steers_back_to_a_straight(oval_setup: RaceSetup) -> None:
    """Beside a straight, parallel to it, the car steers towards the line."""
    ref = oval_setup.reference
    s = float(ref.s[int(np.argmin(np.abs(ref.kappa)))])
    assert abs(float(ref.curve.curvature(s))) < 2e-3
    psi = float(ref.curve.heading(s))
    ctl = Vtapp(ref, oval_setup.vehicle)
    deltas = {}
    for offset in (-0.3, 0.0, 0.3):
        x, y = (float(c) for c in ref.curve.to_cartesian(s, offset))
        obs = Observation(t=0.0, x=x, y=y, psi=psi, vx=5.0)
        ctl.reset(obs)
        deltas[offset] = ctl.step(obs).command.delta
    assert deltas[0.3] < -0.01
    assert deltas[-0.3] > 0.01
    assert abs(deltas[0.0]) < 0.1 * abs(deltas[0.3])


def test_progress_is_unwrapped_across_the_seam(oval_setup: RaceSetup) -> None:
    ref = oval_setup.reference
    length = ref.length
    s_seq = [length - 0.6, length - 0.3, 0.0, 0.3, 0.6]
    ctl = Vtapp(ref, oval_setup.vehicle)
    got = []
    for i, s in enumerate(s_seq):
        p = ref.curve.position(s)
        obs = Observation(t=0.05 * i, x=float(p[0]), y=float(p[1]),
                          psi=float(ref.curve.heading(s)), vx=6.0)
        if i == 0:
            ctl.reset(obs)
        got.append(ctl.step(obs).s)
    expected = [length - 0.6, length - 0.3, length, length + 0.3, length + 0.6]
    np.testing.assert_allclose(got, expected, atol=1e-3)
    assert ctl.progress == pytest.approx(got[-1])


# ---------------------------------------------------------------- closed loop
def test_circle_closed_loop_steady_state(circle_setup: RaceSetup) -> None:
    """Steady cornering on the dynamic plant: steering ≈ atan(L/R) + K v²/R within 5 %."""
    vp = circle_setup.vehicle
    ref = circle_setup.reference
    ctl = Vtapp(ref, vp, VtappParams(speed_scale=0.6))
    sim = Simulator(vp, circle_setup.track, SimConfig())
    p0 = ref.curve.position(0.0)
    sim.reset(float(p0[0]), float(p0[1]), float(ref.curve.heading(0.0)), v=0.0)
    ctl.reset(sim.observe())
    delta, speed, offset = [], [], []
    for k in range(200):
        res = sim.step(ctl.step(sim.observe()).command, 0.05)
        assert res.event is None
        if k >= 140:
            st = res.state
            delta.append(st.delta)
            speed.append(st.speed)
            offset.append(float(ref.curve.project(np.array([st.x, st.y]))[1]))
    radius = reference_radius(circle_setup)
    v = float(np.mean(speed))
    assert 3.0 < v < 5.0
    kinematic = math.atan(vp.wheelbase / radius)
    expected = kinematic + max(vp.understeer_gradient(), 0.0) * v * v / radius
    assert np.mean(delta) == pytest.approx(expected, rel=0.05)
    assert abs(np.mean(delta) - expected) < abs(np.mean(delta) - kinematic)
    assert np.std(delta) < 1e-3
    assert np.max(np.abs(offset)) < 0.05


def limits_fraction(setup: RaceSetup, mean_vp: float) -> float:
    """Mean projected velocity as a fraction of the vehicle limits [-]."""
    return mean_vp / (setup.limits.length / setup.limits.lap_time)


@pytest.mark.parametrize(("name", "laps"), [("four_corners", 2), ("oval", 1), ("technical", 1)])
def test_races_cleanly(name: str, laps: int) -> None:
    track = load_track(name)
    setup = make_setup(track, "vtapp")
    ctl = make_controller(setup)
    log = run_race(ctl, setup.make_simulator(), track, setup.reference, RaceConfig(laps=laps))
    summary = log.summary()
    assert summary["failure"] is None, log.event
    assert summary["laps_completed"] == laps
    assert not log.statuses
    fraction = limits_fraction(setup, float(summary["mean_vp"]))  # type: ignore[arg-type]
    assert 0.65 < fraction < 0.95, fraction
    assert float(summary["mean_lap_time"]) > setup.limits.lap_time  # type: ignore[arg-type]
    assert float(summary["max_abs_d"]) < 0.4  # type: ignore[arg-type]


def test_vtapp_gains_follow_the_steering_servo():
    """k_v = τ (the Routh–Hurwitz bound of pure pursuit with a first-order servo lag), floor 0.1 s."""
    slow = VtappParams.for_vehicle(VehicleParams(steer_time_constant=0.25))
    assert slow.lookahead_gain == 0.25 and slow.pose_preview == 0.25
    assert slow.lookahead(10.0) == pytest.approx(0.3 + 0.25 * 10.0, abs=1e-12)
    fast = VtappParams.for_vehicle(VehicleParams(steer_time_constant=0.02), speed_scale=0.8)
    assert fast.lookahead_gain == 0.1 and fast.speed_scale == 0.8


@pytest.mark.slow
def test_vtapp_is_stable_at_high_speed_on_a_circuit():
    """circuit_2's straights reach 13.5 m/s, where a look-ahead time of 0.1 s (< τ = 0.15 s) oscillated."""
    setup = make_setup(load_track("circuit_2"), "vtapp")
    log = setup.race(None, 1)
    assert log.completed_laps == 1, log.event
    assert log.summary()["max_speed"] > 12.0
