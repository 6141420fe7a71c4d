"""Speed of the reference line: minimum-curvature line and its velocity profile.

Prints JSON: the median wall time (over ``--repeats`` runs, 5 by default) to
load the built-in ``four_corners`` track and compute its minimum-curvature
line and full-grip velocity profile at 0.1 m resolution, with the time of
each run, and the line's length and lap time. An untimed first run loads
the solver plugins; its time is reported as ``first_run_s``. Target: under
2 s.

Usage::

    python benchmarks/bench_raceline.py [--track NAME] [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

from vpbo.raceline import compute_raceline
from vpbo.track import load_track
from vpbo.vehicle import VehicleParams

TARGET_S = 2.0


def main() -> None:
    """Run the benchmark and print its JSON report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--track", default="four_corners", help="track name or file")
    parser.add_argument("--repeats", type=int, default=5, help="number of timed runs")
    args = parser.parse_args()
    vehicle = VehicleParams()
    start = time.perf_counter()
    compute_raceline(load_track(args.track), vehicle)
    cold = time.perf_counter() - start
    times = []
    line = None
    for _ in range(max(1, args.repeats)):
        start = time.perf_counter()
        track = load_track(args.track)
        line = compute_raceline(track, vehicle, kind="mincurv", friction_scale=1.0, spacing=0.1)
        times.append(time.perf_counter() - start)
    assert line is not None
    median = statistics.median(times)
    report = {
        "benchmark": "raceline",
        "track": args.track,
        "repeats": len(times),
        "median_s": round(median, 4),
        "times_s": [round(t, 4) for t in times],
        "first_run_s": round(cold, 4),
        "target_s": TARGET_S,
        "meets_target": median < TARGET_S,
        "nodes": len(line.s),
        "centerline_length_m": round(track.length, 3),
        "length_m": round(line.length, 3),
        "lap_time_s": round(line.lap_time, 3),
        "mean_speed_mps": round(line.mean_speed, 3),
        "max_speed_mps": round(line.max_speed, 3),
        "friction_scale": line.friction_scale,
        "python": platform.python_version(),
        "machine": platform.machine(),
    }
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
