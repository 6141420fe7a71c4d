"""The loop closed with the F1TENTH gym as the team's car: identify, tune in vpbo's simulator, race in the gym.

    python examples/identify_gym.py OUT [TRACK] [ITERATIONS] [LAPS]

Defaults: ``oval 12 3``. Needs f1tenth_gym (v1.0.0). Nothing of the gym's parameters goes in: the
gym runs its own default car, and the fit starts from vpbo's ``f1tenth`` preset with linear tyres
(the tyre model chosen for the gym). The steps, each leaving its files in OUT:

1. drive the maneuver set (``vpbo identify --plan``, under a minute) open loop in an empty area of
   the gym, and log what a localization filter would (pose and speed with 2 cm, 1 deg and
   0.1 m/s of noise) and the commands sent: ``drive.csv``;
2. ``vpbo identify drive.csv --tyres linear --out car.yaml --report identify.html``;
3. a brief ``vpbo tune TRACK --vehicle car.yaml --latency L`` in vpbo's simulator, starting from
   the shipped θ (``start_from_default``): ``tune/best.json``;
4. race that θ in the gym, on TRACK exported to the gym's layout, with the gym's own car, and
   beside it in vpbo's simulator on the identified car.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from vpbo import SetupOptions, load_track, make_controller, make_setup
from vpbo.export import export_track
from vpbo.ident import plan_commands
from vpbo.integrations.f1tenth_gym import _require_gym, gym_config, load_gym_track, race_in_gym
from vpbo.integrations.gym_drive import drive_in_gym, make_open_env
from vpbo.planner.theta import ParamsFile
from vpbo.raceline import compute_raceline
from vpbo.sim import SimConfig
from vpbo.vehicle import VehicleParams


def _vpbo(*args: str) -> None:
    subprocess.run([sys.executable, "-c", "from vpbo.cli import main; main()", *args], check=True)


def main(out: str, track_name: str = "oval", iterations: int = 12, laps: int = 3) -> dict[str, object]:
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    # 1. Drive the maneuver set in the gym (its own car) and log it.
    env = make_open_env()
    log = drive_in_gym(env, plan_commands(VehicleParams(), overdrive=0.6), seed=0)  # the gym's tyres never saturate
    env.close()
    drive = log.write_csv(folder / "drive.csv")
    print(f"drove the maneuver set in the gym: {log.duration:.1f} s -> {drive}")
    # 2. Identify the car from that log only.
    car_file = folder / "car.yaml"
    _vpbo("identify", str(drive), "--tyres", "linear", "--out", str(car_file), "--report",
          str(folder / "identify.html"))
    latency = float(json.loads((folder / "car.identification.json").read_text())["latency"])
    # 3. Tune briefly in vpbo's simulator on the identified car.
    (folder / "tune.yaml").write_text("start_from_default: true\n")
    _vpbo("tune", track_name, "--vehicle", str(car_file), "--latency", f"{latency:.4f}", "--iterations",
          str(iterations), "--initial", "2", "--validate-laps", "2", "--validate-top", "5",
          "--config", str(folder / "tune.yaml"), "--out", str(folder / "tune"), "--quiet")
    params = ParamsFile.load(folder / "tune" / "best.json")
    # 4. Race the chosen θ in the gym with the gym's own car, and on the identified car in vpbo's simulator.
    car = VehicleParams.load(car_file)
    track = load_track(track_name)
    setup = make_setup(track, params.planner, car, options=SetupOptions(latency=latency))
    gymnasium = _require_gym()
    maps = folder / "maps"
    export_track(track, compute_raceline(track, car), maps, layout="f1tenth_gym")
    config = gym_config(load_gym_track(maps / track.name), VehicleParams.f1tenth_gym())
    del config["params"]  # the gym's own default car: neither the identified one nor vpbo's preset of it
    env = gymnasium.make("f1tenth_gym:f1tenth-v0", config=config)
    curve = setup.reference.curve
    p0 = curve.position(0.0)
    start = (float(p0[0]), float(p0[1]), float(curve.heading(0.0)))
    timeout = setup.race_config(laps).lap_timeout
    race = race_in_gym(make_controller(setup, params.theta), env, track, laps, start=start, lap_timeout=timeout)
    env.close()
    print("\n".join(race.table(setup.limits.lap_time)))
    own = setup.race(params.theta, laps, SimConfig(latency=latency))
    predicted = [lap.lap_time for lap in own.laps if lap.completed]
    print(f"vpbo's simulator, identified car: {len(predicted)}/{laps} laps, "
          + ", ".join(f"{t:.3f}" for t in predicted) + (f"; stopped: {own.event}" if own.event else ""))
    return {"gym": race, "predicted": predicted, "limits": setup.limits.lap_time}


if __name__ == "__main__":
    args = sys.argv[1:]
    if not args:
        sys.exit(__doc__)
    main(args[0], *(args[1:2]), *([int(args[2])] if len(args) > 2 else []), *([int(args[3])] if len(args) > 3 else []))
