"""Race a vpbo controller in the F1TENTH gym and beside it in vpbo's simulator, with the same car.

    python examples/f1tenth_gym_race.py [TRACK] [PLANNER] [LAPS] [MARGIN]

Defaults: ``oval vtapp 5 0.3`` (MARGIN: the reference line's clearance [m]; 0.45 keeps both
planners off the gym's walls on the built-in tracks). Needs f1tenth_gym (v1.0.0) installed. A
built-in TRACK is exported in the gym's layout into a temporary folder and loaded with the gym's
own loaders; a TRACK that is a map folder (a track folder of f1tenth_racetracks, such as
Spielberg) is raced on its own map, the vpbo track made from that map. The car is the
``f1tenth_gym`` preset, and VPMPCC uses the parameters shipped for it. Both races start on the
reference line at its heading.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from vpbo import SetupOptions, load_track, make_controller, make_setup
from vpbo.export import export_track
from vpbo.integrations.f1tenth_gym import load_gym_track, make_env, race_in_gym, track_from_gym_map
from vpbo.planner.theta import default_params
from vpbo.raceline import compute_raceline
from vpbo.vehicle import VehicleParams


def main(track_name: str = "oval", planner: str = "vtapp", laps: int = 5, margin: float = 0.3) -> None:
    car = VehicleParams.preset("f1tenth_gym")
    own_map = Path(track_name).is_dir()
    track = track_from_gym_map(track_name) if own_map else load_track(track_name)
    setup = make_setup(track, planner, car, options=SetupOptions(raceline_margin=margin))
    theta = None if planner == "vtapp" else default_params(planner, track.name, car).theta
    timeout = setup.race_config(laps).lap_timeout
    with tempfile.TemporaryDirectory() as maps:
        if own_map:
            env = make_env(load_gym_track(track_name), car)
        else:
            export_track(track, compute_raceline(track, car), maps, layout="f1tenth_gym")
            env = make_env(load_gym_track(Path(maps) / track.name), car)
        race = race_in_gym(make_controller(setup, theta), env, track, laps, reference=setup.reference,
                           lap_timeout=timeout)
    print("\n".join(race.table(setup.limits.lap_time)))
    own = setup.race(theta, laps)
    times = [lap.lap_time for lap in own.laps if lap.completed]
    print(f"vpbo's simulator, same car: {len(times)}/{laps} laps, "
          + ", ".join(f"{t:.3f}" for t in times) + (f"; stopped: {own.event}" if own.event else ""))


if __name__ == "__main__":
    args = sys.argv[1:]
    main(*(args[:2]), *([int(args[2])] if len(args) > 2 else []), *([float(args[3])] if len(args) > 3 else []))
