"""Several vpbo controllers racing one another in the F1TENTH gym (f1tenth_gym v1.0.0, ``num_agents``).

:func:`race_in_gym_multi` is :func:`~vpbo.integrations.f1tenth_gym.race_in_gym`
for several agents: agent ``k`` of the environment is car ``k``, each with its
own controller and start pose (:func:`start_pose`: a
:class:`~vpbo.race.multi.StartSlot` on its reference line), all with the same
gym car. At every control tick a controller with ``step_with_opponents``
(:class:`~vpbo.control.OpponentAware`, such as the VPMPCC planner) gets the
other agents as :class:`~vpbo.control.TrackedCar` s read from the gym's own
observation (``pose_x``, ``pose_y``, ``pose_theta`` and the speed from
``linear_vel_x``, ``linear_vel_y``, without noise), any other controller its
own observation alone.

Collisions are the gym's: every step it compares the agents' bodies (GJK on
their rectangles, ``collision_multiple``, which sets ``sim.collision_idx``
to the other agent of each touching pair) and each agent's lidar time to
collision against the map (``in_collision``, the ``collision`` feature of
the observation, which is the map's alone). A touching pair is a
:class:`GymContact` (recorded when the two start to touch); an agent with
``collision`` set has hit the map (the gym stops it). The race stops at the first contact (``stop_at_contact``), at the
first collision with the map, at a lap timeout, or when the ``finisher``
(car 0 by default) completes its laps; the other cars drive on meanwhile.

Laps and order are counted as in :mod:`vpbo.race.multi`: each car's progress
along the vpbo track's centerline from the start line (the projection of car
0's start), a car that starts ahead of it with that head start, and a
:class:`GymPass` is a change of order between two cars (car ``a`` passes car
``b`` at the first gym step where ``a``'s progress exceeds ``b``'s after one
where it was below), at the passing car's position then.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vpbo.control import Controller, OpponentAware, TrackedCar
from vpbo.errors import ConfigError
from vpbo.geometry.angles import wrap_offset
from vpbo.integrations.f1tenth_gym import (
    CONTROL_PERIOD,
    _require_gym,
    action_from_command,
    footprint_contact,
    gym_config,
    observation_from_gym,
)
from vpbo.race.multi import StartSlot
from vpbo.raceline import Raceline
from vpbo.track import Track
from vpbo.vehicle import VehicleParams

__all__ = ["GymCar", "GymCarResult", "GymContact", "GymHeadToHead", "GymPass", "make_multi_env",
           "race_in_gym_multi", "start_pose"]


def start_pose(reference: Raceline, slot: StartSlot = StartSlot()) -> tuple[float, float, float]:  # noqa: B008
    """The CG's pose ``(x, y, yaw)`` [m, m, rad] of ``slot`` on ``reference`` (from its origin)."""
    s = float(reference.curve.wrap(slot.arc_length(reference, 0.0)))
    p = np.asarray(reference.curve.position(s), dtype=float).reshape(2)
    return float(p[0]), float(p[1]), float(np.asarray(reference.curve.heading(s)).reshape(()))


def make_multi_env(map_name: Any, vehicle: VehicleParams, agents: int) -> Any:
    """The gym with ``agents`` agents of ``vehicle`` (:func:`~vpbo.integrations.f1tenth_gym.gym_config`), unrendered."""
    if isinstance(agents, bool) or not isinstance(agents, int) or agents < 1:
        raise ConfigError(f"the gym needs at least one agent, got {agents!r}")
    gymnasium = _require_gym()
    return gymnasium.make("f1tenth_gym:f1tenth-v0", config={**gym_config(map_name, vehicle), "num_agents": agents})


@dataclass(frozen=True)
class GymCar:
    """One agent of a race in the gym.

    Attributes
    ----------
    name
        Its name in the outputs.
    controller
        Its controller.
    start
        Start pose of its CG ``(x, y, yaw)`` [m, m, rad] (:func:`start_pose`).
    """

    name: str
    controller: Controller
    start: tuple[float, float, float]


@dataclass(frozen=True)
class GymContact:
    """Two agents' bodies touching in the gym, at its first step.

    Attributes
    ----------
    t
        Time [s].
    cars
        The two agents, the lower index first.
    x, y
        Midpoint of their CGs [m].
    """

    t: float
    cars: tuple[int, int]
    x: float
    y: float


@dataclass(frozen=True)
class GymPass:
    """A change of order: car ``car`` passes car ``passed``.

    Attributes
    ----------
    t
        Time of the first gym step with the new order [s].
    car, passed
        The passing and the passed agent.
    x, y
        The passing agent's CG then [m].
    lap
        Its lap then [-], from 0.
    """

    t: float
    car: int
    passed: int
    x: float
    y: float
    lap: int


@dataclass(frozen=True)
class GymCarResult:
    """One agent's race.

    Attributes
    ----------
    name
        Its name.
    lap_times
        Its completed laps [s] (the first from the standing start, from the start line).
    solve_times
        Its controller's computation time per tick [s].
    max_speed
        Highest ``linear_vel_x`` seen [m/s].
    """

    name: str
    lap_times: tuple[float, ...]
    solve_times: tuple[float, ...] = field(default=(), repr=False)
    max_speed: float = 0.0


@dataclass(frozen=True)
class GymHeadToHead:
    """A race of several agents in the gym.

    Attributes
    ----------
    cars
        Each agent's laps.
    laps_requested
        Laps of the finisher [-].
    contacts
        Agent-to-agent contacts, in time order.
    passes
        Changes of order, in time order.
    event
        Why the race stopped early (``"contact ..."``, ``"collision ..."`` with the map,
        ``"timeout ..."``), or ``""``.
    wall_collision
        Index of the agent that hit the map, or ``None``.
    wall_contact
        At that collision: whether the agent's footprint touches the map's occupied cells
        (:func:`~vpbo.integrations.f1tenth_gym.footprint_contact`; the gym's map collision is its
        lidar's time to collision, which can fire near a wall without contact); ``None`` otherwise.
    """

    cars: tuple[GymCarResult, ...]
    laps_requested: int
    contacts: tuple[GymContact, ...] = ()
    passes: tuple[GymPass, ...] = ()
    event: str = ""
    wall_collision: int | None = None
    wall_contact: bool | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain types: per car its laps and mean tick, the contacts, the passes, the event."""
        return {
            "laps_requested": self.laps_requested, "event": self.event, "wall_collision": self.wall_collision,
            "wall_contact": self.wall_contact,
            "cars": [{"name": c.name, "laps": len(c.lap_times), "lap_times": list(c.lap_times),
                      "max_speed": c.max_speed,
                      "mean_tick_ms": 1e3 * float(np.mean(c.solve_times)) if c.solve_times else None}
                     for c in self.cars],
            "contacts": [{"t": c.t, "cars": list(c.cars), "x": c.x, "y": c.y} for c in self.contacts],
            "passes": [{"t": p.t, "car": p.car, "passed": p.passed, "x": p.x, "y": p.y, "lap": p.lap}
                       for p in self.passes],
        }

    def lines(self) -> list[str]:
        """Per-car laps, the contacts, the passes and the event, as text."""
        out = []
        for c in self.cars:
            laps = ", ".join(f"{t:.3f}" for t in c.lap_times) or "none"
            out.append(f"{c.name}: {len(c.lap_times)} laps [s]: {laps}")
        out.append(f"contacts: {len(self.contacts)}")
        out += [f"  t={c.t:.2f} s at ({c.x:.2f}, {c.y:.2f}): {self.cars[c.cars[0]].name} and "
                f"{self.cars[c.cars[1]].name}" for c in self.contacts]
        out.append(f"passes: {len(self.passes)}")
        out += [f"  t={p.t:.2f} s at ({p.x:.2f}, {p.y:.2f}), lap {p.lap}: {self.cars[p.car].name} passes "
                f"{self.cars[p.passed].name}" for p in self.passes]
        if self.event:
            out.append(f"stopped: {self.event}")
        return out


def race_in_gym_multi(
    cars: Sequence[GymCar], env: Any, track: Track, laps: int, *, lap_timeout: float = 60.0,
    control_period: float = CONTROL_PERIOD, finisher: int = 0, stop_at_contact: bool = True,
) -> GymHeadToHead:
    """Race ``cars`` in ``env`` (agent ``k`` is car ``k``) from a standing start (see the module notes).

    Parameters
    ----------
    cars
        The agents, as many as the environment has (:func:`make_multi_env`).
    env
        The gym, ``features`` observation.
    track
        The vpbo track of the gym's map: progress, laps and order.
    laps
        Laps of ``finisher`` [-].
    lap_timeout
        Longest allowed lap of any car [s].
    control_period
        Controller period [s], a multiple of the gym's step.
    finisher
        The car whose last lap ends the race.
    stop_at_contact
        Stop at the first contact between two agents (else record it and race on).

    Raises
    ------
    ConfigError
        No cars, a finisher that is none of them, or a control period that is not a multiple of the gym's step.
    """
    n = len(cars)
    if n == 0 or not 0 <= finisher < n:
        raise ConfigError(f"race_in_gym_multi needs cars and a finisher among them (got {n} cars, finisher {finisher})")
    raw = env.unwrapped
    dt = float(raw.timestep)
    hold = round(control_period / dt)
    if hold < 1 or abs(hold * dt - control_period) > 1e-9:
        raise ConfigError(f"control period {control_period} s is not a multiple of the gym's step {dt} s")
    size = (float(raw.params["length"]), float(raw.params["width"]))
    obs, _ = env.reset(options={"poses": np.array([c.start for c in cars], dtype=float)})
    t = 0.0
    length = track.length
    observations = [observation_from_gym(obs[f"agent_{k}"], t) for k in range(n)]
    for car, o in zip(cars, observations, strict=True):
        car.controller.reset(o)
    line = float(track.project(np.array(cars[0].start[:2]))[0])
    s_prev = [float(track.project(np.array([o.x, o.y]))[0]) for o in observations]
    progress = [wrap_offset(s - line, length) for s in s_prev]
    lap_times: list[list[float]] = [[] for _ in range(n)]
    lap_start = [0.0] * n
    solve: list[list[float]] = [[] for _ in range(n)]
    max_speed = [0.0] * n
    contacts: list[GymContact] = []
    passes: list[GymPass] = []
    touching: set[tuple[int, int]] = set()
    order = np.sign(np.subtract.outer(progress, progress))
    event, wall, wall_contact = "", None, None
    while len(lap_times[finisher]) < laps and not event:
        actions = np.zeros((n, 2), dtype=np.float32)
        for k, car in enumerate(cars):
            me = observations[k]
            if isinstance(car.controller, OpponentAware):
                seen = tuple(TrackedCar(car=j, t=t, x=o.x, y=o.y, psi=o.psi, speed=float(np.hypot(o.vx, o.vy)),
                                        length=size[0], width=size[1])
                             for j, o in enumerate(observations) if j != k)
                out = car.controller.step_with_opponents(me, seen)
            else:
                out = car.controller.step(me)
            solve[k].append(out.solve_time)
            actions[k] = action_from_command(out.command)[0]
        deltas: list[list[float]] = [[] for _ in range(n)]
        for _ in range(hold):
            obs, _, _, _, _ = env.step(actions)
            t += dt
            agents = [obs[f"agent_{k}"] for k in range(n)]
            for k, agent in enumerate(agents):
                deltas[k].append(float(agent["delta"]))
                x, y = float(agent["pose_x"]), float(agent["pose_y"])
                s = float(track.project(np.array([x, y]))[0])
                progress[k] += wrap_offset(s - s_prev[k], length)
                s_prev[k] = s
                max_speed[k] = max(max_speed[k], float(agent["linear_vel_x"]))
                if progress[k] >= (len(lap_times[k]) + 1) * length:
                    lap_times[k].append(t - lap_start[k])
                    lap_start[k] = t
            now = np.sign(np.subtract.outer(progress, progress))
            for a, b in zip(*np.nonzero((now > 0) & (order < 0)), strict=True):
                ag = agents[int(a)]
                passes.append(GymPass(t=t, car=int(a), passed=int(b), x=float(ag["pose_x"]),
                                      y=float(ag["pose_y"]), lap=len(lap_times[int(a)])))
            order = np.where(now != 0, now, order)
            event, wall = _collisions(raw, agents, t, contacts, touching, lap_times)
            if wall is not None:
                ag = agents[wall]
                wall_contact, clearance = footprint_contact(raw.track, float(ag["pose_x"]), float(ag["pose_y"]),
                                                            float(ag["pose_theta"]), *size)
                event += ("; the footprint touches the map's walls" if wall_contact else
                          f"; no contact: the footprint is {clearance:.3f} m from the nearest wall")
            if event and not (stop_at_contact or wall is not None):
                event = ""
            if not event:
                late = [k for k in range(n) if t - lap_start[k] > lap_timeout]
                if late:
                    event = f"timeout: lap {len(lap_times[late[0]]) + 1} of {cars[late[0]].name} longer than " \
                            f"{lap_timeout:g} s"
            if event or len(lap_times[finisher]) >= laps:
                break
        observations = [observation_from_gym(obs[f"agent_{k}"], t, observations[k].psi,
                                             delta=float(np.mean(deltas[k][-2:]))) for k in range(n)]
    return GymHeadToHead(
        cars=tuple(GymCarResult(c.name, tuple(lap_times[k]), tuple(solve[k]), max_speed[k])
                   for k, c in enumerate(cars)),
        laps_requested=laps, contacts=tuple(contacts), passes=tuple(passes), event=event, wall_collision=wall,
        wall_contact=wall_contact)


def _collisions(raw: Any, agents: list[Any], t: float, contacts: list[GymContact], touching: set[tuple[int, int]],
                lap_times: list[list[float]]) -> tuple[str, int | None]:
    """Record the contacts that start now; the event to stop at (a contact or a collision with the map)."""
    index = np.asarray(raw.sim.collision_idx, dtype=float).reshape(-1)
    event, wall = "", None
    now: set[tuple[int, int]] = set()
    for k, agent in enumerate(agents):
        other = int(index[k]) if index.size > k else -1
        if 0 <= other != k:
            now.add((min(k, other), max(k, other)))
        if int(agent["collision"]) and wall is None:
            wall = k
            event = f"collision with the map: car {k} at t={t:.2f} s (lap {len(lap_times[k]) + 1})"
    for pair in sorted(now - touching):
        a, b = (agents[i] for i in pair)
        contacts.append(GymContact(t=t, cars=pair, x=0.5 * (float(a["pose_x"]) + float(b["pose_x"])),
                                   y=0.5 * (float(a["pose_y"]) + float(b["pose_y"]))))
        if not event:
            event = f"contact: cars {pair[0]} and {pair[1]} at t={t:.2f} s"
    touching.clear()
    touching.update(now)
    return event, wall
