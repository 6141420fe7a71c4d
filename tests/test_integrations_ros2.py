"""The ROS 2 integration's logic that needs no ROS: settings, safety, odometry, laps, docs."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from vpbo.errors import ConfigError
from vpbo.integrations.ros2 import DriveSettings, LapCounter, Mode, SimNodeSettings, Supervisor, limit_speed
from vpbo.integrations.ros2.laps import ODOM_COLUMNS, TICK_COLUMNS, lap_record
from vpbo.integrations.ros2.odometry import (
    SteeringEstimate,
    YawTracker,
    quaternion_from_yaw,
    to_cg,
    to_point,
    yaw_from_quaternion,
)
from vpbo.integrations.ros2.settings import parameter_docs, settings_from_values
from vpbo.track import load_track
from vpbo.vehicle import VehicleParams

DOCS = Path(__file__).resolve().parents[1] / "docs"


# ----------------------------------------------------------------------------- settings
def test_settings_from_parameter_values_accept_integers_for_floats() -> None:
    s = settings_from_values(DriveSettings, {"track": "oval", "speed_cap": 3, "control_rate": 40})
    assert s.speed_cap == 3.0 and isinstance(s.speed_cap, float)
    assert s.control_period == pytest.approx(0.025)


@pytest.mark.parametrize(("values", "needle"), [
    ({"track": "oval", "bogus": 1}, "unknown key 'bogus'"),
    ({"track": "oval", "speed_cap": "fast"}, "speed_cap: expected a number"),
    ({"track": "oval", "speed_scale": 1.5}, "speed_scale: must be in (0, 1]"),
    ({"track": "oval", "odom_timeout": 0.0}, "odom_timeout: must be positive"),
    ({"track": "oval", "pose_point": "nose"}, "pose_point: must be one of cg, rear_axle"),
    ({"track": "oval", "odom_topic": ""}, "odom_topic: not a topic name"),
    ({}, "no track given"),
])
def test_bad_drive_settings_name_the_parameter(values: dict[str, object], needle: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(needle)):
        settings_from_values(DriveSettings, values, "vpbo_drive")


def test_bad_sim_settings_name_the_parameter() -> None:
    with pytest.raises(ConfigError, match="start: must be raceline or centerline"):
        settings_from_values(SimNodeSettings, {"start": "pit"})
    with pytest.raises(ConfigError, match="latency: must be below 1 s"):
        settings_from_values(SimNodeSettings, {"latency": 1.5})


@pytest.mark.parametrize("cls", [DriveSettings, SimNodeSettings])
def test_every_parameter_is_documented_in_car_md_with_its_default(cls: type) -> None:
    text = (DOCS / "car.md").read_text(encoding="utf-8")
    for name, default, doc in parameter_docs(cls):
        assert doc.strip(), name
        shown = ("true" if default else "false") if isinstance(default, bool) else (
            f'"{default}"' if isinstance(default, str) else f"{default:g}")
        assert f"| `{name}` | `{shown}` |" in text, f"docs/car.md lacks the row of {cls.__name__}.{name} = {shown}"


# ----------------------------------------------------------------------------- safety
def test_speed_limit_scales_then_caps() -> None:
    assert limit_speed(8.0, scale=0.5, cap=3.0) == 3.0
    assert limit_speed(4.0, scale=0.5, cap=3.0) == 2.0
    assert limit_speed(-1.0, scale=1.0, cap=3.0) == 0.0
    assert limit_speed(math.nan, scale=1.0, cap=3.0) == 0.0


def test_supervisor_starts_disabled_and_waits_for_odometry() -> None:
    s = Supervisor(odom_timeout=0.2, max_pose_jump=1.0)
    s.on_pose(0.0, 0.0, 0.0)
    assert s.mode(0.05) is Mode.DISABLED
    s.on_enable(True, 0.1)
    assert s.mode(0.15) is Mode.DRIVE
    s.on_enable(False, 0.2)
    assert s.mode(0.21) is Mode.DISABLED


def test_supervisor_waits_unlatched_before_the_first_odometry() -> None:
    s = Supervisor(odom_timeout=0.2, max_pose_jump=1.0, start_enabled=True)
    assert s.mode(0.0) is Mode.HOLD and s.hold_reason is None
    s.on_pose(1.0, 0.0, 0.0)
    assert s.mode(1.05) is Mode.DRIVE


def test_stale_odometry_latches_a_hold_until_enabled_again() -> None:
    s = Supervisor(odom_timeout=0.2, max_pose_jump=1.0, start_enabled=True)
    s.on_pose(0.0, 0.0, 0.0)
    assert s.mode(0.19) is Mode.DRIVE
    assert s.mode(0.21) is Mode.HOLD
    assert "odometry 0.210 s old" in (s.hold_reason or "")
    s.on_pose(0.3, 0.1, 0.0)  # odometry comes back: still held
    assert s.mode(0.31) is Mode.HOLD
    assert "hold released" in s.on_enable(True, 0.32)
    assert s.mode(0.33) is Mode.DRIVE


def test_a_pose_jump_beyond_the_bound_holds() -> None:
    s = Supervisor(odom_timeout=0.2, max_pose_jump=1.0, start_enabled=True)
    assert s.on_pose(0.00, 0.0, 0.0) is None
    assert s.on_pose(0.01, 0.9, 0.0) is None  # 0.9 m: inside the bound
    assert s.mode(0.02) is Mode.DRIVE
    reason = s.on_pose(0.03, 2.9, 0.0)  # a 2 m jump
    assert reason is not None and "pose jump of 2.00 m" in reason
    assert s.mode(0.04) is Mode.HOLD
    assert s.on_pose(0.05, math.nan, 0.0) is not None  # a non-finite pose is a jump too


def test_a_separate_speed_topic_must_be_fresh_too() -> None:
    s = Supervisor(odom_timeout=0.2, max_pose_jump=1.0, start_enabled=True, separate_speed=True)
    s.on_pose(0.0, 0.0, 0.0)
    assert s.mode(0.01) is Mode.HOLD and "no speed received yet" in (s.stale(0.01) or "")
    s.on_speed(0.02)
    assert s.mode(0.03) is Mode.DRIVE
    s.on_pose(0.3, 0.0, 0.0)
    assert s.mode(0.31) is Mode.HOLD and "speed 0.290 s old" in (s.hold_reason or "")


# ----------------------------------------------------------------------------- odometry
@pytest.mark.parametrize("psi", [0.0, 0.7, -2.5, 3.1])
def test_yaw_quaternion_round_trip(psi: float) -> None:
    assert yaw_from_quaternion(*quaternion_from_yaw(psi)) == pytest.approx(psi, abs=1e-12)


def test_rear_axle_pose_to_the_cg_and_back() -> None:
    # heading 90 degrees: the CG lies l_r = 0.16 m north of the rear axle; v_y(cg) = v_y(rear) + l_r r
    x, y, vy = to_cg(1.0, 2.0, 0.5 * math.pi, 0.1, 2.0, 0.16)
    assert (x, y, vy) == pytest.approx((1.0, 2.16, 0.42))
    assert to_point(x, y, 0.5 * math.pi, vy, 2.0, 0.16) == pytest.approx((1.0, 2.0, 0.1))


def test_yaw_tracker_unwraps_across_pi() -> None:
    track = YawTracker()
    values = [track(a) for a in (3.0, -3.0, -2.9)]
    assert values == pytest.approx([3.0, 2 * math.pi - 3.0, 2 * math.pi - 2.9])


def test_steering_estimate_follows_the_servo_lag_and_rate_limit() -> None:
    car = VehicleParams()  # tau 0.15 s, rate 3.2 rad/s
    est = SteeringEstimate(car)
    est.command(0.0, 0.05)
    # a small step: first-order lag, 1 - exp(-t / tau) of the way after t
    assert est.at(0.15) == pytest.approx(0.05 * (1 - math.exp(-1.0)), rel=0.02)
    est.reset()
    est.command(0.0, 0.4)
    # a large step: (0.4 / 0.15) = 2.67 rad/s < 3.2 at first, so the lag binds; after 0.05 s about 0.4 (1 - e^-1/3)
    assert est.at(0.05) == pytest.approx(0.4 * (1 - math.exp(-1 / 3)), rel=0.03)


# ----------------------------------------------------------------------------- laps
def test_lap_counter_counts_a_lap_on_the_centerline() -> None:
    track = load_track("oval")
    c = track.centerline
    counter = LapCounter(track)
    s = np.linspace(0.0, 1.2 * track.length, 600)
    laps = []
    for i, si in enumerate(s):
        p = c.position(float(si) % track.length)
        done = counter.update(0.01 * i, float(p[0]), float(p[1]))
        if done is not None:
            laps.append(done)
    # one lap ends at the first sample with s >= L: sample index ceil(L / ds)
    ds = s[1] - s[0]
    assert len(laps) == 1
    assert laps[0].lap_time == pytest.approx(0.01 * math.ceil(track.length / ds - 1e-9), abs=0.011)


def test_lap_record_by_hand() -> None:
    # a straight at 5 m/s accelerating 1 m/s^2: x = 5 t + t^2 / 2 over 2 s, 11 samples
    t = np.linspace(0.0, 2.0, 11)
    vx = 5.0 + t
    rows = np.zeros((11, len(ODOM_COLUMNS)))
    rows[:, 0], rows[:, 1], rows[:, 4] = t, 5 * t + 0.5 * t**2, vx
    rows[:, 7] = np.linspace(-0.2, 0.1, 11)
    ticks = np.array([[0.0, 5, 0, 0.002, 1.0, 0], [0.5, 5, 0, 0.004, 3.0, 1], [1.0, 5, 0, 0.003, 2.0, 0]])
    assert ticks.shape[1] == len(TICK_COLUMNS)
    lap = lap_record(0, rows, ticks, 2.0, 12.0)
    assert lap.mean_vp == pytest.approx(6.0)
    assert lap.max_speed == pytest.approx(7.0)
    assert lap.mean_solve_time == pytest.approx(0.003)
    assert lap.std_cost == pytest.approx(np.std([1.0, 3.0, 2.0]))
    assert lap.std_ax == pytest.approx(0.0, abs=1e-9)  # constant acceleration
    assert lap.max_abs_d == pytest.approx(0.2)
    assert lap.fallbacks == 1
    assert lap.trajectory_length == pytest.approx(12.0)
