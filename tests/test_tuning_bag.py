"""Lap logs from ROS bags of nav_msgs/Odometry (vpbo.tuning.bag, `vpbo lap-log`), written with rosbags."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from helpers_car import reference_lap_log
from vpbo import cli
from vpbo.race import make_setup
from vpbo.track import load_track
from vpbo.tuning.laplog import read_lap_log, score_lap_log
from vpbo.tuning.problem import TuningProblem
from vpbo.tuning.settings import TuningSettings

rosbags = pytest.importorskip("rosbags")


def _write_bag(path: Path, rows: np.ndarray, storage: str, topic: str = "/pf/pose/odom", t0: int = 1_700_000_000,
               extra_topic: str | None = None) -> Path:
    """A rosbag2 of Odometry messages, one per row (time from t0 [s], x, y, yaw, speed)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=8, storage_plugin=plugin) as writer:
        conns = [writer.add_connection(topic, "nav_msgs/msg/Odometry", typestore=ts)]
        if extra_topic:
            conns.append(writer.add_connection(extra_topic, "nav_msgs/msg/Odometry", typestore=ts))
        for t, x, y, yaw, v in rows:
            ns = t0 * 10**9 + int(round(t * 1e9))
            stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))
            twist = T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](x=float(v), y=0.0, z=0.0),
                                                 angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0))
            msg = T["nav_msgs/msg/Odometry"](
                header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="map"), child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)))
            for conn in conns:
                writer.write(conn, ns, ts.serialize_cdr(msg, "nav_msgs/msg/Odometry"))
    return path


@pytest.fixture(scope="module")
def oval():
    return make_setup(load_track("oval"), "vpmpcc")


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_bag_to_lap_log_scores_as_the_csv(oval, tmp_path: Path, storage: str) -> None:
    # The reference-line car of the CSV tests, recorded as Odometry after 2 s standing at the start line.
    csv = read_lap_log(reference_lap_log(oval.reference, 3.2, tmp_path / "direct.csv"))
    moving = np.column_stack([csv.time + 2.0, csv.x, csv.y, csv.yaw, csv.speed])
    standing = np.column_stack([np.arange(0, 81) / 40.0, np.zeros(81), np.zeros(81),
                                np.zeros(81), np.zeros(81)])
    standing[:, 1:3] = oval.reference.curve.position(0.0)
    bag = _write_bag(tmp_path / "bag", np.vstack([standing, moving]), storage)
    cli._register()
    res = CliRunner().invoke(cli.cli, ["lap-log", str(bag), "--out", str(tmp_path / "from_bag.csv")])
    assert res.exit_code == 0, res.output
    log = read_lap_log(tmp_path / "from_bag.csv")
    assert log.time[0] == 0.0  # the release: the last message standing
    np.testing.assert_allclose(log.time[1:], csv.time, atol=1e-9)  # nanosecond stamps
    np.testing.assert_allclose(log.yaw[1:], np.angle(np.exp(1j * csv.yaw)), atol=1e-12)
    problem = TuningProblem.from_settings(oval, TuningSettings())
    a, b = score_lap_log(problem, csv), score_lap_log(problem, log)
    assert b.J == pytest.approx(a.J, abs=1e-6) and not b.failed
    assert [s.lap_time for s in b.laps] == pytest.approx([s.lap_time for s in a.laps], abs=1e-6)


def test_bag_errors(tmp_path: Path) -> None:
    rows = np.column_stack([np.arange(20) / 40.0, np.arange(20) * 0.1, np.zeros(20), np.zeros(20), np.ones(20)])
    bag = _write_bag(tmp_path / "two", rows, "sqlite3", extra_topic="/odom")
    cli._register()
    runner = CliRunner()
    res = runner.invoke(cli.cli, ["lap-log", str(bag), "--out", str(tmp_path / "x.csv")])
    assert res.exit_code == 2 and "2 nav_msgs/msg/Odometry topics (/odom, /pf/pose/odom)" in res.output
    res = runner.invoke(cli.cli, ["lap-log", str(bag), "--topic", "/nope", "--out", str(tmp_path / "x.csv")])
    assert res.exit_code == 2 and "no nav_msgs/msg/Odometry topic '/nope'" in res.output
    still = _write_bag(tmp_path / "still", rows * [1, 0, 0, 0, 0], "sqlite3")
    res = runner.invoke(cli.cli, ["lap-log", str(still), "--out", str(tmp_path / "x.csv")])
    assert res.exit_code == 2 and "never moves" in res.output
    res = runner.invoke(cli.cli, ["lap-log", str(tmp_path / "missing"), "--out", str(tmp_path / "x.csv")])
    assert res.exit_code == 2 and "no such file" in res.output
    assert not (tmp_path / "x.csv").exists()
