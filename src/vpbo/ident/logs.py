"""Driving logs for identification: what the car measured and what it was commanded.

A :class:`DriveLog` holds the measured pose and forward speed (from a localization filter or
the simulator) and the commands sent to the car, each with its own time stamps. Three sources:

* CSV files with the columns of :data:`CSV_COLUMNS` (``time,x,y,yaw,speed,v_cmd,delta_cmd``, the
  lap log of :mod:`vpbo.tuning.laplog` plus the two commands; other columns are ignored);
* the ``log.csv`` of ``vpbo race`` (or its output directory), read by its column names ``t``,
  ``x``, ``y``, ``psi``, ``vx``, ``v_cmd``, ``delta_cmd``;
* ROS bags (rosbag2 sqlite3 / MCAP, ROS 1) of ``nav_msgs/msg/Odometry`` and
  ``ackermann_msgs/msg/AckermannDriveStamped``, read with ``rosbags`` as ``vpbo lap-log`` does.

:meth:`DriveLog.resampled` puts the measurements on a uniform grid for the fit.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vpbo._config import read_text
from vpbo._config.tables import read_number_table
from vpbo.errors import LogError
from vpbo.tuning.bag import ODOMETRY, bag_path, odometry_sample, one_topic

__all__ = ["CSV_COLUMNS", "DRIVE", "MIN_DURATION", "DriveLog", "Grid", "load_log", "read_bag_log",
           "read_csv_log"]

CSV_COLUMNS: tuple[str, ...] = ("time", "x", "y", "yaw", "speed", "v_cmd", "delta_cmd")
"""Columns a CSV drive log must name (units s, m, m, rad, m/s, m/s, rad)."""

RACE_COLUMNS: dict[str, str] = {"t": "time", "psi": "yaw", "vx": "speed"}
"""How the columns of ``vpbo race``'s ``log.csv`` map onto :data:`CSV_COLUMNS`."""

DRIVE = "ackermann_msgs/msg/AckermannDriveStamped"
"""The message type of the drive commands read from bags."""

MIN_DURATION = 3.0
"""Shortest log accepted [s]."""

_ACKERMANN_DRIVE = """float32 steering_angle
float32 steering_angle_velocity
float32 speed
float32 acceleration
float32 jerk
"""
_ACKERMANN_STAMPED = """std_msgs/Header header
ackermann_msgs/AckermannDrive drive
"""


@dataclass(frozen=True)
class Grid:
    """Measurements on a uniform time grid.

    Attributes
    ----------
    dt
        Grid step [s].
    t
        Times [s], shape (N,).
    meas
        Measured ``[x, y, yaw, speed]`` at ``t`` [m, m, rad (continuous), m/s], shape (N, 4).
    """

    dt: float
    t: np.ndarray = field(repr=False)
    meas: np.ndarray = field(repr=False)


@dataclass(frozen=True)
class DriveLog:
    """A driving log: measured pose and speed, and the commands sent.

    Attributes
    ----------
    source
        Where it came from (for messages).
    t, x, y, yaw, speed
        Measurement times [s], position [m], heading [rad] and forward speed [m/s], shape (N,).
    cmd_t, cmd_v, cmd_delta
        Command times [s], commanded speed [m/s] and steering angle [rad], shape (M,); each
        command holds until the next.
    """

    source: str
    t: np.ndarray = field(repr=False)
    x: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    yaw: np.ndarray = field(repr=False)
    speed: np.ndarray = field(repr=False)
    cmd_t: np.ndarray = field(repr=False)
    cmd_v: np.ndarray = field(repr=False)
    cmd_delta: np.ndarray = field(repr=False)

    @property
    def duration(self) -> float:
        """Time the measurements span [s]."""
        return float(self.t[-1] - self.t[0])

    def check(self, min_duration: float = MIN_DURATION) -> DriveLog:
        """The log itself, after checking it is long enough and its times increase.

        Raises
        ------
        LogError
            Times that do not increase, a log shorter than ``min_duration``, no command before
            the last measurement.
        """
        for name, t in (("measurement", self.t), ("command", self.cmd_t)):
            if t.size and np.any(np.diff(t) <= 0):
                raise LogError(f"{self.source}: {name} times do not increase")
        if self.t.size < 2 or self.duration < min_duration:
            raise LogError(f"{self.source}: too short: {self.duration if self.t.size else 0.0:.2f} s of "
                           f"measurements, at least {min_duration:g} s needed")
        if self.cmd_t.size == 0 or self.cmd_t[0] >= self.t[-1]:
            raise LogError(f"{self.source}: no drive command during the measurements")
        return self

    def resampled(self, dt: float) -> Grid:
        """The measurements linearly interpolated onto a grid of step ``dt`` [s] from the first command on."""
        t0 = max(float(self.t[0]), float(self.cmd_t[0]))
        n = int(math.floor((float(self.t[-1]) - t0) / dt + 1e-9)) + 1
        t = t0 + dt * np.arange(n)
        yaw = np.unwrap(self.yaw)
        meas = np.column_stack([np.interp(t, self.t, v) for v in (self.x, self.y, yaw, self.speed)])
        return Grid(dt=float(dt), t=t, meas=meas)

    def with_noise(self, *, pos: float, yaw: float, speed: float, seed: int = 0) -> DriveLog:
        """A copy with seeded Gaussian noise of standard deviations ``pos`` [m], ``yaw`` [rad], ``speed`` [m/s]."""
        rng = np.random.default_rng(seed)
        n = self.t.size
        return DriveLog(self.source, self.t, self.x + pos * rng.standard_normal(n),
                        self.y + pos * rng.standard_normal(n), self.yaw + yaw * rng.standard_normal(n),
                        self.speed + speed * rng.standard_normal(n), self.cmd_t, self.cmd_v, self.cmd_delta)

    def write_csv(self, path: str | os.PathLike[str]) -> Path:
        """Write the log as a CSV drive log (:data:`CSV_COLUMNS`), commands held at each measurement time."""
        from vpbo._config import atomic_write_text

        idx = np.clip(np.searchsorted(self.cmd_t, self.t, side="right") - 1, 0, None)
        cols = np.column_stack([self.t, self.x, self.y, self.yaw, self.speed, self.cmd_v[idx], self.cmd_delta[idx]])
        lines = [",".join(CSV_COLUMNS)] + [",".join(repr(float(v)) for v in row) for row in cols]
        p = Path(path)
        atomic_write_text(p, "\n".join(lines) + "\n")
        return p


def read_csv_log(path: str | os.PathLike[str]) -> DriveLog:
    """Read a CSV drive log, or the ``log.csv`` of ``vpbo race``.

    Raises
    ------
    LogError
        A missing file, a missing column, a value that is not a finite number.
    """
    p = Path(path)
    where = f"log {p}"
    text = read_text(p, error=LogError)
    a = read_number_table(text, where, CSV_COLUMNS, rename=lambda h: RACE_COLUMNS.get(h, h))
    keep = np.concatenate([[True], np.diff(a[:, 0]) > 0])  # a race log repeats no time, but be safe
    if not keep.all():
        raise LogError(f"{where}: line {int(np.flatnonzero(~keep)[0]) + 2}: time does not increase")
    return DriveLog(where, a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4], a[:, 0], a[:, 5], a[:, 6])


def _stamp(msg: object, fallback: int) -> int:
    st = getattr(getattr(msg, "header", None), "stamp", None)
    ns = int(st.sec) * 10**9 + int(st.nanosec) if st is not None else 0
    return ns if ns > 0 else fallback


def read_bag_log(bag: str | os.PathLike[str], odom_topic: str | None = None,
                 drive_topic: str | None = None) -> DriveLog:
    """Read odometry and drive commands from a ROS bag.

    Parameters
    ----------
    bag
        A rosbag2 directory (or its ``.db3`` / ``.mcap`` file) or a ROS 1 ``.bag`` file.
    odom_topic, drive_topic
        The ``nav_msgs/msg/Odometry`` and ``ackermann_msgs/msg/AckermannDriveStamped`` topics;
        ``None``: the bag's only one of each.

    Notes
    -----
    Each message is timed by its header stamp, or by its recording time when the stamp is zero.
    ``yaw`` is the heading of the pose's quaternion, ``speed`` the twist's ``linear.x``;
    ``v_cmd``, ``delta_cmd`` the drive message's ``speed`` and ``steering_angle``.

    Raises
    ------
    ConfigError
        The ``rosbags`` package is not installed.
    LogError
        An unreadable bag, a missing topic, or several without the topic named.
    """
    path, where = bag_path(bag)
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = get_types_from_msg(_ACKERMANN_DRIVE, "ackermann_msgs/msg/AckermannDrive")
    types.update(get_types_from_msg(_ACKERMANN_STAMPED, DRIVE))
    store.register(types)
    odom: list[tuple[int, float, float, float, float]] = []
    drive: list[tuple[int, float, float]] = []
    try:
        with AnyReader([path], default_typestore=store) as reader:
            chosen = [one_topic(reader.connections, ODOMETRY, odom_topic, where, "--odom-topic"),
                      one_topic(reader.connections, DRIVE, drive_topic, where, "--drive-topic")]
            conns = [c for c in reader.connections if c.topic in chosen]
            for conn, stamp, raw in reader.messages(connections=conns):
                msg: Any = reader.deserialize(raw, conn.msgtype)
                ns = _stamp(msg, int(stamp))
                if conn.topic == chosen[0]:
                    odom.append((ns, *odometry_sample(msg)))
                else:
                    drive.append((ns, float(msg.drive.speed), float(msg.drive.steering_angle)))
    except LogError:
        raise
    except Exception as exc:  # rosbags raises its own errors for unreadable bags
        raise LogError(f"{where}: cannot read ({type(exc).__name__}: {exc})") from None
    if len(odom) < 2 or not drive:
        raise LogError(f"{where}: too short: {len(odom)} odometry and {len(drive)} drive messages")
    odom.sort(key=lambda r: r[0])
    drive.sort(key=lambda r: r[0])
    t0 = odom[0][0]
    o = np.array([[(r[0] - t0) * 1e-9, *r[1:]] for r in odom])
    d = np.array([[(r[0] - t0) * 1e-9, *r[1:]] for r in drive])
    o = o[np.concatenate([[True], np.diff(o[:, 0]) > 0])]
    d = d[np.concatenate([np.diff(d[:, 0]) > 0, [True]])]  # the last of equal stamps holds
    return DriveLog(where, o[:, 0], o[:, 1], o[:, 2], o[:, 3], o[:, 4], d[:, 0], d[:, 1], d[:, 2])


def load_log(path: str | os.PathLike[str], odom_topic: str | None = None,
             drive_topic: str | None = None) -> DriveLog:
    """A drive log from a CSV file, a race output directory (its ``log.csv``) or a ROS bag, checked.

    Raises
    ------
    LogError
        A missing or unreadable file, a missing column, a log shorter than :data:`MIN_DURATION`.
    """
    p = Path(path)
    if not p.exists():
        raise LogError(f"log {p}: no such file or directory")
    if p.is_dir() and (p / "log.csv").is_file() and not (p / "metadata.yaml").exists():
        p = p / "log.csv"
    if p.is_file() and p.suffix.lower() == ".csv":
        return read_csv_log(p).check()
    return read_bag_log(p, odom_topic, drive_topic).check()
