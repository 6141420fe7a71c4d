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

__all__ = ["ODOMETRY", "RELEASE_SPEED", "lap_log_from_bag"]

ODOMETRY = "nav_msgs/msg/Odometry"
"""The message type read."""

RELEASE_SPEED = 0.1
"""Speed above which the car has left the start [m/s]."""


def _yaw(qx: float, qy: float, qz: float, qw: float) -> float:
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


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
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise ConfigError("reading ROS bags needs the rosbags package: pip install 'vpbo[ros]'") from None
    p = Path(bag)
    where = f"bag {p}"
    if not p.exists():
        raise LogError(f"{where}: no such file or directory")
    path = p.parent if p.is_file() and p.suffix in (".db3", ".mcap") and (p.parent / "metadata.yaml").exists() else p
    rows: list[tuple[float, float, float, float]] = []
    stamps: list[int] = []  # nanoseconds, exact
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            odom = sorted({c.topic for c in reader.connections if c.msgtype == ODOMETRY})
            if topic is not None and topic not in odom:
                raise LogError(f"{where}: no {ODOMETRY} topic {topic!r} (odometry topics: {', '.join(odom) or 'none'})")
            if topic is None and len(odom) != 1:
                raise LogError(f"{where}: {len(odom)} {ODOMETRY} topics ({', '.join(odom) or 'none'}); "
                               "choose one with --topic")
            name = topic or odom[0]
            connections = [c for c in reader.connections if c.topic == name]
            for conn, _, raw in reader.messages(connections=connections):
                msg: Any = reader.deserialize(raw, conn.msgtype)
                stamps.append(int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec))
                pos, q = msg.pose.pose.position, msg.pose.pose.orientation
                rows.append((pos.x, pos.y, _yaw(q.x, q.y, q.z, q.w), msg.twist.twist.linear.x))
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
