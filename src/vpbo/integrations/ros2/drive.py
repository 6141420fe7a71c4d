"""``vpbo drive``: the tuned planner as a ROS 2 node that drives the car.

Start-up, in this order, before anything is subscribed or published: the parameters
(:class:`~vpbo.integrations.ros2.settings.DriveSettings`), the track, the vehicle and the params
file are read and checked; the set-up is made and the planner built (compiled, or loaded from the
solver cache) and run once at the start pose, so that the first odometry finds it ready. Then the
node subscribes to the odometry (and the speed topic, and the enable topic) and publishes an
``ackermann_msgs/AckermannDriveStamped`` on the drive topic from a timer at the control rate:

* not enabled: zero speed, zero steering, nothing else (the planner idles);
* enabled, odometry fresh, no hold: the planner's command for the latest odometry, its speed
  scaled by ``speed_scale`` and capped at ``speed_cap``; a failed solve falls back as in
  :func:`vpbo.race.run_race` (the planner applies the shifted previous plan, and brakes after
  ``max_failures`` failures in a row), counted in the telemetry;
* a hold (:mod:`~vpbo.integrations.ros2.safety`: stale odometry, a pose jump, the laps done):
  zero speed, steering held, until ``true`` on the enable topic.

SIGINT, SIGTERM, the laps done or an exception end the node; every way out publishes a stop
(zero speed, three times) before the node goes. Per lap it logs and publishes (``<ns>/lap``) the
Table II figures, and rewrites ``<out>/laps.csv``, the lap log of the run since the release,
which ``vpbo tell RUN ID --lap-log`` scores; ``<out>/summary.json`` at exit adds the latency from
odometry arrival to command publication beside the planner's own tick.
"""

from __future__ import annotations

import json
import math
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from vpbo._config import atomic_write_text, to_jsonable
from vpbo.control import Controller, Observation
from vpbo.errors import ConfigError
from vpbo.integrations.ros2 import _ros
from vpbo.integrations.ros2.laps import RunRecorder, lap_json
from vpbo.integrations.ros2.odometry import SteeringEstimate, YawTracker, pose_offset, to_cg, yaw_from_quaternion
from vpbo.integrations.ros2.safety import Mode, Supervisor, limit_speed
from vpbo.integrations.ros2.settings import DriveSettings, settings_from_values

__all__ = ["DriveNode", "drive_loop", "load_drive", "run_drive"]

START_TOLERANCE = 0.5
"""Distance from the start of the reference line [m] beyond which the release is warned of."""

NODE_NAME = "vpbo_drive"
"""Name of the driving node (the key of its section in a ROS parameter file)."""


def _stamp(msg: Any) -> float:
    return float(msg.header.stamp.sec) + 1e-9 * float(msg.header.stamp.nanosec)


def _percentiles(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"p50": None, "p99": None, "mean": None, "max": None, "count": 0}
    a = np.asarray(values, dtype=float)
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "mean": float(a.mean()),
            "max": float(a.max()), "count": int(a.size)}


class DriveNode:
    """The driving node around an rclpy node and a ready controller.

    Parameters
    ----------
    ros
        :func:`~vpbo.integrations.ros2._ros.require_ros`'s namespace.
    node
        The rclpy node (parameters declared).
    settings
        The node's settings.
    setup
        The :class:`~vpbo.race.RaceSetup` (track, reference line, vehicle, limits).
    controller
        The controller, already built and warmed up.
    context
        JSON-ready description of the run written into ``summary.json`` (θ, files).
    """

    def __init__(self, *, ros: SimpleNamespace, node: Any, settings: DriveSettings, setup: Any,
                 controller: Controller, context: dict[str, Any] | None = None) -> None:
        self.ros, self.node, self.settings, self.setup, self.controller = ros, node, settings, setup, controller
        self.context = context or {}
        self.log = node.get_logger()
        s = settings
        self.supervisor = Supervisor(odom_timeout=s.odom_timeout, max_pose_jump=s.max_pose_jump,
                                     start_enabled=s.start_enabled, separate_speed=bool(s.speed_topic))
        self.recorder = RunRecorder(setup.track, setup.reference)
        self.steering = SteeringEstimate(setup.vehicle)
        self._yaw = YawTracker()
        self._offset = pose_offset(s.pose_point, setup.vehicle)
        self._pose: tuple[float, float, float, float, float] | None = None  # arrival, stamp, x, y, psi (CG)
        self._twist: tuple[float, float, float] | None = None  # vx, vy (pose point), r
        self._hold_delta = 0.0
        self._mode: Mode | None = None
        self._reason_logged: str | None = None
        self.finished: str | None = None
        self.latency: list[float] = []
        self.odom_age: list[float] = []
        self.tick_wall: list[float] = []
        self.publish_wall: list[float] = []
        self.solve_times: list[float] = []
        self.fallbacks = 0
        self.ticks = 0
        self.out = Path(s.out) if s.out else None
        if self.out is not None:
            self.out.mkdir(parents=True, exist_ok=True)
            (self.out / "laps.jsonl").write_text("", encoding="utf-8")
        ns = s.telemetry_ns.rstrip("/")
        reliable = ros.QoSProfile(depth=10)
        self.drive_pub = node.create_publisher(ros.AckermannDriveStamped, s.drive_topic, reliable)
        self.lap_pub = node.create_publisher(ros.String, f"{ns}/lap", reliable)
        self.solve_pub = node.create_publisher(ros.Float64, f"{ns}/solve_time", reliable)
        self.fallback_pub = node.create_publisher(ros.Int64, f"{ns}/fallbacks", reliable)
        node.create_subscription(ros.Odometry, s.odom_topic, self._on_odom, ros.sensor_qos)
        if s.speed_topic:
            node.create_subscription(ros.Odometry, s.speed_topic, self._on_speed, ros.sensor_qos)
        node.create_subscription(ros.Bool, s.enable_topic, self._on_enable, reliable)
        self.timer = node.create_timer(s.control_period, self._tick)
        state = "enabled" if s.start_enabled else f"disabled until true on {s.enable_topic}"
        self.log.info(f"ready: {setup.planner} on {setup.track.name}, odometry {s.odom_topic}"
                      + (f", speed {s.speed_topic}" if s.speed_topic else "")
                      + f", commands {s.drive_topic} at {s.control_rate:g} Hz, speed cap {s.speed_cap:g} m/s"
                      + f" x {s.speed_scale:g}; {state}")

    # ------------------------------------------------------------------ inputs
    def _on_odom(self, msg: Any) -> None:
        now = time.monotonic()
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        psi = self._yaw(yaw_from_quaternion(q.x, q.y, q.z, q.w))
        tw = msg.twist.twist
        twist = (float(tw.linear.x), float(tw.linear.y), float(tw.angular.z))
        if not self.settings.speed_topic:
            self._twist = twist
        r = self._twist[2] if self._twist is not None else 0.0
        x, y, _ = to_cg(float(p.x), float(p.y), psi, 0.0, r, self._offset)
        jump = self.supervisor.on_pose(now, x, y)
        if jump is not None:
            self.log.warning(f"hold: {jump}")
        self._pose = (now, _stamp(msg), x, y, psi)
        if self._twist is not None:
            vx, vy_point, r = self._twist
            vy = vy_point + self._offset * r
            lap = self.recorder.add_odometry(self._pose[1], x, y, psi, vx, vy, r)
            if lap is not None:
                self._lap_done(lap)

    def _on_speed(self, msg: Any) -> None:
        tw = msg.twist.twist
        self._twist = (float(tw.linear.x), float(tw.linear.y), float(tw.angular.z))
        self.supervisor.on_speed(time.monotonic())

    def _on_enable(self, msg: Any) -> None:
        self.log.info(f"enable {bool(msg.data)}: {self.supervisor.on_enable(bool(msg.data), time.monotonic())}")
        self._reason_logged = None

    # ------------------------------------------------------------------ the tick
    def observation(self, now: float) -> Observation:
        """The controller's observation of the CG from the latest odometry (time: its stamp [s])."""
        assert self._pose is not None and self._twist is not None
        _, stamp, x, y, psi = self._pose
        vx, vy_point, r = self._twist
        t0 = self.recorder.t0 if self.recorder.t0 is not None else stamp
        return Observation(t=stamp - t0, x=x, y=y, psi=psi, vx=vx, vy=vy_point + self._offset * r, yaw_rate=r,
                           delta=self.steering.at(now))

    def _publish(self, v: float, delta: float) -> None:
        msg = self.ros.AckermannDriveStamped()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id = self.settings.drive_frame
        msg.drive.speed = float(v)
        msg.drive.steering_angle = float(delta)
        self.drive_pub.publish(msg)
        self.steering.command(time.monotonic(), float(delta))

    def _tick(self) -> None:
        now = time.monotonic()
        if self.finished is not None:
            self._publish(0.0, self._hold_delta)
            return
        mode = self.supervisor.mode(now)
        if mode is Mode.DISABLED:
            self._enter(mode, "not enabled")
            self._hold_delta = 0.0
            self._publish(0.0, 0.0)
            return
        if mode is Mode.HOLD or self._pose is None or self._twist is None:
            self._enter(Mode.HOLD, self.supervisor.hold_reason or self.supervisor.stale(now) or "no speed yet")
            self._publish(0.0, self._hold_delta)
            return
        if self._mode is not Mode.DRIVE:
            if not self.recorder.released:
                self.recorder.release(self._pose[1])
                self.log.info("released: the run's time and laps count from here")
                p0 = self.setup.reference.curve.position(0.0)
                away = math.hypot(self._pose[2] - float(p0[0]), self._pose[3] - float(p0[1]))
                if away > START_TOLERANCE:
                    self.log.warning(f"the car is {away:.2f} m from the start of the reference line: the lap log "
                                  "counts laps from the start line (check the frame and the start)")
            self.controller.reset(self.observation(now))
            self._enter(mode, "driving")
        arrival = self._pose[0]
        self.odom_age.append(now - arrival)
        obs = self.observation(now)
        out = self.controller.step(obs)
        v = limit_speed(out.command.v, scale=self.settings.speed_scale, cap=self.settings.speed_cap)
        delta = float(out.command.delta) if math.isfinite(out.command.delta) else self._hold_delta
        before = time.monotonic()
        self._publish(v, delta)
        published = time.monotonic()
        self.tick_wall.append(published - now)
        self.publish_wall.append(published - before)
        self._hold_delta = delta
        self.ticks += 1
        self.fallbacks += int(out.fallback)
        self.latency.append(published - arrival)
        self.solve_times.append(out.solve_time)
        self.recorder.add_tick(self._pose[1], v, delta, out.solve_time, out.cost, out.fallback)
        self.solve_pub.publish(self.ros.Float64(data=float(out.solve_time)))
        self.fallback_pub.publish(self.ros.Int64(data=self.fallbacks))
        if out.fallback and (self.fallbacks == 1 or self.fallbacks % 20 == 0):
            self.log.warning(f"fallback {self.fallbacks} (solver: {out.status}): the shifted previous plan")

    def _enter(self, mode: Mode, reason: str) -> None:
        if mode is self._mode and reason == self._reason_logged:
            return
        if mode is Mode.HOLD:
            self.log.warning(f"hold: zero speed ({reason}); publish true on {self.settings.enable_topic} to go on")
        elif mode is Mode.DISABLED:
            self.log.info("disabled: zero speed")
        self._mode, self._reason_logged = mode, reason

    # ------------------------------------------------------------------ laps and outputs
    def _lap_done(self, lap: Any) -> None:
        record = lap_json(lap, self.setup.limits.lap_time)
        text = json.dumps(to_jsonable(record))
        self.lap_pub.publish(self.ros.String(data=text))
        over = (lap.lap_time - self.setup.limits.lap_time) / lap.lap_time
        self.log.info(f"lap {lap.index + 1}: {lap.lap_time:.3f} s ({100 * over:.2f} % over the limits "
                      f"lap), mean vp {lap.mean_vp:.2f} m/s, max v {lap.max_speed:.2f} m/s, mean CT "
                      f"{1e3 * lap.mean_solve_time:.2f} ms, std ax {lap.std_ax:.2f} m/s2, fallbacks {lap.fallbacks}")
        if self.out is not None:
            with open(self.out / "laps.jsonl", "a", encoding="utf-8") as fh:
                fh.write(text + "\n")
            self.write_lap_log()
        if self.settings.laps and len(self.recorder.laps) >= self.settings.laps:
            self.supervisor.hold(f"{self.settings.laps} laps done")
            self.finished = f"{self.settings.laps} laps done"

    def write_lap_log(self) -> Path | None:
        """Rewrite ``<out>/laps.csv``, the lap log since the release; its path, or ``None``."""
        log = self.recorder.lap_log()
        if self.out is None or log is None:
            return None
        path = self.out / "laps.csv"
        log.write(path)
        return path

    def summary(self, reason: str) -> dict[str, Any]:
        """The run's record: laps, latency and solve-time percentiles [s], fallbacks, why it stopped."""
        return {
            "stopped": reason, "ticks": self.ticks, "fallbacks": self.fallbacks,
            "laps": [lap_json(lap, self.setup.limits.lap_time) for lap in self.recorder.laps],
            "latency": _percentiles(self.latency), "odom_age": _percentiles(self.odom_age),
            "tick": _percentiles(self.tick_wall), "publish": _percentiles(self.publish_wall),
            "solve_time": _percentiles(self.solve_times),
            "limits_lap_time": self.setup.limits.lap_time, "settings": self.context.get("settings"),
            "run": {k: v for k, v in self.context.items() if k != "settings"},
        }

    def stop(self, reason: str) -> None:
        """Publish a stop (zero speed, the steering held) and write the outputs."""
        self.timer.cancel()
        msg = self.ros.AckermannDriveStamped()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id = self.settings.drive_frame
        msg.drive.speed = 0.0
        msg.drive.steering_angle = float(self._hold_delta)
        _ros.publish_for(self.drive_pub, msg)
        self.log.info(f"stopped ({reason}): zero speed published; {len(self.recorder.laps)} laps, "
                      f"{self.fallbacks} fallbacks in {self.ticks} ticks")
        if self.out is not None:
            self.write_lap_log()
            atomic_write_text(self.out / "summary.json",
                              json.dumps(to_jsonable(self.summary(reason)), indent=2) + "\n")


def _load_files(settings: DriveSettings) -> tuple[Any, Any, Any]:
    from vpbo.export import check_output_directory
    from vpbo.planner.theta import ParamsFile
    from vpbo.track import load_track
    from vpbo.vehicle import VehicleParams

    if settings.out:
        check_output_directory(settings.out)
    vehicle = VehicleParams.load(settings.vehicle)
    params = ParamsFile.load(settings.params) if settings.params else None
    planner = settings.planner or (params.planner if params else "vpmpcc")
    if params is not None and planner != "vtapp" and params.planner != planner:
        raise ConfigError(f"parameter planner: {settings.params} is for {params.planner}, not {planner}")
    track = load_track(settings.track, smooth=settings.smooth or None)
    return vehicle, params, track


def load_drive(settings: DriveSettings, files: tuple[Any, Any, Any] | None = None,
               ) -> tuple[Any, Controller, dict[str, Any]]:
    """The set-up, the ready controller (built and run once at the start pose) and the run's context.

    Parameters
    ----------
    settings
        The node's settings (track, vehicle, params file, planner, margin, latency, compile).
    files
        The vehicle, params file and track already read from ``settings``, or ``None`` to read them.

    Raises
    ------
    VpboError
        A bad track, vehicle or params file, or an output directory that cannot be written.
    """
    from vpbo.planner.theta import default_params
    from vpbo.race import SetupOptions, make_controller, make_setup

    vehicle, params, track = _load_files(settings) if files is None else files
    planner = settings.planner or (params.planner if params else "vpmpcc")
    setup = make_setup(track, planner, vehicle, options=SetupOptions(raceline_margin=settings.margin,
                                                                     latency=settings.latency))
    theta, source = None, "-"
    if planner != "vtapp":
        builtin = track.name if track.source == f"builtin:{track.name}" else None
        chosen = params or default_params(planner, builtin, vehicle)
        theta, source = chosen.theta, settings.params or f"shipped ({chosen.track or 'generic'})"
    controller = make_controller(setup, theta, compile=settings.compile)
    curve = setup.reference.curve
    p0, psi0 = curve.position(0.0), float(curve.heading(0.0))
    start = Observation(t=0.0, x=float(p0[0]), y=float(p0[1]), psi=psi0, vx=0.0)
    controller.reset(start)
    controller.step(start)
    controller.reset(start)
    context = {"track": track.name, "track_spec": settings.track, "planner": planner, "params": source,
               "theta": None if theta is None else theta.to_dict(),
               "settings": {k: getattr(settings, k) for k in DriveSettings.__dataclass_fields__}}
    return setup, controller, context


def drive_loop(drive: DriveNode, until: Callable[[], str | None]) -> tuple[int, str]:
    """Spin ``drive`` until ``until()`` or the node gives a reason, or a callback raises; then stop the car.

    Returns
    -------
    tuple of int and str
        The exit status (0, or 1 after an exception, which is logged with its traceback) and the
        reason of the stop.
    """
    try:
        reason = _ros.spin(drive.ros, drive.node, lambda: until() or drive.finished)
        status = 0
    except Exception as exc:
        status, reason = 1, f"exception: {type(exc).__name__}: {exc}"
        drive.log.error(f"{reason}\n{traceback.format_exc()}")
    drive.stop(reason)
    return status, reason


def run_drive(args: list[str], given: dict[str, Any] | None = None) -> int:
    """Run the driving node until it stops; the exit status (0: a signal or the laps done, 1: an exception).

    Parameters
    ----------
    args
        ROS arguments (``--ros-args ...``).
    given
        Parameter values from the command line (over the parameter files), ``None`` for unset.

    Raises
    ------
    VpboError
        ROS missing, a bad argument, parameter or file: before anything is published.
    """
    ros = _ros.require_ros()
    node = _ros.create_node(ros, NODE_NAME, args, given or {})
    signals = _ros.StopSignals()
    try:
        settings = _ros.declare_settings(ros, node, DriveSettings,
                                         lambda v: settings_from_values(DriveSettings, v, NODE_NAME))
        files = _load_files(settings)
        log = node.get_logger()
        log.info(f"set-up and planner for {settings.track} (compiling, or from the solver cache)")
        t0 = time.monotonic()
        setup, controller, context = load_drive(settings, files)
        log.info(f"planner ready in {time.monotonic() - t0:.1f} s")
        drive = DriveNode(ros=ros, node=node, settings=settings, setup=setup, controller=controller,
                          context=context)
        return drive_loop(drive, lambda: signals.reason)[0]
    finally:
        signals.restore()
        _ros.shutdown(ros, node)
