"""Closed loop in the F1TENTH gym: laps and collisions of VPMPCC and VTAPP, beside vpbo's simulator.

On each track the ``f1tenth_gym`` preset races ``laps`` laps in the gym and in
vpbo's simulator, from the same start pose (the reference line's origin, at
its heading), with the shipped θ for that car (VPMPCC) or VTAPP. A built-in
track is exported into the gym's layout; a track folder of
``f1tenth_racetracks`` is raced on its own map, the vpbo track made from that
map. Every gym collision is checked against the map: did the car's footprint
touch an occupied cell? (The gym's collision is its lidar's time to
collision.)

    python -m vpbo.experiments.gym_laps TRACK... [--planners vpmpcc,vtapp] [--laps 10] [--margin 0.3]
        [--rvp-friction 0.9] [--vehicle CAR] [--params FILE]

TRACK is a built-in name or a map folder; prints one JSON record per race.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vpbo.errors import TrackWarning
from vpbo.export import export_track
from vpbo.integrations.f1tenth_gym import load_gym_track, make_env, race_in_gym, track_from_gym_map
from vpbo.planner.theta import ParamsFile, Theta, default_params
from vpbo.race import SetupOptions, make_controller, make_setup
from vpbo.race.setup import vehicle_limits
from vpbo.raceline import compute_raceline
from vpbo.track import Track, load_track
from vpbo.vehicle import VehicleParams


def _gym_env(name: str, car: VehicleParams, folder: Path) -> tuple[Track, Any]:
    if Path(name).is_dir():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TrackWarning)
            track = track_from_gym_map(name)
        return track, make_env(load_gym_track(name), car)
    track = load_track(name)
    export_track(track, compute_raceline(track, car), folder, layout="f1tenth_gym")
    return track, make_env(load_gym_track(folder / track.name), car)


def race_both(name: str, planner: str, laps: int, margin: float, car: VehicleParams | None = None,
              rvp_friction: float = SetupOptions.rvp_friction, theta: Theta | None = None) -> dict[str, Any]:
    """``laps`` laps of ``planner`` on ``name`` in the gym and in vpbo's simulator; one JSON-ready record.

    ``margin`` is the reference line's clearance [m], ``rvp_friction`` the share of mu g its velocity
    profile uses [-] (:class:`~vpbo.race.SetupOptions`). ``car`` is the car vpbo plans for and
    simulates (default the ``f1tenth_gym`` preset; an identified car, for example); the gym always
    races its own default car. ``theta`` defaults to the shipped θ for ``car``."""
    gym_car = VehicleParams.preset("f1tenth_gym")  # the gym's own car: the preset is its numbers
    car = gym_car if car is None else car
    options = SetupOptions(raceline_margin=margin, rvp_friction=rvp_friction)
    with tempfile.TemporaryDirectory() as tmp:
        track, env = _gym_env(name, gym_car, Path(tmp))
        setup = make_setup(track, planner, car, options=options)
        if planner == "vtapp":
            theta = None
        elif theta is None:
            theta = default_params(planner, track.name, car).theta
        timeout = setup.race_config(laps).lap_timeout
        gym = race_in_gym(make_controller(setup, theta), env, track, laps, reference=setup.reference,
                          lap_timeout=timeout)
    own = setup.race(theta, laps)
    own_times = [lap.lap_time for lap in own.laps if lap.completed]
    # the limits of the gym's own car, whatever car vpbo planned for
    limits = (setup.limits if car == gym_car else vehicle_limits(track, gym_car, options)).lap_time
    gym_mean = gym.mean_lap_time
    own_flying = own_times[1:] or own_times
    own_mean = float(np.mean(own_flying)) if own_flying else float("nan")
    return {
        "track": track.name, "planner": planner, "laps": laps, "margin": margin, "rvp_friction": rvp_friction,
        "limits_lap_s": limits,
        "gym": {"lap_times": list(gym.lap_times), "event": gym.event, "contact": gym.contact,
                "clearance_m": gym.clearance, "max_speed": gym.max_speed, "mean_flying_s": gym_mean,
                "share_of_limits": limits / gym_mean if gym.lap_times else None},
        "vpbo": {"lap_times": own_times, "event": own.event, "mean_flying_s": own_mean,
                 "share_of_limits": limits / own_mean if own_times else None},
        "gym_vs_vpbo": gym_mean / own_mean - 1.0 if gym.lap_times and own_times else None,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """The command line: race each track and planner, one JSON line each; exit status 0."""
    parser = argparse.ArgumentParser(description="VPMPCC and VTAPP in the F1TENTH gym and in vpbo's simulator (JSON).")
    parser.add_argument("tracks", nargs="+", help="built-in names or map folders")
    parser.add_argument("--planners", default="vpmpcc,vtapp")
    parser.add_argument("--laps", type=int, default=10)
    parser.add_argument("--margin", type=float, default=0.3, help="the reference line's clearance [m]")
    parser.add_argument("--rvp-friction", type=float, default=SetupOptions.rvp_friction,
                        help="share of mu g the reference velocity profile uses")
    parser.add_argument("--vehicle", default=None,
                        help="the car vpbo plans for and simulates (a preset or a vehicle YAML, such as "
                             "vpbo identify's); the gym races its own car")
    parser.add_argument("--params", default=None, help="a params file for VPMPCC (default: the shipped θ)")
    args = parser.parse_args(argv)
    car = None if args.vehicle is None else VehicleParams.load(args.vehicle)
    theta = None if args.params is None else ParamsFile.load(args.params).theta
    for name in args.tracks:
        for planner in args.planners.split(","):
            record = race_both(name, planner, args.laps, args.margin, car, rvp_friction=args.rvp_friction,
                               theta=theta)
            record["vehicle"] = args.vehicle or "f1tenth_gym"
            print(json.dumps(record), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
