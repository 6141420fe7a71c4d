"""The ROS 2 nodes in a real ROS 2 graph: ``vpbo drive`` and ``vpbo sim-node`` as processes over DDS.

Skipped without ROS 2 (rclpy, nav_msgs and the built ackermann_msgs); ``.ci/run`` sets
``VPBO_REQUIRE_ROS=1``, which makes that a failure. Each test has its own ROS domain, on the
loopback only (:mod:`helpers_ros`).
"""

from __future__ import annotations

import dataclasses
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from helpers_ros import VPBO, Listener, OdometrySource, Proc, new_domain, require_ros, ros_env, start, wait_until

rclpy = require_ros()

from ackermann_msgs.msg import AckermannDriveStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from std_msgs.msg import Bool, Float64, Int64, String  # noqa: E402

ODOM_TIMEOUT = 0.2
SPEED_CAP = 3.0


def _drive_params(tmp_path: Path, **extra: object) -> Path:
    """A ROS parameter file for the driving node (the test car publishes the CG on /odom)."""
    values = {"track": "four_corners", "odom_topic": "/odom", "pose_point": "cg", "speed_cap": SPEED_CAP,
              "odom_timeout": ODOM_TIMEOUT, "max_pose_jump": 1.0, "out": str(tmp_path / "drive_out"), **extra}
    lines = ["vpbo_drive:", "  ros__parameters:"]
    lines += [f"    {k}: {json.dumps(v)}" for k, v in values.items()]
    path = tmp_path / "drive.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture()
def graph(tmp_path: Path):  # type: ignore[no-untyped-def]
    domain = new_domain()
    listener = Listener(rclpy, domain)
    procs: list[Proc] = []
    yield domain, listener, procs
    for p in procs:
        if p.popen.poll() is None:
            p.popen.kill()
            p.popen.wait(10)
    listener.close()


def _stamp(msg: AckermannDriveStamped | Odometry) -> float:
    """A message's header stamp [s] (the sim node stamps its odometry with the simulated clock plus an epoch)."""
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _first_zero_after(rec: list[tuple[float, AckermannDriveStamped]], t: float) -> float:
    """Seconds from the wall-clock time ``t`` to the stamp of the first zero-speed command issued after it."""
    zeros = [_stamp(m) for _, m in rec if _stamp(m) > t and m.drive.speed == 0.0]
    assert zeros, "no zero-speed command"
    return zeros[0] - t


def test_not_enabled_then_capped_then_stale_odometry_holds_and_sigterm_stops(graph, tmp_path: Path) -> None:
    domain, listener, procs = graph
    car = OdometrySource(listener)
    telemetry = [listener.record(t, f"/vpbo/{n}") for t, n in ((String, "lap"), (Float64, "solve_time"),
                                                               (Int64, "fallbacks"))]
    enable = listener.publisher(Bool, "/vpbo/enable")
    drive = start(["drive", "--ros-args", "--params-file", str(_drive_params(tmp_path))], domain,
                  tmp_path / "drive.log", tmp_path)
    procs.append(drive)
    drive.wait_for("ready:", 120)
    # not enabled: only zero commands, and nothing else
    wait_until(lambda: len(car.drive.items) >= 20, 10, "20 commands while disabled")
    assert all(m.drive.speed == 0.0 and m.drive.steering_angle == 0.0 for _, m in car.drive.items)
    assert all(not rec.items for rec in telemetry), "telemetry published while disabled"
    # enabled: the planner drives, capped at speed_cap
    t_enable = time.monotonic()
    enable.publish(Bool(data=True))
    wait_until(lambda: car.sim.state.vx > 2.5, 15, "the car to reach 2.5 m/s")
    driving = car.drive.after(t_enable)
    assert max(m.drive.speed for _, m in driving) <= SPEED_CAP + 1e-6
    assert max(m.drive.speed for _, m in driving) == pytest.approx(SPEED_CAP)
    assert telemetry[1].items and telemetry[2].items[-1][1].data == 0
    # the odometry stops: zero speed within 0.1 s of the timeout, and held
    car.paused = True
    time.sleep(0.8)
    t_last = car.last_stamp  # the last odometry published (wall clock)
    delay = _first_zero_after(car.drive.items, t_last)
    assert ODOM_TIMEOUT - 0.06 <= delay <= ODOM_TIMEOUT + 0.1, delay
    car.paused = False
    time.sleep(0.5)
    assert all(m.drive.speed == 0.0 for _, m in car.drive.items if _stamp(m) >= t_last + delay), "no hold"
    assert "hold: zero speed (odometry" in drive.text()
    # enabled again: driving again
    t_again = time.monotonic()
    enable.publish(Bool(data=True))
    wait_until(lambda: any(m.drive.speed > 0.5 for _, m in car.drive.after(t_again)), 5, "driving again")
    # SIGTERM: a stop before the exit
    t_term = time.monotonic()
    assert drive.stop(signal.SIGTERM) == 0, drive.text()
    time.sleep(0.3)
    after = car.drive.after(t_term)
    assert after and after[-1][1].drive.speed == 0.0
    assert "stopped (SIGTERM): zero speed published" in drive.text()
    summary = json.loads((tmp_path / "drive_out" / "summary.json").read_text())
    assert summary["stopped"] == "SIGTERM" and summary["fallbacks"] == 0 and summary["ticks"] > 10


def test_pose_and_speed_on_two_topics_then_a_pose_jump_of_2_m_holds_and_sigint_stops(graph, tmp_path: Path) -> None:
    domain, listener, procs = graph
    car = OdometrySource(listener, speed_topic="/vesc_odom")
    drive = start(["drive", "--ros-args", "--params-file", str(_drive_params(tmp_path)), "-p", "start_enabled:=true",
                   "-p", "speed_topic:=/vesc_odom"], domain, tmp_path / "drive.log", tmp_path)
    procs.append(drive)
    drive.wait_for("ready:", 120)
    wait_until(lambda: car.sim.state.vx > 1.5, 15, "the car to reach 1.5 m/s")
    car.offset = (2.0, 0.0)
    t_jump = time.time()  # the next odometry published carries the jump
    time.sleep(0.6)
    delay = _first_zero_after(car.drive.items, t_jump)
    assert delay <= 0.01 + 0.05 + 0.05, delay  # the next odometry, the next tick at 20 Hz, and a margin
    assert all(m.drive.speed == 0.0 for _, m in car.drive.items if _stamp(m) >= t_jump + delay)
    assert "pose jump of 2.0" in drive.text()
    t_int = time.monotonic()
    assert drive.stop(signal.SIGINT) == 0, drive.text()
    time.sleep(0.3)
    assert car.drive.after(t_int)[-1][1].drive.speed == 0.0
    assert "stopped (SIGINT)" in drive.text()
    # the speeds the node saw came from the speed topic (the pose topic's twist is zero)
    from vpbo.tuning.laplog import read_lap_log

    assert read_lap_log(tmp_path / "drive_out" / "laps.csv").speed.max() > 1.5


def test_the_sim_node_brakes_when_the_drive_node_is_killed(graph, tmp_path: Path) -> None:
    domain, listener, procs = graph
    odom = listener.record(Odometry, "/ego_racecar/odom")
    events = listener.record(String, "/sim/events")
    sim = start(["sim-node", "--ros-args", "-p", "drive_timeout:=0.25"], domain, tmp_path / "sim.log", tmp_path)
    procs.append(sim)
    drive = start(["drive", "--track", "four_corners", "--out", str(tmp_path / "d"), "--ros-args", "-p",
                   "odom_topic:=/ego_racecar/odom", "-p", "start_enabled:=true", "-p", "speed_cap:=20.0"],
                  domain, tmp_path / "drive.log", tmp_path)
    procs.append(drive)
    wait_until(lambda: bool(odom.items) and odom.items[-1][1].twist.twist.linear.x > 4.0, 150, "4 m/s")
    t_kill_wall = time.time()
    drive.popen.send_signal(signal.SIGKILL)
    drive.popen.wait(10)
    wait_until(lambda: any("watchdog" == json.loads(m.data)["kind"] for _, m in events.items), 3, "the watchdog")
    t_trip, trip = next((a, json.loads(m.data)) for a, m in events.items if json.loads(m.data)["kind"] == "watchdog")
    # braking commanded within the timeout of the last command on the simulated clock, within a step or two
    # (the simulated car cannot have driven on longer; a starved process slows the simulation down)
    assert trip["wall"] > t_kill_wall and trip["since_command"] >= 0.25, trip
    assert trip["since_command_sim"] <= 0.25 + 0.03, trip
    # on the simulated clock of the odometry's stamps: a starved simulation runs slower than the wall
    wait_until(lambda: any(a >= t_trip for a, _ in odom.items), 5, "odometry after the trip")
    first = next(m for a, m in odom.items if a >= t_trip)
    v_trip, s_trip = first.twist.twist.linear.x, _stamp(first)
    wait_until(lambda: any(_stamp(m) >= s_trip + 0.5 for _, m in odom.items), 30,
               "odometry 0.5 s of simulated time after the trip")
    v_later = next(m.twist.twist.linear.x for _, m in odom.items if _stamp(m) >= s_trip + 0.5)
    # braking at up to 8 m/s^2 for 0.5 s less the servo lag: well over 1 m/s slower (or stopped where an
    # event froze the car), and the clock never runs back, a freeze included
    assert v_later < v_trip - 1.0, (v_trip, v_later)
    stamps = [_stamp(m) for _, m in odom.items]
    assert all(b >= a for a, b in zip(stamps, stamps[1:])), "the odometry's stamps ran back"
    # commands again: the watchdog releases and the simulation goes on
    commands = listener.publisher(AckermannDriveStamped, "/drive")
    for _ in range(10):
        msg = AckermannDriveStamped()
        msg.drive.speed = 1.0
        commands.publish(msg)
        time.sleep(0.02)
    wait_until(lambda: any(json.loads(m.data)["kind"] == "watchdog_release" for _, m in events.items), 3,
               "the watchdog's release")
    assert sim.popen.poll() is None, sim.text()
    assert sim.stop(signal.SIGTERM) == 0, sim.text()
    assert "watchdog_release: commands again" in sim.text()


@pytest.mark.slow
def test_three_laps_through_dds_match_vpbo_race_and_the_lap_log_is_told(graph, tmp_path: Path) -> None:
    domain, listener, procs = graph
    env = ros_env(domain)
    run = tmp_path / "car-run"
    # ask: the run's first proposal, the shipped θ
    subprocess.run(VPBO + ["ask", str(run), "--track", "four_corners"], check=True, env=env, cwd=tmp_path,
                   capture_output=True)
    proposal = run / "proposals" / "0001.json"
    # the same θ on the simulator, in process
    race_out = tmp_path / "race"
    done = subprocess.run(VPBO + ["race", "--track", "four_corners", "--params", str(proposal), "--laps", "3",
                                  "--out", str(race_out), "--quiet"], env=env, cwd=tmp_path, capture_output=True)
    assert done.returncode == 0, done.stderr.decode()
    race_laps = [lap["lap_time"] for lap in json.loads((race_out / "summary.json").read_text())["laps"]]
    # drive: sim-node and drive as processes, 3 laps
    laps = listener.record(String, "/sim/lap")
    # at half real time on the simulated clock: headroom for a loaded machine (2 cores, shared)
    sim = start(["sim-node", "--laps", "3", "--out", str(tmp_path / "sim.json"), "--ros-args", "-p",
                 "real_time_factor:=0.5", "-p", "publish_clock:=true", "-p", "drive_timeout:=1.0"],
                domain, tmp_path / "sim.log", tmp_path)
    procs.append(sim)
    drive = start(["drive", "--track", "four_corners", "--params", str(proposal), "--laps", "3", "--out",
                   str(tmp_path / "drive_out"), "--ros-args", "-p", "odom_topic:=/ego_racecar/odom",
                   "-p", "start_enabled:=true", "-p", "speed_cap:=20.0", "-p", "use_sim_time:=true"],
                  domain, tmp_path / "drive.log", tmp_path)
    procs.append(drive)
    assert sim.popen.wait(180) == 0, sim.text()
    assert drive.popen.wait(30) == 0, drive.text()
    sim_laps = [lap["lap_time"] for lap in json.loads((tmp_path / "sim.json").read_text())["laps"]]
    assert [json.loads(m.data)["lap_time"] for _, m in laps.items] == pytest.approx(sim_laps), laps.items
    assert len(sim_laps) == 3
    for ros_lap, race_lap in zip(sim_laps, race_laps):
        assert ros_lap == pytest.approx(race_lap, rel=0.02), (sim_laps, race_laps)
    summary = json.loads((tmp_path / "drive_out" / "summary.json").read_text())
    # the drive node's own lap times (from the odometry stamps) agree with the simulator's
    assert summary_laps(summary) == pytest.approx(sim_laps, abs=0.03), (summary_laps(summary), sim_laps)
    # ready before the first odometry: no tick paid for a compilation (5-40 s; a tick takes milliseconds)
    assert summary["solve_time"]["max"] < 2.0, summary["solve_time"]
    text = drive.text()
    assert text.index("planner ready") < text.index("released")
    # tell: the lap log scores as the run's evaluation
    told = subprocess.run(VPBO + ["tell", str(run), "0001", "--lap-log", str(tmp_path / "drive_out" / "laps.csv")],
                          env=env, cwd=tmp_path, capture_output=True)
    assert told.returncode == 0, told.stderr.decode()
    record = json.loads((run / "evaluations.jsonl").read_text().splitlines()[-1])
    assert record["status"] == "ok", record
    assert record["lap_times"] == pytest.approx(summary_laps(summary), abs=0.03), (record, summary_laps(summary))


def summary_laps(summary: dict[str, object]) -> list[float]:
    """The lap times of a drive summary [s]."""
    return [float(lap["lap_time"]) for lap in summary["laps"]]  # type: ignore[index, union-attr]


# ----------------------------------------------------------------------------- bad input
def _bad_cases(tmp_path: Path) -> dict[str, tuple[list[str], str]]:
    (tmp_path / "bad.json").write_text("{ not json")
    (tmp_path / "car.yaml").write_text("mass: -3\n")
    (tmp_path / "ros.yaml").write_text("vpbo_drive: [\n")
    (tmp_path / "unknown.yaml").write_text("vpbo_drive:\n  ros__parameters:\n    track: oval\n    spead_cap: 2.0\n")
    return {
        "params": (["--track", "four_corners", "--params", str(tmp_path / "bad.json")], "bad.json"),
        "track": (["--track", str(tmp_path / "nowhere.yaml")], "nowhere.yaml"),
        "vehicle": (["--track", "four_corners", "--vehicle", str(tmp_path / "car.yaml")], "mass"),
        "ros_params_file": (["--track", "four_corners", "--ros-args", "--params-file", str(tmp_path / "ros.yaml")],
                            "ros.yaml"),
        "unknown_parameter": (["--ros-args", "--params-file", str(tmp_path / "unknown.yaml")], "spead_cap"),
        "bad_value": (["--track", "four_corners", "--ros-args", "-p", "speed_scale:=2.0"], "speed_scale"),
    }


def test_bad_input_fails_in_one_line_before_anything_is_published(graph, tmp_path: Path) -> None:
    domain, listener, _ = graph
    drive = listener.record(AckermannDriveStamped, "/drive")
    lap = listener.record(String, "/vpbo/lap")
    for name, (args, needle) in _bad_cases(tmp_path).items():
        done = subprocess.run(VPBO + ["drive", *args], env=ros_env(domain), cwd=tmp_path, capture_output=True,
                              timeout=120)
        err = done.stderr.decode().strip().splitlines()
        assert done.returncode == 2, (name, done.stderr.decode())
        assert len(err) == 1 and err[0].startswith("vpbo: error: ") and needle in err[0], (name, err)
    time.sleep(0.3)
    assert not drive.items and not lap.items


def test_without_ros_one_line_and_a_non_zero_exit(tmp_path: Path) -> None:
    hide = ("import sys; sys.modules.update({m: None for m in ('rclpy', 'ackermann_msgs')}); "
            "from vpbo.cli import main; sys.argv[0] = 'vpbo'; main()")
    for command in (["drive", "--track", "four_corners"], ["sim-node"]):
        done = subprocess.run([sys.executable, "-c", hide, *command], capture_output=True, timeout=120)
        err = done.stderr.decode().strip().splitlines()
        assert done.returncode == 2
        assert len(err) == 1 and err[0].startswith("vpbo: error: ROS 2 is not available"), err


# ----------------------------------------------------------------------------- in process
def _in_process_drive(listener: Listener, tmp_path: Path, controller_for) -> tuple[object, object]:  # type: ignore[no-untyped-def]
    """A DriveNode on the listener's domain (its own context), with the controller ``controller_for(setup)``."""
    from vpbo.integrations.ros2 import DriveNode, DriveSettings
    from vpbo.integrations.ros2._ros import require_ros
    from vpbo.race import make_setup
    from vpbo.track import load_track

    ros = require_ros()
    settings = DriveSettings(track="four_corners", odom_topic="/odom", pose_point="cg", speed_cap=4.0,
                             start_enabled=True, out=str(tmp_path / "out"))
    setup = make_setup(load_track("four_corners"))
    node = rclpy.create_node("vpbo_drive", context=listener.context)
    return DriveNode(ros=ros, node=node, settings=settings, setup=setup, controller=controller_for(setup)), node


def test_a_failing_solver_falls_back_as_in_the_runner_and_is_counted(graph, tmp_path: Path) -> None:
    from vpbo.planner.theta import default_params
    from vpbo.race import make_controller

    _, listener, _ = graph
    car = OdometrySource(listener)
    fallbacks = listener.record(Int64, "/vpbo/fallbacks")
    planners = []

    def build(setup):  # type: ignore[no-untyped-def]
        planner = make_controller(setup, default_params("vpmpcc").theta)
        planners.append(planner)
        return planner

    drive, node = _in_process_drive(listener, tmp_path, build)
    planner = planners[0]
    from vpbo.integrations.ros2 import _ros
    from vpbo.integrations.ros2.drive import drive_loop

    # drive until 2.5 m/s, then every solve fails
    _ros.spin(drive.ros, node, lambda: "fast" if car.sim.state.vx >= 2.5 else None)
    real = planner._solver.solve

    def broken(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise RuntimeError("injected solver failure")

    planner._solver.solve = broken
    before, first = drive.fallbacks, drive.ticks
    n = planner.spec.max_failures + 3
    status, reason = drive_loop(drive, lambda: "done" if drive.ticks >= first + n else None)
    planner._solver.solve = real
    assert status == 0 and reason == "done"
    assert drive.fallbacks - before == drive.ticks - first >= n
    time.sleep(0.2)
    assert fallbacks.items[-1][1].data == drive.fallbacks
    stats = planner.stats
    # the runner's fallback: the shifted plan, then braking after max_failures failures in a row
    assert stats.failures == drive.fallbacks and stats.brakes == stats.failures - planner.spec.max_failures + 1
    node.destroy_node()


def test_an_exception_in_the_node_publishes_a_stop_and_exits_non_zero(graph, tmp_path: Path) -> None:
    from vpbo.integrations.ros2.drive import drive_loop
    from vpbo.race import make_controller

    _, listener, _ = graph
    car = OdometrySource(listener)

    class Exploding:
        """VTAPP until the car does 2 m/s, then a bug."""

        name = "exploding"

        def __init__(self, setup) -> None:  # type: ignore[no-untyped-def]
            self.inner = make_controller(dataclasses.replace(setup, planner="vtapp"))

        def reset(self, obs) -> None:  # type: ignore[no-untyped-def]
            self.inner.reset(obs)

        def step(self, obs):  # type: ignore[no-untyped-def]
            if obs.vx > 2.0:
                raise ZeroDivisionError("a bug in the controller")
            return self.inner.step(obs)

    drive, node = _in_process_drive(listener, tmp_path, Exploding)
    status, reason = drive_loop(drive, lambda: None)
    assert status == 1 and "ZeroDivisionError: a bug in the controller" in reason
    time.sleep(0.3)
    assert car.drive.items[-1][1].drive.speed == 0.0
    assert max(m.drive.speed for _, m in car.drive.items) > 2.0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["stopped"].startswith("exception")
    node.destroy_node()
