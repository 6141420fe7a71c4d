"""The planner's per-stage braking limit for a car whose braking can destabilize it (stable_braking)."""

from __future__ import annotations

import numpy as np
import pytest

from vpbo.errors import ParamsError
from vpbo.planner.braking import brake_curve, brake_table, speed_drops
from vpbo.planner.spec import CarLimits, PlannerSpec
from vpbo.vehicle import VehicleParams

GYM = VehicleParams.preset("f1tenth_gym")


def test_the_curve_is_the_cars_brake_limit_every_half_metre_per_second() -> None:
    assert brake_curve(VehicleParams(), 15.0) == ()  # the default car: brake_max at every speed
    curve = brake_curve(GYM, 15.0)
    assert curve[0] == (0.0, GYM.brake_max) and curve[-1][0] == 15.0 and len(curve) == 31
    assert dict(curve)[10.0] == pytest.approx(GYM.brake_limit(10.0), rel=1e-15) == pytest.approx(3.39, abs=0.01)


def test_speed_drops_interpolate_and_repeat_the_last_stage() -> None:
    curve = ((0.0, 8.0), (10.0, 4.0), (20.0, 2.0))
    # 5 m/s: 6 m/s^2, 15 m/s: 3 m/s^2, 25 m/s: held at 2 m/s^2; times T_s = 0.1 s
    np.testing.assert_allclose(speed_drops(brake_table(curve), np.array([5.0, 15.0, 25.0]), 0.1), [0.6, 0.3, 0.2, 0.2],
                               rtol=1e-12)


def test_the_gym_cars_spec_carries_its_curve_and_a_bad_curve_is_refused() -> None:
    assert PlannerSpec.for_vehicle(GYM).car.brake_curve == brake_curve(GYM, GYM.v_max)
    assert PlannerSpec.for_vehicle(VehicleParams()).car.brake_curve == ()
    with pytest.raises(ParamsError, match="brake_curve"):
        CarLimits(brake_curve=((0.0, 8.0), (0.0, 4.0)))
    with pytest.raises(ParamsError, match="brake_curve"):
        CarLimits(brake_curve=((0.0, 8.0), (5.0, -1.0)))


def test_the_stage_rows_take_the_limit_at_the_planned_speed() -> None:
    from vpbo.planner import build_planner
    from vpbo.planner.ocp import STAGE
    from vpbo.planner.theta import Theta
    from vpbo.raceline import compute_raceline
    from vpbo.track import load_track

    ref = compute_raceline(load_track("oval"), GYM, friction_scale=0.85, margin=0.3)
    spec = PlannerSpec.for_vehicle(GYM)
    planner = build_planner(ref, Theta(N_p=12, xi=0.3), spec, compile=False)
    U = np.zeros((planner._lay.nu, 12))
    U[0] = np.linspace(4.0, 12.0, 12)
    s = np.linspace(0.0, 10.0, 13)
    P = planner._stage_params(s, U, 4.0, None)
    expected = np.array([GYM.brake_limit(v) for v in U[0]]) * spec.prediction.t_s
    # the curve every 0.5 m/s, interpolated linearly: within 0.5 % of the limit itself
    np.testing.assert_allclose(P[STAGE.dv_lo][:12], expected, rtol=5e-3)
    assert P[STAGE.dv_lo][12] == P[STAGE.dv_lo][11]
