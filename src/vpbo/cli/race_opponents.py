"""``vpbo race --opponent ...``: the race against opponents and what it prints.

The ego car (the planner of ``vpbo race``) starts at the start line; each
``--opponent kind:scale[@gap]`` (:class:`~vpbo.race.opponents.OpponentSpec`)
starts at its gap; one without a gap at the next whole second of the reference
profile ahead (1 s, 2 s, ...) that is at least 0.5 s from every gap given in
seconds. The printed output is the ego's Table II row (as alone), the lap
table of every car, the contacts, the overtakes and the gap of every car to
the leader at the end of each of the leader's laps.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

from vpbo._format import fmt

OPTIONS_HELP = {
    "opponent": "An opponent kind:scale[@gap], repeatable: vtapp, vpmpcc or defender at that fraction of the "
                "reference profile, starting gap seconds (or gap metres with 'm') ahead; e.g. vtapp:0.85 or "
                "vpmpcc:0.9@1.0s (default gap: the next whole second ahead not within 0.5 s of a given gap).",
    "opponent_params": "Params file of the vpmpcc opponents' θ (default: the shipped parameters).",
    "stop_at_contact": "End the race at the first contact between two cars (default: record it and race on).",
    "tracker_noise": "Standard deviation of the opponent tracker's position noise [m] (yaw 0.05 rad and "
                     "speed 0.1 m/s per metre of it).",
    "tracker_range": "Detection range of the opponent tracker [m] (default: every car).",
    "tracker_seed": "Seed of the tracker noise.",
}


def opponent_options(func: Any) -> Any:
    """The options of a race with opponents (parameters ``opponents``, ``opponent_params``, ``stop_at_contact``,
    ``tracker_noise``, ``tracker_range`` and ``tracker_seed``)."""
    options = [
        click.option("--opponent", "opponents", multiple=True, metavar="KIND:SCALE[@GAP]",
                     help=OPTIONS_HELP["opponent"]),
        click.option("--opponent-params", type=click.Path(dir_okay=False), default=None,
                     help=OPTIONS_HELP["opponent_params"]),
        click.option("--stop-at-contact", is_flag=True, help=OPTIONS_HELP["stop_at_contact"]),
        click.option("--tracker-noise", type=click.FloatRange(0.0, 10.0), default=0.0, metavar="METRES",
                     show_default=True, help=OPTIONS_HELP["tracker_noise"]),
        click.option("--tracker-range", type=click.FloatRange(0.0, None, min_open=True), default=None,
                     metavar="METRES", help=OPTIONS_HELP["tracker_range"]),
        click.option("--tracker-seed", type=click.IntRange(0), default=0, show_default=True,
                     help=OPTIONS_HELP["tracker_seed"]),
    ]
    for option in reversed(options):
        func = option(func)
    return func


DEFAULT_SLOT_SPACING = 0.5
"""Least time [s] between a default start slot and a gap given in seconds."""


def parse_opponents(texts: tuple[str, ...]) -> list[Any]:
    """The :class:`~vpbo.race.opponents.OpponentSpec` s, each with its slot.

    An opponent without a gap takes the next of 1 s, 2 s, 3 s, ... ahead that lies at least
    :data:`DEFAULT_SLOT_SPACING` from every gap given in seconds.
    """
    from vpbo.race.multi import StartSlot
    from vpbo.race.opponents import OpponentSpec

    parsed = [OpponentSpec.parse(text) for text in texts]
    given = [s.slot.ahead for s in parsed if s.slot is not None and s.slot.unit == "s"]
    specs, k = [], 0
    for spec in parsed:
        if spec.slot is not None:
            specs.append(spec)
            continue
        k += 1
        while any(abs(k - g) < DEFAULT_SLOT_SPACING for g in given):
            k += 1
        specs.append(OpponentSpec(spec.kind, spec.scale, StartSlot(float(k), "s")))
    return specs


def race_with_opponents(*, setup: Any, controller: Any, theta: Any, specs: list[Any], race_config: Any,
                        sim: Any, opponent_params: str | None, stop_at_contact: bool, tracker_noise: float,
                        tracker_range: float | None, tracker_seed: int, compile: bool, progress: Any,
                        on_lap: Callable[[object], None]) -> Any:
    """Build the opponents and race them with the ego; returns the :class:`~vpbo.race.multilog.MultiRaceLog`."""
    import math

    from vpbo.planner.theta import ParamsFile, default_params
    from vpbo.race import make_setup
    from vpbo.race.multi import MultiRaceConfig, RaceCar, run_multi_race
    from vpbo.race.opponents import make_opponent
    from vpbo.race.tracker import TrackerConfig

    opp_setup = setup if setup.planner != "mpcc" else make_setup(setup.track, "vpmpcc", setup.vehicle,
                                                                 options=setup.options)
    opp_theta = None
    if any(s.kind == "vpmpcc" for s in specs):
        if opponent_params is not None:
            opp_theta = ParamsFile.load(opponent_params).theta
        elif theta is not None and setup.planner == "vpmpcc":
            opp_theta = theta
        else:
            track = setup.track
            builtin = track.name if track.source == f"builtin:{track.name}" else None
            opp_theta = default_params("vpmpcc", builtin, setup.vehicle).theta
    cars = [RaceCar(name=f"ego ({setup.planner})", controller=controller, vehicle=setup.vehicle,
                    reference=setup.reference, sim=sim)]
    for spec in specs:
        with progress.step(f"opponent: {spec.label}"):
            ctrl, ref = make_opponent(spec, opp_setup, opp_theta, compile=compile)
        cars.append(RaceCar(name=spec.label, controller=ctrl, vehicle=setup.vehicle, reference=ref,
                            slot=spec.slot, sim=sim))
    tracker = TrackerConfig(noise_pos=tracker_noise, noise_yaw=0.05 * tracker_noise,
                            noise_speed=0.1 * tracker_noise,
                            detection_range=math.inf if tracker_range is None else tracker_range, seed=tracker_seed)
    config = MultiRaceConfig(race=race_config, stop_at_contact=stop_at_contact, tracker=tracker)

    def lap_of(car: int, lap: object) -> None:
        if car == 0:
            on_lap(lap)

    return run_multi_race(cars, setup.track, config, on_lap=lap_of)


def _slot_text(slot: Any) -> str:
    return "at the start line" if slot is None else str(slot.describe())


def race_lines(race: Any, slots: list[Any]) -> list[str]:
    """What ``vpbo race`` prints after the ego's table: cars, laps, contacts, overtakes, gaps."""
    names = race.names
    lines = ["cars: " + "; ".join(f"{k} {n} ({_slot_text(s)})" for k, (n, s) in enumerate(zip(names, slots,
                                                                                           strict=True)))]
    table = race.lap_table()
    rows = max((len(t) for t in table), default=0)
    header = ["lap", *names]
    body = [[str(i), *[fmt(t[i], 3) if i < len(t) else "" for t in table]] for i in range(rows)]
    for k, log in enumerate(race.logs):
        for lap in log.laps:
            if not lap.completed:
                body[lap.index][k + 1] = lap.failure or "unfinished"
    widths = [max(len(r[i]) for r in (header, *body)) for i in range(len(header))]
    lines.append("lap times [s]:")
    lines += ["  " + "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in (header, *body)]
    lines.append(f"contacts: {len(race.contacts)}")
    lines += [f"  t={c.t:.2f} s at s={c.s:.2f} m (x={c.x:.2f}, y={c.y:.2f}): {names[c.cars[0]]} and {names[c.cars[1]]}"
              for c in race.contacts]
    overtakes = race.overtakes()
    lines.append(f"overtakes: {len(overtakes)}")
    lines += [f"  t={o.t:.2f} s at s={o.s:.2f} m, lap {o.lap}: {names[o.car]} passes {names[o.passed]}"
              for o in overtakes]
    lines += _gap_lines(race)
    lines.append(f"race ended: {race.end}")
    return lines


def _gap_lines(race: Any) -> list[str]:
    """The gap of every car to the leader at each lap end of the car leading at the finish."""
    samples = race.logs[0].samples
    g = race.gaps(every=float(samples[1, 0] - samples[0, 0]) if samples.shape[0] > 1 else 0.5)
    if not g["t"]:
        return []
    times = g["t"]
    winner = g["leader"][-1]
    if winner < 0 or not _lap_ends(race.logs[winner]):
        return []
    out = [f"gap to the leader [s] (m while not defined) at the lap ends of {race.names[winner]}:"]
    for end in _lap_ends(race.logs[winner]):
        i = min(range(len(times)), key=lambda j: abs(times[j] - end))
        cells = []
        for k, name in enumerate(race.names):
            tg, dg = g["time"][k][i], g["distance"][k][i]
            cells.append(f"{name} {fmt(tg, 2)}" if tg == tg else f"{name} {fmt(dg, 2)} m")
        out.append(f"  t={times[i]:.2f} s: " + ", ".join(cells))
    return out


def _lap_ends(log: Any) -> list[float]:
    t0, ends = 0.0, []
    for lap in log.laps:
        if lap.completed:
            t0 += lap.lap_time
            ends.append(t0)
    return ends
