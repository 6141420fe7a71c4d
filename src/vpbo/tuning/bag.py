"""Lap logs from ROS bags: the car's ``nav_msgs/Odometry`` as the CSV of :mod:`vpbo.tuning.laplog`.

Reads rosbag2 (sqlite3 or MCAP storage) and ROS 1 bags through the ``rosbags`` package (pure
Python, ``pip install 'vpbo[ros]'``). From each ``nav_msgs/msg/Odometry`` message of the topic:
``time`` the header stamp, ``x``, ``y`` the pose's position, ``yaw`` the heading of its
orientation quaternion, ``speed`` the twist's forward velocity ``linear.x`` (the child frame is
the car's). The car stands at the start line when the recording starts: the release is the last
message before the speed first exceeds ``release_speed``; earlier messages are dropped and
``time`` counts from the release.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from vpbo.errors import ConfigError, LogError
from vpbo.tuning.laplog import LAP_LOG_COLUMNS, MIN_ROWS, LapLog

__all__ = ["ODOMETRY", "RELEASE_SPEED", "bag_path", "lap_log_from_bag", "odometry_sample", "one_topic"]

ODOMETRY = "nav_msgs/msg/Odometry"
"""The message type read."""

RELEASE_SPEED = 0.1
"""Speed above which the car has left the start [m/s]."""


def _yaw(qx: float, qy: float, qz: float, qw: float) -> float:
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def bag_path(bag: str | os.PathLike[str]) -> tuple[Path, str]:
    """The path the bag reader opens for ``bag`` (a rosbag2 folder for its ``.db3`` / ``.mcap`` file) and its name.

    Raises
    ------
    ConfigError
        The ``rosbags`` package is not installed.
    LogError
        No such file or directory.
    """
    try:
        import rosbags.highlevel  # noqa: F401
    except ImportError:
        raise ConfigError("reading ROS bags needs the rosbags package: pip install 'vpbo[ros]'") from None
    p = Path(bag)
    where = f"bag {p}"
    if not p.exists():
        raise LogError(f"{where}: no such file or directory")
    folder = p.is_file() and p.suffix in (".db3", ".mcap") and (p.parent / "metadata.yaml").exists()
    return (p.parent if folder else p), where


def one_topic(connections: Any, kind: str, want: str | None, where: str, option: str) -> str:
    """The topic of message type ``kind`` to read: ``want`` if the bag has it, else the bag's only one.

    Raises
    ------
    LogError
        ``want`` is not in the bag, or ``want`` is ``None`` and the bag has none or several.
    """
    topics = sorted({c.topic for c in connections if c.msgtype == kind})
    if want is not None and want not in topics:
        raise LogError(f"{where}: no {kind} topic {want!r} ({kind} topics: {', '.join(topics) or 'none'})")
    if want is None and len(topics) != 1:
        raise LogError(f"{where}: {len(topics)} {kind} topics ({', '.join(topics) or 'none'}); "
                       f"choose one with {option}")
    return want or topics[0]


def odometry_sample(msg: Any) -> tuple[float, float, float, float]:
    """Position [m], yaw [rad] and forward speed [m/s] of a ``nav_msgs/msg/Odometry`` message."""
    pos, q = msg.pose.pose.position, msg.pose.pose.orientation
    return float(pos.x), float(pos.y), _yaw(q.x, q.y, q.z, q.w), float(msg.twist.twist.linear.x)


def lap_log_from_bag(bag: str | os.PathLike[str], topic: str | None = None,
                     release_speed: float = RELEASE_SPEED) -> LapLog:
    """The lap log of a bag's odometry.

    Parameters
    ----------
    bag
        A rosbag2 directory (or its ``.db3`` / ``.mcap`` file) or a ROS 1 ``.bag`` file.
    topic
        The odometry topic; ``None``: the bag's only ``nav_msgs/msg/Odometry`` topic.
    release_speed
        Speed [m/s] above which the car has left the start.

    Returns
    -------
    LapLog
        Time from the release [s], position [m], yaw [rad] and forward speed [m/s].

    Raises
    ------
    ConfigError
        The ``rosbags`` package is not installed.
    LogError
        An unreadable bag, no (or several, without ``topic``) odometry topics, a car that never
        moves, or too few messages.
    """
    path, where = bag_path(bag)
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    rows: list[tuple[float, float, float, float]] = []
    stamps: list[int] = []  # nanoseconds, exact
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            name = one_topic(reader.connections, ODOMETRY, topic, where, "--topic")
            connections = [c for c in reader.connections if c.topic == name]
            for conn, _, raw in reader.messages(connections=connections):
                msg: Any = reader.deserialize(raw, conn.msgtype)
                stamps.append(int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec))
                rows.append(odometry_sample(msg))
    except LogError:
        raise
    except Exception as exc:  # rosbags raises its own errors for unreadable bags
        raise LogError(f"{where}: cannot read ({type(exc).__name__}: {exc})") from None
    order = sorted(range(len(stamps)), key=stamps.__getitem__)
    values = np.array([rows[i] for i in order], dtype=float).reshape(-1, len(LAP_LOG_COLUMNS) - 1)
    moving = np.flatnonzero(values[:, 3] > release_speed)
    if moving.size == 0:
        raise LogError(f"{where}: the car never moves faster than {release_speed} m/s on {name}")
    start = max(int(moving[0]) - 1, 0)
    ns = [stamps[i] for i in order[start:]]
    t = np.array([(k - ns[0]) * 1e-9 for k in ns])
    arr = np.column_stack([t, values[start:]])
    arr = arr[np.concatenate([[True], np.diff(arr[:, 0]) > 0])]  # one message per stamp
    if len(arr) < MIN_ROWS:
        raise LogError(f"{where}: too short: {len(arr)} odometry messages after the release, at least {MIN_ROWS}")
    return LapLog(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], arr[:, 4], where)
