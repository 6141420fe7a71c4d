"""Head-to-head: the VPMPCC planner against opponents, over seeded races.

Each race puts the ego (VPMPCC with the shipped θ of the track) at the start
line and the opponents ahead of it: the first ``gap`` seconds of the
reference profile ahead, ``gap`` drawn uniformly from ``[gap_min, gap_max]``
by the race's seed, each further one ``spacing`` seconds ahead of the one
before. Every car's opponent tracker adds Gaussian noise (``noise_pos`` on
each coordinate, ``noise_yaw``, ``noise_speed``) seeded by the race. The race
ends at ``laps`` laps of the leader.

Per race the record has the ego's completed laps, when it passed each
opponent (its first overtake of it), in which of its laps (0 the first) and
whether within ``pass_laps`` of its own laps, the contacts attributed (the car behind at the contact, by progress,
is the attacker) and the time lost behind: the ego's time over its completed
laps less as many laps of its race alone (one solo race per track).

    python -m vpbo.experiments.headtohead TRACK... [--opponent vtapp:0.85 ...] [--seeds 20] [--laps 5]
        [--gap-min 0.5] [--gap-max 1.5] [--noise 0.05] [--overtake '{"field": value}']

prints one JSON object: the races and the summary per track.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vpbo.planner.mpcc import MpccPlanner
from vpbo.planner.opponents import OvertakeSettings
from vpbo.planner.theta import default_params
from vpbo.race import make_controller, make_setup
from vpbo.race.multi import MultiRaceConfig, RaceCar, StartSlot, run_multi_race
from vpbo.race.multilog import MultiRaceLog
from vpbo.race.opponents import OpponentSpec, make_opponent
from vpbo.race.tracker import TrackerConfig
from vpbo.track import load_track


@dataclass(frozen=True)
class HeadToHead:
    """Settings of the seeded races (see the module docstring).

    Attributes
    ----------
    opponents
        The opponents, ``kind:scale`` each (their gaps are drawn).
    laps
        Laps of the leader [-].
    gap_min, gap_max
        Range of the first opponent's start gap [s].
    spacing
        Start gap between consecutive opponents [s].
    noise_pos, noise_yaw, noise_speed
        Tracker noise [m], [rad], [m/s].
    pass_laps
        Laps of the ego within which a pass counts [-].
    overtake
        The ego's decision settings (default: the planner's).
    """

    opponents: tuple[str, ...] = ("vtapp:0.85",)
    laps: int = 5
    gap_min: float = 0.5
    gap_max: float = 1.5
    spacing: float = 1.5
    noise_pos: float = 0.05
    noise_yaw: float = 0.02
    noise_speed: float = 0.1
    pass_laps: int = 2
    overtake: OvertakeSettings | None = None


def attribute(race: MultiRaceLog) -> list[dict[str, Any]]:
    """The contacts of ``race`` with their attacker: the car with less progress at the contact."""
    out = []
    for c in race.contacts:
        a, b = c.cars
        prog = []
        for k in (a, b):
            log = race.logs[k]
            i = min(int(np.searchsorted(log.column("t"), c.t)), log.samples.shape[0] - 1)
            prog.append(float(log.column("progress")[i]))
        attacker = a if prog[0] < prog[1] else b
        out.append({"t": c.t, "s": c.s, "cars": [a, b], "attacker": attacker,
                    "attacker_name": race.names[attacker]})
    return out


def race_record(race: MultiRaceLog, solo_lap: float, settings: HeadToHead) -> dict[str, Any]:
    """The record of one race (see the module docstring); ``solo_lap`` is the ego's mean lap alone [s]."""
    ego = race.logs[0]
    laps = [lap for lap in ego.laps if lap.completed]
    lap_ends = np.cumsum([lap.lap_time for lap in ego.laps])
    passes = {}
    for o in race.overtakes():
        if o.car == 0 and o.passed not in passes:
            passes[o.passed] = o.t
    within = {}
    for k in range(1, len(race.logs)):
        t = passes.get(k)
        limit = lap_ends[settings.pass_laps - 1] if lap_ends.size >= settings.pass_laps else np.inf
        within[race.names[k]] = t is not None and t <= limit
    contacts = attribute(race)
    return {
        "ego_laps": len(laps), "failure": next((lap.failure for lap in ego.laps if lap.failure), None),
        "passes": {race.names[k]: t for k, t in passes.items()}, "passed_within": within,
        "pass_laps": {race.names[k]: int(np.searchsorted(lap_ends, t, side="right")) for k, t in passes.items()},
        "contacts": contacts, "ego_attacker_contacts": sum(c["attacker"] == 0 for c in contacts),
        "time_lost": float(sum(lap.lap_time for lap in laps) - len(laps) * solo_lap) if laps else None,
        "end": race.end, "mean_tick_ms": _mean_tick(race),
    }


def _mean_tick(race: MultiRaceLog) -> float:
    """Mean computation time of the ego's ticks [ms] (the log's rows with a solve)."""
    ct = race.logs[0].column("solve_time")
    ct = ct[np.isfinite(ct) & (ct > 0.0)]
    return float(np.mean(ct) * 1e3) if ct.size else float("nan")


def run_track(track_name: str, seeds: Sequence[int], settings: HeadToHead, compile: bool = True) -> dict[str, Any]:
    """The seeded races on one track and their summary."""
    track = load_track(track_name)
    setup = make_setup(track, "vpmpcc")
    builtin = track.name if track.source == f"builtin:{track.name}" else None
    theta = default_params("vpmpcc", builtin, setup.vehicle).theta
    ego = make_controller(setup, theta, compile=compile)
    if settings.overtake is not None and isinstance(ego, MpccPlanner):
        ego.opponents.settings = settings.overtake
    solo = setup.race(theta, settings.laps)
    solo_lap = float(np.mean([lap.lap_time for lap in solo.laps if lap.completed]))
    ct = solo.column("solve_time")
    solo_tick = float(np.mean(ct[np.isfinite(ct) & (ct > 0.0)]) * 1e3)
    specs = [OpponentSpec.parse(text) for text in settings.opponents]
    records = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        gap = float(rng.uniform(settings.gap_min, settings.gap_max))
        cars = [RaceCar(name="ego", controller=ego, vehicle=setup.vehicle, reference=setup.reference)]
        for j, spec in enumerate(specs):
            ctrl, ref = make_opponent(spec, setup, theta, compile=compile)
            cars.append(RaceCar(name=f"{spec.label}#{j + 1}", controller=ctrl, vehicle=setup.vehicle,
                                reference=ref, slot=StartSlot(gap + j * settings.spacing, "s")))
        tracker = TrackerConfig(noise_pos=settings.noise_pos, noise_yaw=settings.noise_yaw,
                                noise_speed=settings.noise_speed, seed=seed)
        config = MultiRaceConfig(race=setup.race_config(settings.laps), tracker=tracker)
        race = run_multi_race(cars, setup.track, config)
        records.append({"seed": seed, "gap": gap, **race_record(race, solo_lap, settings)})
    return {"track": track_name, "solo_lap": solo_lap, "solo_tick_ms": solo_tick, "races": records,
            "summary": summarize(records, settings)}


def summarize(records: Sequence[dict[str, Any]], settings: HeadToHead) -> dict[str, Any]:
    """Counts over the races of one track."""
    n = len(records)
    clean = [r for r in records if all(r["passed_within"].values()) and not r["contacts"]
             and r["ego_laps"] == settings.laps]
    lost = [r["time_lost"] for r in records if r["time_lost"] is not None]
    return {
        "races": n,
        "passed_all_within": sum(all(r["passed_within"].values()) for r in records),
        "passed_any": sum(bool(r["passes"]) for r in records),
        "races_with_contact": sum(bool(r["contacts"]) for r in records),
        "contacts": sum(len(r["contacts"]) for r in records),
        "ego_attacker_contacts": sum(r["ego_attacker_contacts"] for r in records),
        "ego_completed_all_laps": sum(r["ego_laps"] == settings.laps for r in records),
        "ego_failures": sum(r["failure"] is not None for r in records),
        "clean_pass_and_finish": len(clean),
        "mean_time_lost": float(np.mean(lost)) if lost else None,
        "mean_tick_ms": float(np.nanmean([r["mean_tick_ms"] for r in records])) if records else None,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    parser = argparse.ArgumentParser(description="VPMPCC against opponents over seeded races (JSON).")
    parser.add_argument("tracks", nargs="+")
    parser.add_argument("--opponent", action="append", default=None, help="kind:scale, repeatable")
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--laps", type=int, default=5)
    parser.add_argument("--gap-min", type=float, default=0.5)
    parser.add_argument("--gap-max", type=float, default=1.5)

    parser.add_argument("--noise", type=float, default=0.05, help="tracker position noise [m]")
    parser.add_argument("--overtake", default=None, help="JSON object of OvertakeSettings fields")
    args = parser.parse_args(argv)
    overtake = None if args.overtake is None else OvertakeSettings(**json.loads(args.overtake))
    settings = HeadToHead(opponents=tuple(args.opponent or ("vtapp:0.85",)), laps=args.laps, gap_min=args.gap_min,
                          gap_max=args.gap_max, noise_pos=args.noise, overtake=overtake)
    tracks = [run_track(t, range(args.seeds), settings) for t in args.tracks]
    out = {"settings": {**settings.__dict__, "overtake": (overtake or OvertakeSettings()).__dict__}, "tracks": tracks}
    json.dump(out, sys.stdout, indent=1, default=float)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
