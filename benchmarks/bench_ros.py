"""Latency of ``vpbo drive`` in a real ROS 2 graph.

Starts ``vpbo sim-node`` and ``vpbo drive`` as separate processes on a ROS domain of their own
(loopback only), races ``--laps`` laps of ``four_corners`` and prints JSON from the drive node's
``summary.json`` of that run: the time from an odometry message's arrival to the publication of
the command computed from it (``latency``, p50/p99/mean/max [ms]), the part of it spent waiting
for the control tick (``odom_age``), the node's tick from its start to the publication
(``node_tick``) and the publication itself (``publish``), and, beside them, the planner's own tick (``planner_tick``,
the controller's step [ms]); the lap times of both nodes [s]. Needs ROS 2 (rclpy, nav_msgs and
ackermann_msgs, see docs/car.md).

Usage::

    python benchmarks/bench_ros.py [--laps N] [--rate HZ] [--domain ID]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

VPBO = [sys.executable, "-c", "import sys; from vpbo.cli import main; sys.argv[0] = 'vpbo'; main()"]


def _ms(stats: dict[str, float | None]) -> dict[str, float | None]:
    return {k: (None if v is None else round(1e3 * v, 3)) if k != "count" else v for k, v in stats.items()}


def main() -> None:
    """Run the loop and print the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--laps", type=int, default=2)
    parser.add_argument("--rate", type=float, default=100.0, help="odometry rate of the sim node [Hz]")
    parser.add_argument("--domain", type=int, default=90 + os.getpid() % 10)
    args = parser.parse_args()
    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        with open(out / "sim.log", "wb") as sim_log, open(out / "drive.log", "wb") as drive_log:
            sim = subprocess.Popen(VPBO + ["sim-node", "--laps", str(args.laps), "--out", str(out / "sim.json"),
                                           "--ros-args", "-p", f"rate:={args.rate}"],
                                   env=env, stdout=sim_log, stderr=subprocess.STDOUT)
            drive = subprocess.Popen(VPBO + ["drive", "--track", "four_corners", "--laps", str(args.laps), "--out",
                                             str(out / "drive"), "--ros-args", "-p", "odom_topic:=/ego_racecar/odom",
                                             "-p", "start_enabled:=true", "-p", "speed_cap:=20.0"],
                                     env=env, stdout=drive_log, stderr=subprocess.STDOUT)
            try:
                sim.wait(120 + 20 * args.laps)
                drive.wait(30)
            except subprocess.TimeoutExpired:
                pass
            finally:
                for p in (sim, drive):
                    if p.poll() is None:
                        p.kill()
                        p.wait()
        if drive.returncode != 0 or sim.returncode != 0:
            sys.exit(f"the loop failed:\n{(out / 'sim.log').read_text()}\n{(out / 'drive.log').read_text()}")
        summary = json.loads((out / "drive" / "summary.json").read_text())
        sim_summary = json.loads((out / "sim.json").read_text())
    print(json.dumps({
        "benchmark": "ros_drive_latency",
        "track": "four_corners",
        "laps": args.laps,
        "odometry_rate_hz": args.rate,
        "control_rate_hz": 20.0,
        "latency_ms": _ms(summary["latency"]),
        "odom_age_ms": _ms(summary["odom_age"]),
        "node_tick_ms": _ms(summary["tick"]),
        "publish_ms": _ms(summary["publish"]),
        "planner_tick_ms": _ms(summary["solve_time"]),
        "fallbacks": summary["fallbacks"],
        "lap_times_sim_s": [lap["lap_time"] for lap in sim_summary["laps"]],
        "lap_times_drive_s": [lap["lap_time"] for lap in summary["laps"]],
        "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine(),
                    "cpus": os.cpu_count(), "load_average_1min": round(os.getloadavg()[0], 2)},
    }, indent=2))


if __name__ == "__main__":
    main()
