"""Head to head in the F1TENTH gym: VPMPCC attacks a VTAPP opponent, two agents of the gym's car.

On a built-in track exported into the gym's layout, agent 0 is the VPMPCC
planner with the shipped θ of the ``f1tenth_gym`` car (or of another preset,
``theta_car``), at the reference
line's origin, racing against its opponents (the gym's poses of the other
agents, :func:`vpbo.integrations.gym_headtohead.race_in_gym_multi`); agent 1
is the opponent ``kind:scale[@gap]`` (default ``vtapp:0.85@1.0s``: VTAPP on
the reference profile scaled by 0.85, one second of it ahead). Both drive
the gym's own car; the gym checks the collisions (agent to agent and with
the map). The race stops at the first contact or collision, or when the
attacker has driven ``laps`` laps.

    python -m vpbo.experiments.gym_headtohead TRACK... [--opponent vtapp:0.85@1.0s] [--laps 3] [--margin 0.3]
        [--theta-car f1tenth_gym]

prints one JSON record per track: per car its laps, the contacts, the passes and why the race stopped.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from vpbo.export import export_track
from vpbo.integrations.f1tenth_gym import load_gym_track
from vpbo.integrations.gym_headtohead import GymCar, make_multi_env, race_in_gym_multi, start_pose
from vpbo.planner.theta import default_params
from vpbo.race import SetupOptions, make_controller, make_setup
from vpbo.race.multi import StartSlot
from vpbo.race.opponents import OpponentSpec, make_opponent
from vpbo.raceline import compute_raceline
from vpbo.track import load_track
from vpbo.vehicle import VehicleParams


def attack_in_gym(name: str, opponent: str = "vtapp:0.85@1.0s", laps: int = 3, margin: float = 0.3,
                  theta_car: str = "f1tenth_gym") -> dict[str, Any]:
    """One race on the built-in track ``name`` (see the module docstring); a JSON-ready record.

    ``theta_car`` is the vehicle preset whose shipped θ the attacker uses (``f1tenth_gym``: the gym
    car's, a horizon of 6 stages; ``f1tenth``: the default car's, 16 stages on the built-in tracks).
    """
    car = VehicleParams.preset("f1tenth_gym")
    spec = OpponentSpec.parse(opponent)
    slot = spec.slot if spec.slot is not None else StartSlot(1.0, "s")
    track = load_track(name)
    setup = make_setup(track, "vpmpcc", car, options=SetupOptions(raceline_margin=margin))
    theta = default_params("vpmpcc", track.name, VehicleParams.preset(theta_car)).theta
    other, reference = make_opponent(spec, setup, theta)
    cars = [GymCar("vpmpcc", make_controller(setup, theta), start_pose(setup.reference)),
            GymCar(spec.label, other, start_pose(reference, slot))]
    with tempfile.TemporaryDirectory() as tmp:
        export_track(track, compute_raceline(track, car), Path(tmp), layout="f1tenth_gym")
        env = make_multi_env(load_gym_track(Path(tmp) / track.name), car, len(cars))
        race = race_in_gym_multi(cars, env, track, laps, lap_timeout=setup.race_config(laps).lap_timeout)
        env.close()
    return {"track": track.name, "opponent": opponent, "slot": [slot.ahead, slot.unit], "laps": laps,
            "margin": margin, "theta_car": theta_car, "horizon": theta.N_p, **race.to_dict(), "lines": race.lines()}


def main(argv: Sequence[str] | None = None) -> int:
    """The command line: one race per track, one JSON line each; exit status 0."""
    parser = argparse.ArgumentParser(description="VPMPCC against an opponent in the F1TENTH gym (JSON).")
    parser.add_argument("tracks", nargs="+", help="built-in track names")
    parser.add_argument("--opponent", default="vtapp:0.85@1.0s", help="kind:scale[@gap]")
    parser.add_argument("--laps", type=int, default=3)
    parser.add_argument("--margin", type=float, default=0.3, help="the reference line's clearance [m]")
    parser.add_argument("--theta-car", default="f1tenth_gym",
                        help="the vehicle preset whose shipped θ the attacker uses (f1tenth_gym or f1tenth)")
    args = parser.parse_args(argv)
    for name in args.tracks:
        print(json.dumps(attack_in_gym(name, args.opponent, args.laps, args.margin, args.theta_car)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
