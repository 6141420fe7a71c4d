"""``vpbo sim-node``: vpbo's simulator as a ROS 2 node, in the manner of f1tenth_gym_ros.

A timer at ``rate`` steps the :class:`~vpbo.sim.Simulator` by the wall time since the previous
step (at most three periods, so that a stalled machine slows the simulation down rather than
jumping it) times ``real_time_factor``, holding the latest ``ackermann_msgs/AckermannDriveStamped``
from the drive topic, and publishes ``nav_msgs/Odometry`` of the car (the pose of ``pose_point`` in the map frame, the
body-frame twist at that point), with the simulator's measurement noise and, when asked, each
message held back for ``odom_latency``; the stamps are the clock at the start plus the simulated
time, which ``publish_clock`` also publishes on ``/clock``. The car starts standing at the start of the reference
line, as in ``vpbo race``.

Watchdog: when no command has arrived for ``drive_timeout`` (wall-clock), the car brakes to a stop
(speed 0, the steering held) until commands come again; each trip and release is logged and
published on the event topic (JSON: ``kind``, simulated time ``t``, ``wall``, ``message``, and for
a trip ``since_command`` and ``since_command_sim``, the wall-clock and simulated time since the
last command [s]). Laps are counted on the centerline from the release (the first command with a
positive speed), in simulated time, as :func:`vpbo.race.run_race` counts them, and each is
published on the lap topic. A footprint off the track or a spin stops the car where it is (the
event is published); the node goes on publishing its odometry. With ``laps`` set the node exits
after that many laps, writing its summary to ``out``.
"""

from __future__ import annotations

import json
import time
from collections import deque
from types import SimpleNamespace
from typing import Any

from vpbo._config import atomic_write_text, to_jsonable
from vpbo.control import Command
from vpbo.integrations.ros2 import _ros
from vpbo.integrations.ros2.laps import LapCounter
from vpbo.integrations.ros2.odometry import pose_offset, quaternion_from_yaw, to_point
from vpbo.integrations.ros2.settings import SimNodeSettings, settings_from_values

__all__ = ["SimNode", "run_sim_node"]

NODE_NAME = "vpbo_sim"
"""Name of the simulator node (the key of its section in a ROS parameter file)."""


class SimNode:
    """The simulator node around an rclpy node.

    Parameters
    ----------
    ros
        :func:`~vpbo.integrations.ros2._ros.require_ros`'s namespace.
    node
        The rclpy node (parameters declared).
    settings
        The node's settings.
    simulator
        The plant, at its start pose.
    track
        The track (lap counting).
    """

    def __init__(self, *, ros: SimpleNamespace, node: Any, settings: SimNodeSettings, simulator: Any,
                 track: Any) -> None:
        self.ros, self.node, self.settings, self.sim = ros, node, settings, simulator
        self.log = node.get_logger()
        self.counter = LapCounter(track)
        self._offset = pose_offset(settings.pose_point, simulator.vehicle)
        self._command: tuple[float, float, float, float] | None = None  # arrival, speed, steering, sim time
        self._braking = True
        self._last_step: float | None = None
        self._epoch = node.get_clock().now().nanoseconds - int(1e9 * simulator.state.t)
        self._frozen: str | None = None
        self._t0 = 0.0  # simulated time before the simulator's last reset [s]: the node's clock never runs back
        self._queue: deque[tuple[float, Any]] = deque()
        self.laps: list[dict[str, float]] = []
        self.events: list[dict[str, Any]] = []
        self.finished: str | None = None
        self.watchdog_trips = 0
        reliable = ros.QoSProfile(depth=10)
        self.odom_pub = node.create_publisher(ros.Odometry, settings.odom_topic, reliable)
        self.lap_pub = node.create_publisher(ros.String, settings.lap_topic, reliable)
        self.event_pub = node.create_publisher(ros.String, settings.event_topic, reliable)
        self.clock_pub = node.create_publisher(ros.Clock, "/clock", reliable) if settings.publish_clock else None
        node.create_subscription(ros.AckermannDriveStamped, settings.drive_topic, self._on_drive, ros.sensor_qos)
        self.timer = node.create_timer(1.0 / settings.rate, self._step)
        st = simulator.state
        self.log.info(f"ready: {track.name}, car at ({st.x:.2f}, {st.y:.2f}) m heading {st.psi:.3f} rad; odometry "
                      f"{settings.odom_topic} at {settings.rate:g} Hz, commands {settings.drive_topic}, watchdog "
                      f"{settings.drive_timeout:g} s")

    def _on_drive(self, msg: Any) -> None:
        self._command = (time.monotonic(), float(msg.drive.speed), float(msg.drive.steering_angle),
                         self._clock())

    def _clock(self) -> float:
        """The simulated time since the start [s], which a freeze (a reset of the simulator) does not set back."""
        return self._t0 + float(self.sim.state.t)

    def _event(self, kind: str, text: str, **extra: float) -> None:
        record = {"kind": kind, "t": self._clock(), "wall": time.time(), "message": text, **extra}
        self.events.append(record)
        self.event_pub.publish(self.ros.String(data=json.dumps(record)))
        # rclpy binds one severity to each call site: one call per severity
        if kind == "watchdog_release":
            self.log.info(f"{kind}: {text}")
        else:
            self.log.warning(f"{kind}: {text}")

    def _step(self) -> None:
        now = time.monotonic()
        period = 1.0 / self.settings.rate
        dt = period if self._last_step is None else min(now - self._last_step, 3.0 * period)
        if dt < 0.05 * period:
            return
        self._last_step = now
        dt *= self.settings.real_time_factor
        cmd = self._command
        steer = cmd[2] if cmd is not None else 0.0
        fresh = cmd is not None and now - cmd[0] <= self.settings.drive_timeout
        if fresh and self._braking:
            self._braking = False
            if self.watchdog_trips:
                self._event("watchdog_release", "commands again")
        elif not fresh and not self._braking:
            self._braking = True
            self.watchdog_trips += 1
            assert cmd is not None
            self._event("watchdog", f"no command for {now - cmd[0]:.3f} s (drive_timeout "
                                    f"{self.settings.drive_timeout:g} s): braking",
                        since_command=now - cmd[0], since_command_sim=self._clock() - cmd[3])
        command = Command(cmd[1] if fresh and cmd is not None else 0.0, steer)
        if self._frozen is None:
            res = self.sim.step(command, dt)
            if res.event is not None:
                self._frozen = res.event.kind
                self._event(res.event.kind, res.event.message)
                st = self.sim.state
                self._t0 += st.t  # the reset starts the simulator's time at 0; the node's clock goes on
                self.sim.reset(st.x, st.y, st.psi, v=0.0)
        else:
            self._t0 += dt  # frozen: the car stands, and the clock runs on
        st = self.sim.state
        if not self.counter.started and command.v > 0.0:
            self.counter.start(st.t, st.x, st.y)
            self.log.info(f"released at t = {st.t:.3f} s: laps count from here")
        elif self.counter.started and self._frozen is None:
            done = self.counter.update(st.t, st.x, st.y)
            if done is not None:
                record = {"lap": done.index, "lap_time": done.lap_time, "t": done.t}
                self.laps.append(record)
                self.lap_pub.publish(self.ros.String(data=json.dumps(record)))
                self.log.info(f"lap {done.index + 1}: {done.lap_time:.3f} s")
                if self.settings.laps and len(self.laps) >= self.settings.laps:
                    self.finished = f"{self.settings.laps} laps done"
        if self.clock_pub is not None:
            clock = self.ros.Clock()
            clock.clock.sec, clock.clock.nanosec = divmod(self._epoch + int(1e9 * self._clock()), 1_000_000_000)
            self.clock_pub.publish(clock)
        self._publish_odometry(now)

    def _publish_odometry(self, now: float) -> None:
        obs = self.sim.observe()
        x, y, vy = to_point(obs.x, obs.y, obs.psi, obs.vy, obs.yaw_rate, self._offset)
        msg = self.ros.Odometry()
        msg.header.frame_id = self.settings.map_frame
        msg.child_frame_id = self.settings.base_frame
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(x), float(y)
        qx, qy, qz, qw = quaternion_from_yaw(obs.psi)
        o = msg.pose.pose.orientation
        o.x, o.y, o.z, o.w = qx, qy, qz, qw
        tw = msg.twist.twist
        tw.linear.x, tw.linear.y, tw.angular.z = float(obs.vx), float(vy), float(obs.yaw_rate)
        msg.header.stamp.sec, ns = divmod(self._epoch + int(1e9 * (self._t0 + obs.t)), 1_000_000_000)
        msg.header.stamp.nanosec = ns
        if self.settings.odom_latency > 0.0:
            self._queue.append((now + self.settings.odom_latency, msg))
            while self._queue and self._queue[0][0] <= now + 1e-4:
                self.odom_pub.publish(self._queue.popleft()[1])
            return
        self.odom_pub.publish(msg)

    def summary(self, reason: str) -> dict[str, Any]:
        """The run: laps (simulated time [s]), watchdog trips, events, simulated and wall time."""
        return {"stopped": reason, "laps": self.laps, "watchdog_trips": self.watchdog_trips, "events": self.events,
                "sim_time": self._clock(), "frozen": self._frozen}


def run_sim_node(args: list[str], given: dict[str, Any] | None = None) -> int:
    """Run the simulator node until a signal or its laps; the exit status.

    Parameters
    ----------
    args
        ROS arguments (``--ros-args ...``).
    given
        Parameter values from the command line (over the parameter files), ``None`` for unset.

    Raises
    ------
    VpboError
        ROS missing, a bad argument, parameter or file, before anything is published.
    """
    from vpbo.race import SetupOptions, make_setup
    from vpbo.sim import SimConfig, Simulator
    from vpbo.track import load_track
    from vpbo.vehicle import VehicleParams

    ros = _ros.require_ros()
    node = _ros.create_node(ros, NODE_NAME, args, given or {})
    signals = _ros.StopSignals()
    try:
        s = _ros.declare_settings(ros, node, SimNodeSettings,
                                  lambda v: settings_from_values(SimNodeSettings, v, NODE_NAME))
        if s.out:
            from pathlib import Path

            from vpbo.export import check_output_directory

            check_output_directory(Path(s.out).parent)
        vehicle = VehicleParams.load(s.vehicle)
        track = load_track(s.track)
        setup = make_setup(track, "mpcc" if s.start == "centerline" else "vpmpcc", vehicle,
                           options=SetupOptions(raceline_margin=s.margin))
        config = SimConfig(latency=s.latency, noise_pos=s.noise_pos, noise_yaw=s.noise_yaw,
                           noise_speed=s.noise_speed, seed=s.seed)
        sim = Simulator(vehicle, track, config)
        curve = setup.reference.curve
        p0 = curve.position(0.0)
        sim.reset(float(p0[0]), float(p0[1]), float(curve.heading(0.0)))
        simnode = SimNode(ros=ros, node=node, settings=s, simulator=sim, track=track)
        status = 0
        try:
            reason = _ros.spin(ros, node, lambda: signals.reason or simnode.finished, period=0.005)
        except Exception as exc:
            status, reason = 1, f"exception: {type(exc).__name__}: {exc}"
            node.get_logger().error(reason)
        simnode.timer.cancel()
        node.get_logger().info(f"stopped ({reason}) after {len(simnode.laps)} laps")
        if s.out:
            atomic_write_text(s.out, json.dumps(to_jsonable(simnode.summary(reason)), indent=2) + "\n")
        return status
    finally:
        signals.restore()
        _ros.shutdown(ros, node)
