"""The settings of ``vpbo drive`` and ``vpbo sim-node``: every one a ROS parameter with a default.

Each field of :class:`DriveSettings` and :class:`SimNodeSettings` is declared on the node as a
ROS parameter of the same name, its description taken from the field's ``doc``; a ROS parameter
file (``--ros-args --params-file FILE``, the node named ``vpbo_drive`` or ``vpbo_sim``, or
``/**``) and ``-p name:=value`` set them. Values are checked here, strictly: a wrong type, a
value out of range or a parameter the node does not know is a :class:`~vpbo.errors.ConfigError`
naming it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from vpbo._config import from_mapping
from vpbo.errors import ConfigError, show

__all__ = ["DriveSettings", "SimNodeSettings", "parameter_docs", "settings_from_values"]


def _doc(default: Any, text: str) -> Any:
    return field(default=default, metadata={"doc": text})


POSE_POINTS = ("cg", "rear_axle")
"""Where an odometry pose sits on the car: the centre of gravity or the rear-axle centre."""


@dataclass(frozen=True)
class DriveSettings:
    """Settings of the driving node (``vpbo drive``); each field's ``doc`` is its description."""

    track: str = _doc("", "Track file or built-in name (required); the map frame of the odometry is the track's.")
    params: str = _doc("", "Params file of θ (best.json of `vpbo tune`, a proposal of `vpbo ask`); "
                           "empty: the shipped θ.")
    vehicle: str = _doc("f1tenth", "Vehicle preset name or a vehicle YAML file.")
    planner: str = _doc("", "vpmpcc, mpcc or vtapp; empty: the params file's planner, else vpmpcc.")
    margin: float = _doc(0.3, "Clearance of the reference line from the boundaries beyond half the car width [m].")
    smooth: float = _doc(0.0, "Smoothing tolerance of a noisy centerline [m]; 0: the track file's own.")
    latency: float = _doc(0.0, "Actuation delay the planner plans for [s] (as `vpbo race --latency`).")
    compile: bool = _doc(True, "Use the compiled planner (cached C code); false: the CasADi functions.")
    odom_topic: str = _doc("/pf/pose/odom", "nav_msgs/Odometry giving the pose in the track's frame.")
    speed_topic: str = _doc("", "nav_msgs/Odometry giving the velocities (twist) where the stack splits them "
                                "(the VESC's /odom); empty: the twist of odom_topic.")
    pose_point: str = _doc("rear_axle", "Point of the car the odometry pose gives: rear_axle (the F1TENTH "
                                        "base_link) or cg (the centre of gravity, as f1tenth_gym_ros and "
                                        "vpbo sim-node with pose_point cg).")
    drive_topic: str = _doc("/drive", "ackermann_msgs/AckermannDriveStamped commands published here.")
    drive_frame: str = _doc("base_link", "frame_id of the published commands.")
    enable_topic: str = _doc("/vpbo/enable", "std_msgs/Bool: true enables driving (and clears a hold), "
                                             "false disables it.")
    start_enabled: bool = _doc(False, "Drive from the start, without a message on enable_topic.")
    control_rate: float = _doc(20.0, "Rate of the planner and of the published commands [Hz].")
    speed_cap: float = _doc(2.0, "Largest commanded speed [m/s]; raise it once the car is trusted.")
    speed_scale: float = _doc(1.0, "Factor on the planner's speed before the cap, in (0, 1] [-].")
    odom_timeout: float = _doc(0.2, "Odometry (or speed) older than this holds the car at zero speed [s].")
    max_pose_jump: float = _doc(1.0, "A pose further than this from the previous one holds the car at zero "
                                     "speed [m].")
    laps: int = _doc(0, "Stop after this many laps, write the logs and exit; 0: drive until stopped.")
    out: str = _doc("drive_out", "Directory of the lap log (laps.csv, for `vpbo tell`), the lap records "
                                 "(laps.jsonl) and summary.json; empty: none written.")
    telemetry_ns: str = _doc("/vpbo", "Namespace of the telemetry topics: <ns>/lap (std_msgs/String, JSON "
                                      "per lap), <ns>/solve_time (std_msgs/Float64 per tick [s]), "
                                      "<ns>/fallbacks (std_msgs/Int64, the count so far).")

    def __post_init__(self) -> None:
        _check_positive(self, "control_rate", "odom_timeout", "max_pose_jump", "speed_cap")
        _check_nonnegative(self, "margin", "smooth", "latency")
        if not 0.0 < self.speed_scale <= 1.0:
            raise ConfigError(f"parameter speed_scale: must be in (0, 1], got {show(self.speed_scale)}")
        if self.laps < 0:
            raise ConfigError(f"parameter laps: must be >= 0, got {self.laps}")
        if self.pose_point not in POSE_POINTS:
            raise ConfigError(f"parameter pose_point: must be one of {', '.join(POSE_POINTS)}, "
                              f"got {show(self.pose_point)}")
        if not self.track:
            raise ConfigError("parameter track: no track given (--track, or -p track:=NAME_OR_FILE)")
        _check_topics(self, "odom_topic", "drive_topic", "enable_topic")

    @property
    def control_period(self) -> float:
        """``1 / control_rate`` [s]."""
        return 1.0 / self.control_rate


@dataclass(frozen=True)
class SimNodeSettings:
    """Settings of the simulator node (``vpbo sim-node``); each field's ``doc`` is its description."""

    track: str = _doc("four_corners", "Track file or built-in name.")
    vehicle: str = _doc("f1tenth", "Vehicle preset name or a vehicle YAML file.")
    start: str = _doc("raceline", "Start pose: on the minimum-curvature reference line (raceline, as `vpbo "
                                  "race` for vpmpcc and vtapp) or on the centerline (centerline, as for mpcc), "
                                  "at its start, heading along it.")
    margin: float = _doc(0.3, "Clearance of the reference line of the start pose [m] (as drive's margin).")
    rate: float = _doc(100.0, "Simulation and odometry rate [Hz] (of the wall clock).")
    real_time_factor: float = _doc(1.0, "Simulated seconds per wall-clock second; below 1 gives a loaded machine "
                                        "headroom (with publish_clock, and use_sim_time true on the other nodes).")
    publish_clock: bool = _doc(False, "Publish the simulated time on /clock (rosgraph_msgs/Clock) at every step, "
                                      "for nodes with use_sim_time true.")
    odom_topic: str = _doc("/ego_racecar/odom", "nav_msgs/Odometry published here (the simulator bridge's name).")
    pose_point: str = _doc("rear_axle", "Point of the car the published pose gives: rear_axle or cg.")
    map_frame: str = _doc("map", "frame_id of the odometry.")
    base_frame: str = _doc("ego_racecar/base_link", "child_frame_id of the odometry.")
    drive_topic: str = _doc("/drive", "ackermann_msgs/AckermannDriveStamped consumed here.")
    drive_timeout: float = _doc(0.25, "Watchdog: without a command for this long the car brakes to a stop [s].")
    latency: float = _doc(0.0, "Actuation delay of the simulated car [s].")
    odom_latency: float = _doc(0.0, "Delay of every odometry message before it is published [s].")
    noise_pos: float = _doc(0.0, "Standard deviation of the noise on the published position [m].")
    noise_yaw: float = _doc(0.0, "Standard deviation of the noise on the published yaw [rad].")
    noise_speed: float = _doc(0.0, "Standard deviation of the noise on the published velocities [m/s].")
    seed: int = _doc(0, "Seed of the noise.")
    laps: int = _doc(0, "Stop after this many laps (write out, exit 0); 0: run until stopped.")
    lap_topic: str = _doc("/sim/lap", "std_msgs/String: a JSON record per lap (index, lap time [s]).")
    event_topic: str = _doc("/sim/events", "std_msgs/String: watchdog trips and releases, off-track, spin.")
    out: str = _doc("", "File of the run's JSON summary (laps, watchdog trips, events), written at exit; "
                        "empty: none.")

    def __post_init__(self) -> None:
        _check_positive(self, "rate", "drive_timeout", "real_time_factor")
        _check_nonnegative(self, "margin", "latency", "odom_latency", "noise_pos", "noise_yaw", "noise_speed")
        if self.latency >= 1.0:
            raise ConfigError(f"parameter latency: must be below 1 s, got {self.latency}")
        if self.start not in ("raceline", "centerline"):
            raise ConfigError(f"parameter start: must be raceline or centerline, got {show(self.start)}")
        if self.pose_point not in POSE_POINTS:
            raise ConfigError(f"parameter pose_point: must be one of {', '.join(POSE_POINTS)}, "
                              f"got {show(self.pose_point)}")
        if self.laps < 0:
            raise ConfigError(f"parameter laps: must be >= 0, got {self.laps}")
        _check_topics(self, "odom_topic", "drive_topic", "lap_topic", "event_topic")


def _check_positive(obj: Any, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (math.isfinite(value) and value > 0.0):
            raise ConfigError(f"parameter {name}: must be positive, got {show(value)}")


def _check_nonnegative(obj: Any, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (math.isfinite(value) and value >= 0.0):
            raise ConfigError(f"parameter {name}: must be >= 0, got {show(value)}")


def _check_topics(obj: Any, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not value or any(c.isspace() for c in value):
            raise ConfigError(f"parameter {name}: not a topic name: {show(value)}")


def parameter_docs(cls: type[DriveSettings] | type[SimNodeSettings]) -> list[tuple[str, Any, str]]:
    """``(name, default, description)`` of every parameter of ``cls``, in declaration order."""
    return [(f.name, f.default, f.metadata["doc"]) for f in dataclasses.fields(cls)]


def settings_from_values(
    cls: type[DriveSettings] | type[SimNodeSettings], values: dict[str, Any], source: str = "parameters"
) -> Any:
    """Build ``cls`` from parameter values (unknown names and wrong types are errors naming them).

    Parameters
    ----------
    cls
        :class:`DriveSettings` or :class:`SimNodeSettings`.
    values
        Parameter name to value, as ROS gives them (integers where a float is expected are accepted).
    source
        Where the values come from, for messages.

    Raises
    ------
    ConfigError
        An unknown parameter, a wrong type or a value out of range.
    """
    try:
        return from_mapping(cls, values, source)
    except ConfigError as exc:
        text = str(exc)
        # "parameters: parameter speed_cap: ..." reads twice; keep one
        raise ConfigError(text.replace(f"{source}: parameter ", f"{source}: ")) from None
