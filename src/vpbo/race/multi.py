"""Several cars in one simulation: start slots, contacts between footprints, the leader's laps.

:func:`run_multi_race` races :class:`RaceCar` s on one track, each with its
own vehicle, controller, reference line and :class:`StartSlot`. Each car is
a :class:`~vpbo.race.stepper.CarStepper` (the stepping, failure checks and
lap counting of :func:`~vpbo.race.run_race`), and the cars are advanced
together one log substep at a time.

Notes
-----
**Start.** The start line is at ``config.race.start_s`` on the first car's
reference line (its projection onto the centerline). A car's slot puts it
``ahead`` metres, or the distance its reference profile covers in ``ahead``
seconds, ahead of that arc length on its own reference line (negative:
behind; :func:`grid_slots` gives a grid behind the line). Every car counts
laps at the start line: its progress starts at the signed centerline
distance from the line, so a car that starts ahead has a shorter first lap.

**Contact.** After every log substep the footprints (the simulated
vehicle's length and width, as in the track-limit test) of every two cars
still racing are compared by :func:`vpbo.geometry.footprint.footprints_touch`.
A :class:`~vpbo.race.multilog.Contact` is recorded when two footprints start
to touch. Contact is detected, not simulated: the cars drive on through each
other unless the race stops at the first contact (``stop_at_contact``), in
which case the two cars' laps end with the failure ``"contact"``. A grid on which two footprints
overlap is refused before the race starts (:class:`~vpbo.errors.ConfigError`).

**End.** The race ends when the first car completes ``config.race.laps``
laps (the leader), at the first contact when configured, or when every car
has stopped. With ``config.finisher`` it ends instead when that car
completes its laps (``"laps"``) or fails (``"stopped"``). A car that fails
(off track, spin, stall, timeout) retires: it
is no longer simulated, seen by the others or checked for contact.

**Opponents.** At every control tick each car's
:class:`~vpbo.race.tracker.OpponentTracker` reports the other cars still
racing; a controller with ``step_with_opponents``
(:class:`~vpbo.control.OpponentAware`) gets them, any other controller
its measurement alone.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from vpbo._config import Range, check_value
from vpbo.control import Controller, OpponentAware
from vpbo.errors import ConfigError
from vpbo.geometry.angles import wrap_offset
from vpbo.geometry.footprint import footprint_corners, footprints_touch
from vpbo.race.multilog import Contact, MultiRaceLog
from vpbo.race.runner import log_of
from vpbo.race.stepper import CarStepper, LapResult, RaceConfig
from vpbo.race.tracker import OpponentTracker, SeenCar, TrackerConfig
from vpbo.raceline import Raceline
from vpbo.sim import SimConfig, Simulator
from vpbo.track import Track
from vpbo.vehicle import VehicleParams


@dataclass(frozen=True)
class StartSlot:
    """Where a car starts, relative to the start line along its reference line.

    Attributes
    ----------
    ahead
        Distance [m] (``unit="m"``) or time [s] (``unit="s"``) ahead of the
        start line; negative: behind it.
    unit
        ``"m"`` or ``"s"``: a time is the time the car's reference profile
        takes from the start line to the slot.
    """

    ahead: float = 0.0
    unit: Literal["m", "s"] = "m"

    def __post_init__(self) -> None:
        check_value(self.ahead, Range(), "start slot")
        if self.unit not in ("m", "s"):
            raise ConfigError(f"start slot: unit must be 'm' or 's', got {self.unit!r}")

    def describe(self) -> str:
        """The slot in words: ``"at the start line"``, ``"1 s ahead"``, ``"2.5 m behind"``."""
        if self.ahead == 0.0:
            return "at the start line"
        return f"{abs(self.ahead):g} {self.unit} {'ahead' if self.ahead > 0 else 'behind'}"

    def arc_length(self, reference: Raceline, start_s: float) -> float:
        """Arc length of the slot on ``reference`` [m], unwrapped from ``start_s`` [m].

        For a time, the profile's node times ``reference.t`` extended over
        the laps before and after are interpolated linearly: the slot is at
        the arc length whose time is ``ahead`` after that of ``start_s``.

        Raises
        ------
        ConfigError
            A slot more than half a lap (in metres or in the profile's time) from the line.
        """
        length, lap = reference.length, reference.lap_time
        if self.unit == "m":
            if abs(self.ahead) > 0.5 * length:
                raise ConfigError(f"start slot {self.ahead:g} m is more than half the {length:.2f} m line away")
            return start_s + self.ahead
        if abs(self.ahead) > 0.5 * lap:
            raise ConfigError(f"start slot {self.ahead:g} s is more than half the {lap:.2f} s lap away")
        s = np.concatenate([reference.s - length, reference.s, reference.s + length, [2.0 * length]])
        t = np.concatenate([reference.t - lap, reference.t, reference.t + lap, [2.0 * lap]])
        s0 = float(reference.curve.wrap(start_s))
        t0 = float(np.interp(s0, s, t))
        return start_s + float(np.interp(t0 + self.ahead, t, s)) - s0


def grid_slots(cars: int, spacing: float) -> tuple[StartSlot, ...]:
    """Grid positions: car ``k`` (from 0) ``k * spacing`` [m] behind the start line."""
    check_value(spacing, Range(0.0, closed="neither"), "grid spacing [m]")
    return tuple(StartSlot(-k * spacing) for k in range(cars))


@dataclass(frozen=True)
class RaceCar:
    """One car of a race.

    Attributes
    ----------
    name
        Its name in the outputs.
    controller
        Its controller.
    vehicle
        Its vehicle parameters (the plant's).
    reference
        Its controller's reference line (start pose, D_ref, deviation).
    slot
        Its start slot.
    sim
        Settings of its plant.
    """

    name: str
    controller: Controller
    vehicle: VehicleParams
    reference: Raceline
    slot: StartSlot = field(default_factory=StartSlot)
    sim: SimConfig = field(default_factory=SimConfig)


@dataclass(frozen=True)
class MultiRaceConfig:
    """Settings of a race of several cars.

    Attributes
    ----------
    race
        The settings every car races with (laps of the leader, control
        period, log substeps, standing or flying start, timeouts; its
        ``start_s`` is the start line).
    stop_at_contact
        End the race at the first contact.
    tracker
        The opponent tracker of every car.
    finisher
        Index of the car whose last lap (or failure) ends the race instead
        of the leader's, or ``None`` for the leader (the other cars retire
        when they complete their laps first).
    """

    race: RaceConfig = field(default_factory=RaceConfig)
    stop_at_contact: bool = False
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    finisher: int | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.stop_at_contact, bool):
            raise ConfigError(f"stop_at_contact must be true or false, got {self.stop_at_contact!r}")
        if self.finisher is not None and (isinstance(self.finisher, bool) or not isinstance(self.finisher, int)
                                          or self.finisher < 0):
            raise ConfigError(f"finisher must be a car's index (an integer >= 0) or None, got {self.finisher!r}")


def run_multi_race(
    cars: Sequence[RaceCar],
    track: Track,
    config: MultiRaceConfig = MultiRaceConfig(),  # noqa: B008
    on_lap: Callable[[int, LapResult], None] | None = None,
) -> MultiRaceLog:
    """Race ``cars`` on ``track`` (see the module notes).

    Parameters
    ----------
    cars
        At least one car; the first sets the start line.
    track
        The track.
    config
        Race settings.
    on_lap
        Called with the car's index and the lap after every lap of any car.

    Returns
    -------
    MultiRaceLog
        Each car's log, the contacts and why the race ended.

    Raises
    ------
    ConfigError
        No cars, a start slot more than half a lap away, or two cars whose footprints overlap at the start.
    """
    if not cars:
        raise ConfigError("a race needs at least one car")
    if config.finisher is not None and config.finisher >= len(cars):
        raise ConfigError(f"finisher {config.finisher} is not one of the {len(cars)} cars")
    rc = config.race
    L = track.length
    first = cars[0].reference
    line, _ = track.project(np.asarray(first.curve.position(float(first.curve.wrap(rc.start_s))), dtype=float))
    steppers: list[CarStepper] = []
    sizes: list[tuple[float, float]] = []
    for k, car in enumerate(cars):
        s_car = car.slot.arc_length(car.reference, rc.start_s)
        c_car, _ = track.project(np.asarray(car.reference.curve.position(float(car.reference.curve.wrap(s_car))),
                                            dtype=float))
        sim = Simulator(car.vehicle, track, car.sim)
        lap_cb = None if on_lap is None else (lambda lap, k=k: on_lap(k, lap))
        steppers.append(CarStepper(car.controller, sim, track, car.reference, replace(rc, start_s=s_car),
                                   progress_offset=wrap_offset(float(c_car) - float(line), L), on_lap=lap_cb))
        eff = sim.effective_vehicle
        sizes.append((eff.length, eff.width))
    _check_start(cars, steppers, sizes)
    trackers = [OpponentTracker(config.tracker, k) for k in range(len(cars))]
    contacts: list[Contact] = []
    touching: set[tuple[int, int]] = set()
    end = ""
    while not end:
        racing = [k for k, st in enumerate(steppers) if not st.stopped]
        if not racing:
            end = "stopped"
            break
        for k in racing:
            me = steppers[k]
            obs = me.observe()
            if isinstance(me.controller, OpponentAware):
                others = [SeenCar(j, steppers[j].state, *sizes[j]) for j in racing if j != k]
                seen = trackers[k].observe(obs.t, me.state, others)
                out = me.controller.step_with_opponents(obs, seen)
            else:
                out = me.controller.step(obs)
            me.command(out, obs.t)
        for sub in range(rc.log_substeps):
            moving = [k for k in racing if not steppers[k].stopped]
            if not moving:
                break
            for k in moving:
                steppers[k].substep(sub == 0)
            if config.finisher is None:
                if any(steppers[k].failure is None and steppers[k].stopped for k in moving):
                    end = "laps"
            elif steppers[config.finisher].stopped:
                end = "laps" if steppers[config.finisher].failure is None else "stopped"
            live = [k for k in moving if steppers[k].failure is None]
            new = _contacts(steppers, sizes, live, touching, track)
            contacts += new
            if new and config.stop_at_contact and not end:
                for c in new:
                    for k in c.cars:
                        other = c.cars[1] if k == c.cars[0] else c.cars[0]
                        if steppers[k].failure is None:
                            steppers[k].fail("contact", f"contact: with car {other} ({cars[other].name}) at "
                                                        f"s={c.s:.2f} m at t={c.t:.2f} s")
                end = "contact"
            if end:
                break
    logs = tuple(log_of(st) for st in steppers)
    return MultiRaceLog(names=tuple(car.name for car in cars), logs=logs, contacts=tuple(contacts),
                        laps=rc.laps, track_length=L, end=end, start_line=float(line))


def _check_start(cars: Sequence[RaceCar], steppers: Sequence[CarStepper], sizes: Sequence[tuple[float, float]]) -> None:
    """Refuse a grid on which two cars' footprints overlap: the race would open with a contact."""
    corners = [footprint_corners(st.state.x, st.state.y, st.state.psi, *size) for st, size in zip(steppers, sizes)]
    for a in range(len(cars)):
        for b in range(a + 1, len(cars)):
            if footprints_touch(corners[a], corners[b]):
                raise ConfigError(
                    f"cars {a} ({cars[a].name}, {cars[a].slot.describe()}) and {b} ({cars[b].name}, "
                    f"{cars[b].slot.describe()}) overlap at the start; give each car its own start slot")


def _contacts(
    steppers: Sequence[CarStepper], sizes: Sequence[tuple[float, float]], live: Sequence[int],
    touching: set[tuple[int, int]], track: Track,
) -> list[Contact]:
    """The pairs of ``live`` cars whose footprints start to touch now; updates ``touching``."""
    corners = {k: footprint_corners(steppers[k].state.x, steppers[k].state.y, steppers[k].state.psi, *sizes[k])
               for k in live}
    new: list[Contact] = []
    for i, a in enumerate(live):
        for b in live[i + 1:]:
            pair = (a, b) if a < b else (b, a)
            sa, sb = steppers[a].state, steppers[b].state
            near = math.hypot(sa.x - sb.x, sa.y - sb.y) <= 0.5 * (math.hypot(*sizes[a]) + math.hypot(*sizes[b]))
            if near and footprints_touch(corners[a], corners[b]):
                if pair not in touching:
                    touching.add(pair)
                    mx, my = 0.5 * (sa.x + sb.x), 0.5 * (sa.y + sb.y)
                    s, _ = track.project(np.array([mx, my]))
                    new.append(Contact(t=sa.t, cars=pair, x=mx, y=my, s=float(s)))
            else:
                touching.discard(pair)
    return new
