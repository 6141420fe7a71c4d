"""What the ROS 2 tests share: the skip (or, in CI, the failure) without ROS, a domain per test, a
listening node in the test process, the nodes as processes, and a car for the driving node.

Every test gets its own ``ROS_DOMAIN_ID`` (from the process id and a counter) and discovery is kept
on the loopback (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), so that tests, and test runs, do not
hear each other.
"""

from __future__ import annotations

import itertools
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

REQUIRE = os.environ.get("VPBO_REQUIRE_ROS") == "1"
"""Set by ``.ci/run``: without ROS 2 the ROS tests fail instead of skipping."""


def require_ros() -> ModuleType:
    """rclpy, after checking that the messages import too; skips the module without them (fails in CI)."""
    if REQUIRE:
        import ackermann_msgs.msg  # noqa: F401
        import nav_msgs.msg  # noqa: F401
        import rclpy

        return rclpy
    rclpy = pytest.importorskip("rclpy", reason="ROS 2 (rclpy) is not installed")
    pytest.importorskip("nav_msgs.msg", reason="nav_msgs is not installed")
    pytest.importorskip("ackermann_msgs.msg", reason="ackermann_msgs is not built (ros/build_msgs.sh)")
    return rclpy


_COUNTER = itertools.count()


def new_domain() -> int:
    """A ROS domain id for one test, in [1, 100], different for the tests of a run and between runs.

    Under ``pytest -n`` each worker draws from its own residue class modulo the number of workers,
    so tests running at the same time on two workers never share a domain.
    """
    count = max(int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")), 1)
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    index = int(worker[2:]) % count if worker[2:].isdigit() else 0
    return 1 + index + count * ((os.getpid() * 7 + next(_COUNTER)) % (100 // count))


def ros_env(domain: int) -> dict[str, str]:
    """The environment of a node process on ``domain``, on the loopback only."""
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1",
               RCUTILS_LOGGING_BUFFERED_STREAM="0")
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


VPBO = [sys.executable, "-c", "import sys; from vpbo.cli import main; sys.argv[0] = 'vpbo'; main()"]
"""The ``vpbo`` command with this test's Python."""


@dataclass
class Proc:
    """A node process and its log file."""

    popen: subprocess.Popen[bytes]
    log: Path

    def text(self) -> str:
        """The process's output so far."""
        return self.log.read_text(errors="replace") if self.log.exists() else ""

    def wait_for(self, needle: str, timeout: float) -> None:
        """Wait until ``needle`` appears in the log (fails on timeout or exit)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if needle in self.text():
                return
            if self.popen.poll() is not None:
                raise AssertionError(f"process exited ({self.popen.returncode}) before {needle!r}:\n{self.text()}")
            time.sleep(0.05)
        raise AssertionError(f"no {needle!r} within {timeout} s:\n{self.text()}")

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 20.0) -> int:
        """Send ``sig`` (if still running) and wait for the exit status."""
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.popen.wait(5)
            raise AssertionError(f"process did not exit within {timeout} s of {sig}:\n{self.text()}") from None


def start(args: list[str], domain: int, log: Path, cwd: Path) -> Proc:
    """Start ``vpbo ARGS`` on ``domain``, output into ``log``."""
    fh = open(log, "wb")  # noqa: SIM115 - closed with the process
    popen = subprocess.Popen(VPBO + args, env=ros_env(domain), stdout=fh, stderr=subprocess.STDOUT, cwd=cwd,
                             stdin=subprocess.DEVNULL)
    fh.close()
    return Proc(popen, log)


@dataclass
class Recorded:
    """Messages received on one topic: ``(monotonic arrival time [s], message)``."""

    items: list[tuple[float, Any]] = field(default_factory=list)

    def after(self, t: float) -> list[tuple[float, Any]]:
        """The messages that arrived after ``t``."""
        return [(a, m) for a, m in list(self.items) if a > t]


class Listener:
    """A node in the test process on its own domain, spun on a thread: records topics, publishes.

    Parameters
    ----------
    rclpy
        The module.
    domain
        ROS domain id.
    """

    def __init__(self, rclpy: ModuleType, domain: int) -> None:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("vpbo_test_listener", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self._running and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.01)
            except Exception:  # shutting down
                if not self._running:
                    return
                raise

    def record(self, msg_type: type, topic: str, best_effort: bool = False) -> Recorded:
        """Record every message on ``topic``."""
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        rec = Recorded()
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT if best_effort
                         else ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(msg_type, topic, lambda m: rec.items.append((time.monotonic(), m)), qos)
        return rec

    def publisher(self, msg_type: type, topic: str) -> Any:
        """A reliable publisher on ``topic``."""
        return self.node.create_publisher(msg_type, topic, 10)

    def timer(self, period: float, callback: Callable[[], None]) -> Any:
        """A timer of the listener node."""
        return self.node.create_timer(period, callback)

    def close(self) -> None:
        """Stop spinning and shut the context down."""
        self._running = False
        self._thread.join(5)
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


class OdometrySource:
    """A car for the driving node: vpbo's simulator stepped at 100 Hz on the listener's thread with the
    latest ``/drive`` command, its odometry (the CG, ``pose_point: cg``) published on ``topic``.

    ``paused`` stops the odometry (the car goes on), ``offset`` shifts the published position [m]. With
    ``speed_topic`` the pose goes on ``topic`` with a zero twist and the twist on ``speed_topic``.
    """

    def __init__(self, listener: Listener, topic: str = "/odom", track: str = "four_corners",
                 speed_topic: str | None = None) -> None:
        from ackermann_msgs.msg import AckermannDriveStamped
        from nav_msgs.msg import Odometry

        from vpbo.control import Command
        from vpbo.race import make_setup
        from vpbo.sim import Simulator
        from vpbo.track import load_track

        setup = make_setup(load_track(track))
        self.sim = Simulator(setup.vehicle, setup.track)
        curve = setup.reference.curve
        p0 = curve.position(0.0)
        self.sim.reset(float(p0[0]), float(p0[1]), float(curve.heading(0.0)))
        self.Odometry, self.Command = Odometry, Command
        self.command = Command(0.0, 0.0)
        self.paused = False
        self.offset = (0.0, 0.0)
        self.published = 0
        self.last_stamp = 0.0
        self.pub = listener.publisher(Odometry, topic)
        self.speed_pub = listener.publisher(Odometry, speed_topic) if speed_topic else None
        self.drive = listener.record(AckermannDriveStamped, "/drive")
        listener.node.create_subscription(AckermannDriveStamped, "/drive", self._on_drive, 10)
        self.listener = listener
        listener.timer(0.01, self._step)

    def _on_drive(self, msg: Any) -> None:
        self.command = self.Command(float(msg.drive.speed), float(msg.drive.steering_angle))

    def _step(self) -> None:
        res = self.sim.step(self.command, 0.01)
        if res.event is not None:
            st = self.sim.state
            self.sim.reset(st.x, st.y, st.psi)
        if self.paused:
            return
        st = self.sim.state
        msg = self.Odometry()
        now = self.listener.node.get_clock().now()
        msg.header.stamp = now.to_msg()
        self.last_stamp = now.nanoseconds * 1e-9
        msg.header.frame_id = "map"
        msg.pose.pose.position.x = st.x + self.offset[0]
        msg.pose.pose.position.y = st.y + self.offset[1]
        msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(0.5 * st.psi), math.cos(0.5 * st.psi)
        if self.speed_pub is None:
            msg.twist.twist.linear.x, msg.twist.twist.linear.y, msg.twist.twist.angular.z = st.vx, st.vy, st.r
        else:  # pose on one topic (twist left zero, as a particle filter's), the twist on another
            speed = self.Odometry()
            speed.header.stamp = msg.header.stamp
            speed.twist.twist.linear.x, speed.twist.twist.linear.y, speed.twist.twist.angular.z = st.vx, st.vy, st.r
            self.speed_pub.publish(speed)
        self.pub.publish(msg)
        self.published += 1


def wait_until(predicate: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll ``predicate`` every 10 ms until true; fail naming ``what`` after ``timeout`` [s]."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        time.sleep(0.01)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")
