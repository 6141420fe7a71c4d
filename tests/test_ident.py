"""Identification from driving logs (vpbo.ident, `vpbo identify`): logs, the model, a small recovery, the CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from vpbo import cli
from vpbo.control import Command
from vpbo.errors import LogError
from vpbo.ident import identify, load_log, plan_commands, validate
from vpbo.ident.logs import DriveLog, read_csv_log
from vpbo.ident.model import Car, CommandSignal, simulate_segments
from vpbo.ident.plan import MANEUVERS, drive_in_simulator
from vpbo.sim.config import SimConfig
from vpbo.sim.simulator import Simulator
from vpbo.vehicle import VehicleParams


def _straight(vehicle: VehicleParams, latency: float, seed: int = 0) -> DriveLog:
    """The maneuver set's two straights (speed steps, full acceleration and braking): 9.7 s."""
    c = plan_commands(vehicle, MANEUVERS[:2])
    return drive_in_simulator(vehicle, c, latency=latency, seed=seed)


def test_command_signal_mean_is_the_delayed_hold() -> None:
    # A step from 0 to 1 at t = 1 s: the mean over [0.95, 1.05] is 1/2, and 0 once delayed by 0.05 s.
    sig = CommandSignal(np.array([0.0, 1.0]), np.array([0.0, 1.0]), np.array([0.2, -0.2]))
    assert sig.mean(np.array([0.95]), 0.1, 0.0, 0)[0] == pytest.approx(0.5)
    assert sig.mean(np.array([0.95]), 0.1, 0.05, 0)[0] == pytest.approx(0.0)
    assert sig.mean(np.array([1.2]), 0.1, 0.05, 1)[0] == pytest.approx(-0.2)
    assert sig.mean(np.array([-3.0]), 0.1, 0.0, 1)[0] == pytest.approx(0.2)  # before the first: the first


def test_segment_prediction_is_the_simulator() -> None:
    # The same right-hand side and RK4 step as the simulator: a noise-free run is reproduced to rounding.
    vp = VehicleParams()
    latency = 0.03
    sim = Simulator(vp, None, SimConfig(latency=latency, check_track=False, spin_yaw_factor=1e3))
    cmds = np.array([(0.05 * k, 2.0 + 0.1 * k, 0.2 * math.sin(0.3 * k)) for k in range(40)])
    sim.reset(0.0, 0.0, 0.0, v=2.0)
    states = [sim.state.as_array()]
    for _, v, d in cmds:
        states.append(sim.step(Command(v=v, delta=d), 0.05).state.as_array())
    # The simulator holds the reset speed until the first command acts: that is the command before t = 0.
    signal = CommandSignal(np.concatenate([[-1.0], cmds[:, 0]]), np.concatenate([[2.0], cmds[:, 1]]),
                           np.concatenate([[0.0], cmds[:, 2]]))
    pred = simulate_segments(Car(vp, latency), signal, np.array([0.0]), np.array(states[0])[None], 40, 0.05, 5)
    np.testing.assert_allclose(pred[0], np.array(states), atol=1e-9)


STRAIGHT_TRUTH = VehicleParams().with_overrides(speed_time_constant=0.125, accel_max=7.5, brake_max=7.0,
                                                accel_zero_speed=20.0)
"""A car whose speed servo and limits differ from the preset by 10-25 % (and its latency, 0.04 s, by 60 %)."""


@pytest.fixture(scope="module")
def straight():
    """The straights driven by :data:`STRAIGHT_TRUTH` with 2 cm, 1 deg, 0.1 m/s noise, identified from the preset."""
    return identify([_straight(STRAIGHT_TRUTH, latency=0.04)], VehicleParams(), base_latency=0.025)


def test_longitudinal_recovery_from_a_straight(straight) -> None:
    res = straight
    truth = Car(STRAIGHT_TRUTH, 0.04)
    # The limits bind for a second or more: determined, within 5 %.
    for name in ("accel_max", "brake_max"):
        e = res.estimate(name)
        assert e.determined, (name, e.reason)
        assert e.value == pytest.approx(truth.value(name), rel=0.05), name
    # Every parameter determined is within 5 % of the truth, every one weakly determined within 3 standard errors.
    fitted = [e for e in res.estimates if e.fitted and np.isfinite(e.se)]
    assert {"speed_time_constant", "latency", "accel_max", "brake_max"} <= {e.name for e in fitted}
    for e in fitted:
        if e.determined:
            assert e.value == pytest.approx(truth.value(e.name), rel=0.05), e
        else:
            assert abs(e.value - truth.value(e.name)) <= 3 * e.se, e
    # Nothing turns on a straight: the tyres and the steering servo stay the base car's, and say why.
    for name in ("b_f", "mu_d_r", "steer_rate_max", "steer_time_constant", "inertia_z"):
        e = res.estimate(name)
        assert not e.fitted and e.value == e.base and e.reason


def test_plan_is_under_a_minute() -> None:
    c = plan_commands(VehicleParams())
    assert c[-1, 0] < 60.0
    assert np.allclose(np.diff(c[:, 0]), 0.05)
    assert np.max(c[:, 1]) == VehicleParams().v_max and np.max(np.abs(c[:, 2])) == pytest.approx(0.4189)


def _invoke(*args: str):
    cli._register()
    return CliRunner().invoke(cli.cli, list(args))


def test_cli_plan_prints_the_maneuvers() -> None:
    res = _invoke("identify", "--plan")
    assert res.exit_code == 0, res.output
    assert "steady circles at rising speed" in res.output and "steering steps" in res.output


def test_cli_writes_a_vehicle_every_option_takes(tmp_path: Path) -> None:
    truth = VehicleParams().with_overrides(speed_time_constant=0.125)
    log = drive_in_simulator(truth, plan_commands(truth, MANEUVERS[:1]), latency=0.03).write_csv(tmp_path / "d.csv")
    res = _invoke("identify", str(log), "--out", str(tmp_path / "car.yaml"), "--report", str(tmp_path / "r.html"))
    assert res.exit_code == 0, res.output
    car = VehicleParams.load(tmp_path / "car.yaml")
    side = json.loads((tmp_path / "car.identification.json").read_text())
    by_name = {p["name"]: p for p in side["parameters"]}
    tau = by_name["speed_time_constant"]
    assert tau["status"] != "base" and tau["standard_error"] > 0 and car.speed_time_constant == tau["value"]
    assert by_name["c_f"]["status"] == "base" and by_name["c_f"]["reason"] and car.c_f == VehicleParams().c_f
    assert 0.0 <= side["latency"] <= 0.3 and side["validation"]["identified"]["windows"] >= 0
    text = (tmp_path / "car.yaml").read_text()
    assert "# Command latency" in text and "speed_time_constant" in text
    page = (tmp_path / "r.html").read_text()
    assert page.count("<img") == 2 and "Tyre curves" in page


def test_race_log_reads_as_a_drive_log(tmp_path: Path) -> None:
    header = "t,x,y,psi,vx,vy,yaw_rate,delta,v_cmd,delta_cmd,progress,d,solve_time,cost,fallback,lap"
    rows = [f"{0.025 * k},{0.1 * k},0,0,2,0,0,0,2.5,0.1,0,0,,,0,0" for k in range(200)]
    (tmp_path / "race").mkdir()
    (tmp_path / "race" / "log.csv").write_text("\n".join([header, *rows]) + "\n")
    log = load_log(tmp_path / "race")
    assert log.duration == pytest.approx(0.025 * 199)
    assert np.all(log.cmd_v == 2.5) and np.all(log.cmd_delta == 0.1) and np.all(log.speed == 2.0)


@pytest.mark.parametrize(("content", "message"), [
    (None, "no such file"),
    ("time,x,y,yaw,speed,v_cmd,delta_cmd\n0,0,0,0,0,1,0\n0.1,0,zz,0,0,1,0\n", "line 3: expected numbers"),
    ("time,x,y,yaw,speed\n" + "".join(f"{k},0,0,0,1\n" for k in range(10)), "missing column v_cmd, delta_cmd"),
    ("time,x,y,yaw,speed,v_cmd,delta_cmd\n" + "".join(f"{0.1 * k},0,0,0,1,1,0\n" for k in range(10)), "too short"),
])
def test_cli_user_errors(tmp_path: Path, content: str | None, message: str) -> None:
    path = tmp_path / "bad.csv"
    if content is not None:
        path.write_text(content)
    res = _invoke("identify", str(path), "--out", str(tmp_path / "car.yaml"))
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vpbo: error: ") and message in lines[0], res.output
    assert not (tmp_path / "car.yaml").exists()


def test_a_log_without_driving_is_an_error(tmp_path: Path) -> None:
    t = np.arange(0, 10, 0.05)
    log = DriveLog("standing", t, 0 * t, 0 * t, 0 * t, 0 * t, t, 0 * t, 0 * t)
    with pytest.raises(LogError, match="too little driving"):
        identify([log], VehicleParams())
    path = log.write_csv(tmp_path / "still.csv")
    assert read_csv_log(path).duration == pytest.approx(t[-1])
    res = _invoke("identify", str(path), "--out", str(tmp_path / "car.yaml"))
    assert res.exit_code == 2 and "too little driving" in res.output


def test_validation_prefers_the_true_car(straight) -> None:
    res = straight
    good = validate(Car(STRAIGHT_TRUTH, 0.04), res.data, res.settings)
    fitted, bad = validate(res.car, res.data, res.settings), validate(res.base, res.data, res.settings)
    assert good.windows >= 1 and good.mean_rms < bad.mean_rms and fitted.mean_rms < bad.mean_rms


def test_bag_of_odometry_and_drive_commands(tmp_path: Path) -> None:
    pytest.importorskip("rosbags")
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from vpbo.ident.logs import _ACKERMANN_DRIVE, _ACKERMANN_STAMPED, DRIVE

    ts = get_typestore(Stores.ROS2_HUMBLE)
    types = get_types_from_msg(_ACKERMANN_DRIVE, "ackermann_msgs/msg/AckermannDrive")
    types.update(get_types_from_msg(_ACKERMANN_STAMPED, DRIVE))
    ts.register(types)
    T = ts.types
    t0 = 1_700_000_000 * 10**9
    with Writer(tmp_path / "bag", version=8) as writer:
        odom = writer.add_connection("/pf/pose/odom", "nav_msgs/msg/Odometry", typestore=ts)
        drive = writer.add_connection("/drive", DRIVE, typestore=ts)
        for k in range(200):  # odometry at 50 Hz: x = 2 t, yaw 0.3 rad, speed 2 m/s
            ns = t0 + k * 20_000_000
            stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=0.04 * k, y=0.0, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(0.15), w=math.cos(0.15)))
            twist = T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](x=2.0, y=0.0, z=0.0),
                                                 angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0))
            msg = T["nav_msgs/msg/Odometry"](
                header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="map"), child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)))
            writer.write(odom, ns, ts.serialize_cdr(msg, "nav_msgs/msg/Odometry"))
            if k % 2 == 0:  # commands at 25 Hz with a zero header stamp: timed by the recording
                cmd = T[DRIVE](header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                                               frame_id=""),
                               drive=T["ackermann_msgs/msg/AckermannDrive"](
                                   steering_angle=0.01 * k, steering_angle_velocity=0.0, speed=2.5,
                                   acceleration=0.0, jerk=0.0))
                writer.write(drive, ns + 5_000_000, ts.serialize_cdr(cmd, DRIVE))
    log = load_log(tmp_path / "bag")
    assert log.duration == pytest.approx(3.98) and log.t[0] == 0.0
    np.testing.assert_allclose(log.yaw, 0.3, atol=1e-12)
    np.testing.assert_allclose(log.x, 2.0 * log.t, atol=1e-12)
    assert log.cmd_t[0] == pytest.approx(0.005) and log.cmd_t.size == 100
    np.testing.assert_allclose(log.cmd_delta, 0.02 * np.arange(100), atol=1e-6)  # float32 in the message
    assert np.all(log.cmd_v == 2.5)
