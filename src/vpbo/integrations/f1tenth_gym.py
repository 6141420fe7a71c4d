"""Race any vpbo controller in the F1TENTH gym (f1tenth_gym v1.0.0, gymnasium API).

Install the gym from its repository (its ``v1.0.0`` branch, ``pip install -e .``
in the checkout), or ``pip install "vpbo[gym]"`` where the gym's package is
available. The pieces, each usable alone:

* :func:`gym_params`: the gym's ``params`` dictionary for a
  :class:`~vpbo.vehicle.VehicleParams` (the ``f1tenth_gym`` preset gives the
  gym's default car).
* :func:`gym_config`: the environment config: one agent, ``timestep`` 0.01 s,
  the single-track model ``"st"`` with RK4, actions ``[speed,
  steering_angle]`` and the ``features`` observation in :data:`FEATURES`
  (the ``original`` one has no steering angle and a zero lateral velocity).
* :func:`observation_from_gym`: one agent's features as a vpbo
  :class:`~vpbo.control.Observation`. The gym's conventions (CommonRoad's
  single-track model): ``pose_x``, ``pose_y`` are the centre of gravity in
  the map frame [m], the same point vpbo observes; ``pose_theta`` is the
  yaw [rad] wrapped to ``[0, 2 pi)``, unwrapped here next to the previous
  yaw (vpbo's controllers expect a continuous yaw); ``linear_vel_x``,
  ``linear_vel_y`` are ``V cos(beta)``, ``V sin(beta)``, the body-frame
  velocity [m/s]; ``ang_vel_z`` is the yaw rate [rad/s]; ``delta`` the
  steering angle [rad].
* :func:`action_from_command`: a vpbo :class:`~vpbo.control.Command` as the
  gym's action, shape ``(1, 2)``, ``[[steering angle, speed]]``.
* :func:`race_in_gym`: the closed loop, from the start pose of
  :func:`vpbo.race.run_race` (the reference line's origin, at its heading).
  The controller runs every
  :data:`CONTROL_PERIOD` (20 Hz, as in :func:`vpbo.race.run_race`) and its
  command is held for the gym steps in between. The gym's steering servo
  moves at its full rate towards the command and overshoots by up to one
  step (``sv_max * timestep``, 0.032 rad), so the steering angle read at a
  fixed phase of the hold is biased to one side: the adapter reads the
  mean of the last two steps. Laps are counted here, by the car's progress
  along the vpbo track (the gym ends its episode after two laps), and the
  race stops at the first collision or at ``lap_timeout``. At a collision
  :func:`footprint_contact` says whether the car's footprint touched the
  map's occupied cells: the gym's collision is its lidar's time to
  collision, which can fire near a wall without contact.
* :class:`GymRace`: its result, with :meth:`GymRace.table` the lap-time
  table of ``vpbo race``.

Tracks go into the gym with ``vpbo tracks export TRACK MAPS --format
f1tenth_gym`` (:func:`vpbo.export.export_track` with ``layout="f1tenth_gym"``);
:func:`load_gym_track` reads such a folder, or a track folder of
``f1tenth_racetracks`` (the maps the gym's users race), with the gym's own
loaders, and :func:`track_from_gym_map` makes the vpbo track from the same map.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vpbo.control import Command, Controller, Observation
from vpbo.errors import ConfigError, TrackError
from vpbo.geometry.angles import wrap_angle, wrap_offset
from vpbo.raceline import Raceline
from vpbo.track import Track
from vpbo.vehicle import VehicleParams

GYM_TIMESTEP = 0.01
"""Integration step of the gym [s] (its default ``timestep``)."""

CONTROL_PERIOD = 0.05
"""The controller's period [s]: the command is held for ``CONTROL_PERIOD / GYM_TIMESTEP`` gym steps."""

FEATURES: tuple[str, ...] = (
    "pose_x", "pose_y", "pose_theta", "linear_vel_x", "linear_vel_y", "ang_vel_z", "delta", "collision",
)
"""The ``features`` observation the adapter asks the gym for."""


def _require_gym() -> Any:
    try:
        import f1tenth_gym  # noqa: F401
        import gymnasium
    except ImportError:
        raise ConfigError(
            "the F1TENTH gym is not installed: install f1tenth_gym (its v1.0.0 branch: pip install -e . in "
            "its checkout) or pip install \"vpbo[gym]\""
        ) from None
    return gymnasium


def gym_params(vehicle: VehicleParams) -> dict[str, float]:
    """The gym's ``params`` dictionary for ``vehicle``.

    Parameters
    ----------
    vehicle
        A car with linear tyres (``tyre_model="linear"``), such as the
        ``f1tenth_gym`` preset: the gym knows no other tyre.

    Returns
    -------
    dict
        ``mu``, ``C_Sf``, ``C_Sr`` [1/rad], ``lf``, ``lr``, ``h`` [m], ``m``
        [kg], ``I`` [kg m^2], ``s_min``, ``s_max`` [rad], ``sv_min``,
        ``sv_max`` [rad/s], ``v_switch``, ``v_min``, ``v_max`` [m/s],
        ``a_max`` [m/s^2], ``width``, ``length`` [m]. The gym's speed
        controller has the gain ``10 a_max / v_max`` accelerating and
        ``10 a_max / -v_min`` braking, so ``v_min = -10 a_max
        brake_time_constant``; ``v_max`` is the car's top speed, and its
        gain matches ``speed_time_constant`` only when ``v_max = 10 a_max
        speed_time_constant`` (true of the preset).

    Raises
    ------
    ConfigError
        For Magic-Formula tyres, or a drive limit without ``accel_switch_speed``.
    """
    if not vehicle.linear_tyres:
        raise ConfigError("the F1TENTH gym simulates linear tyres only: use a vehicle with tyre_model: linear "
                          "(such as the f1tenth_gym preset)")
    if vehicle.accel_switch_speed <= 0.0:
        raise ConfigError("the F1TENTH gym's drive limit needs accel_switch_speed (its v_switch) > 0")
    return {
        "mu": vehicle.mu, "C_Sf": vehicle.c_sf, "C_Sr": vehicle.c_sr, "lf": vehicle.l_f, "lr": vehicle.l_r,
        "h": vehicle.h_cg, "m": vehicle.mass, "I": vehicle.inertia_z,
        "s_min": -vehicle.steer_max, "s_max": vehicle.steer_max,
        "sv_min": -vehicle.steer_rate_max, "sv_max": vehicle.steer_rate_max,
        "v_switch": vehicle.accel_switch_speed, "a_max": vehicle.accel_max,
        "v_min": -10.0 * vehicle.accel_max * vehicle.brake_tau, "v_max": vehicle.v_max,
        "width": vehicle.width, "length": vehicle.length,
    }


def gym_config(map_name: Any, vehicle: VehicleParams) -> dict[str, Any]:
    """The environment config for ``gymnasium.make("f1tenth_gym:f1tenth-v0", config=...)``.

    Parameters
    ----------
    map_name
        A map name in the gym's maps folder, or a gym ``Track`` object
        (:func:`load_gym_track`).
    vehicle
        The car (:func:`gym_params`).
    """
    return {
        "map": map_name, "params": gym_params(vehicle), "num_agents": 1, "timestep": GYM_TIMESTEP,
        "ego_idx": 0, "integrator": "rk4", "model": "st", "control_input": ["speed", "steering_angle"],
        "observation_config": {"type": "features", "features": list(FEATURES)},
        "reset_config": {"type": None},
    }


def _map_yaml(folder: Path) -> Path:
    found = sorted(folder.glob("*_map.yaml"))
    if len(found) != 1:
        raise ConfigError(f"{folder}: expected one <name>_map.yaml, found {len(found)}")
    return found[0]


def load_gym_track(folder: str | os.PathLike[str]) -> Any:
    """A gym ``Track`` from a map folder, read with the gym's own loaders.

    Parameters
    ----------
    folder
        A folder holding one ``<name>_map.yaml`` and its image: a folder written by ``vpbo tracks
        export --format f1tenth_gym``, or a track folder of ``f1tenth_racetracks`` (the maps the
        gym's users race; ``Spielberg`` is the gym's example map). Its ``<name>_centerline.csv``
        and ``<name>_raceline.csv`` are read when present (the raceline defaults to the
        centerline, as in the gym).

    The steps are those of the gym's ``Track.from_track_name``, which finds maps by name only in
    its own maps folder: ``Track.load_spec``, the image flipped and thresholded at 128,
    ``Raceline.from_centerline_file`` and ``Raceline.from_raceline_file``.
    """
    _require_gym()
    from f1tenth_gym.envs.track import Raceline
    from f1tenth_gym.envs.track import Track as GymTrack
    from PIL import Image
    from PIL.Image import Transpose

    path = Path(folder)
    yaml_path = _map_yaml(path)
    name = yaml_path.name[: -len("_map.yaml")]
    spec = GymTrack.load_spec(track=name, filespec=str(yaml_path))
    image = Image.open(path / str(spec.image)).transpose(Transpose.FLIP_TOP_BOTTOM)
    occupancy = np.array(image.convert("L")).astype(np.float32)
    occupancy[occupancy <= 128] = 0.0
    occupancy[occupancy > 128] = 255.0
    center_csv, race_csv = path / f"{name}_centerline.csv", path / f"{name}_raceline.csv"
    centerline = Raceline.from_centerline_file(center_csv) if center_csv.is_file() else None
    raceline = Raceline.from_raceline_file(race_csv) if race_csv.is_file() else centerline
    image_path = Path(str(spec.image))
    return GymTrack(spec=spec, occupancy_map=occupancy, filepath=str((path / image_path.stem).absolute()),
                    ext=image_path.suffix, centerline=centerline, raceline=raceline)


def track_from_gym_map(folder: str | os.PathLike[str], *, smooth: float | None = None) -> Track:
    """The vpbo track of the map the gym races in ``folder`` (:func:`load_gym_track`), made from that map.

    :func:`vpbo.track.frommap.track_from_map` on the folder's ``<name>_map.yaml``: the region around
    one infield, the centerline equidistant from the walls. When the folder has a
    ``<name>_centerline.csv``, the track starts nearest to its first point and runs in its direction;
    else it starts nearest to the origin, counter-clockwise.

    Parameters
    ----------
    folder
        The map folder.
    smooth
        Smoothing tolerance of the centerline [m] (``--smooth`` of ``vpbo tracks from-map``).
    """
    from vpbo.track.frommap import track_from_map
    from vpbo.track.io import read_track_csv
    from vpbo.track.mapfile import read_map

    path = Path(folder)
    yaml_path = _map_yaml(path)
    name = yaml_path.name[: -len("_map.yaml")]
    direction, start = "ccw", None
    csv = path / f"{name}_centerline.csv"
    if csv.is_file():
        xy = read_track_csv(csv).xy
        x, y = xy.T
        direction = "ccw" if float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)) > 0 else "cw"
        start = (float(xy[0, 0]), float(xy[0, 1]))
    grid = read_map(yaml_path)
    try:
        found = track_from_map(grid, name=name, start=start, direction=direction, smooth=smooth)
    except TrackError:
        if start is None:
            raise
        found = track_from_map(grid, name=name, direction=direction, smooth=smooth)  # the CSV's start is off the map
    return found.track


def footprint_contact(gym_track: Any, x: float, y: float, psi: float, length: float, width: float
                      ) -> tuple[bool, float]:
    """Whether a car's footprint touches the occupied cells of the gym's map, and its clearance.

    Parameters
    ----------
    gym_track
        The gym's ``Track`` (``env.unwrapped.track``): its ``occupancy_map`` (0 occupied, 255 free,
        row 0 at the origin's ``y``), ``spec.resolution`` and ``spec.origin``.
    x, y, psi
        The footprint's centre (the gym's pose, the CG) [m] and heading [rad].
    length, width
        The footprint [m].

    Returns
    -------
    touches : bool
        An occupied cell (or the outside of the map) under the footprint, sampled every half cell.
    clearance : float
        Distance from the footprint's sampled points to the nearest occupied cell's edge [m], 0 when
        it touches.
    """
    from scipy import ndimage

    res = float(gym_track.spec.resolution)
    ox, oy = float(gym_track.spec.origin[0]), float(gym_track.spec.origin[1])
    occ = np.asarray(gym_track.occupancy_map) < 128
    step = 0.5 * res
    u = np.arange(-0.5 * length, 0.5 * length + 1e-9, step)
    v = np.arange(-0.5 * width, 0.5 * width + 1e-9, step)
    uu, vv = (a.ravel() for a in np.meshgrid(u, v))
    c, s = math.cos(psi), math.sin(psi)
    cols = np.floor((x + c * uu - s * vv - ox) / res).astype(int)
    rows = np.floor((y + s * uu + c * vv - oy) / res).astype(int)
    inside = (rows >= 0) & (rows < occ.shape[0]) & (cols >= 0) & (cols < occ.shape[1])
    if not np.all(inside) or np.any(occ[rows, cols]):
        return True, 0.0
    r0, r1 = max(int(rows.min()) - 40, 0), min(int(rows.max()) + 41, occ.shape[0])
    c0, c1 = max(int(cols.min()) - 40, 0), min(int(cols.max()) + 41, occ.shape[1])
    window = occ[r0:r1, c0:c1]
    if not np.any(window):
        return False, 40.0 * res
    dist = ndimage.distance_transform_edt(~window) * res
    return False, max(float(np.min(dist[rows - r0, cols - c0])) - 0.5 * res, 0.0)


def observation_from_gym(features: Mapping[str, Any], t: float, previous_psi: float | None = None,
                         delta: float | None = None) -> Observation:
    """One agent's ``features`` observation as a vpbo :class:`~vpbo.control.Observation`.

    Parameters
    ----------
    features
        The agent's dictionary (``obs["agent_0"]``) with the keys of :data:`FEATURES`.
    t
        Time [s].
    previous_psi
        The previous observation's (continuous) yaw [rad]: the yaw is unwrapped next to it;
        ``None``: ``pose_theta`` wrapped to ``(-pi, pi]``.
    delta
        Steering angle to report [rad] (the adapter's filtered reading); ``None``: ``features["delta"]``.
    """
    theta = float(features["pose_theta"])
    psi = wrap_angle(theta) if previous_psi is None else previous_psi + wrap_angle(theta - previous_psi)
    return Observation(
        t=t, x=float(features["pose_x"]), y=float(features["pose_y"]), psi=float(psi),
        vx=float(features["linear_vel_x"]), vy=float(features["linear_vel_y"]),
        yaw_rate=float(features["ang_vel_z"]), delta=float(features["delta"]) if delta is None else float(delta),
    )


def action_from_command(command: Command) -> np.ndarray:
    """The gym's action for a command: ``[[steering angle [rad], speed [m/s]]]``, shape ``(1, 2)``, float32."""
    return np.array([[command.delta, command.v]], dtype=np.float32)


@dataclass(frozen=True)
class GymRace:
    """A race in the gym.

    Attributes
    ----------
    controller
        The controller's name.
    lap_times
        Completed laps [s], the first from the standing start.
    laps_requested
        Laps asked for [-].
    event
        Why the race stopped early (``"collision ..."``, ``"timeout ..."``), or ``""``.
    solve_times
        The controller's computation time per tick [s].
    max_speed
        Highest ``linear_vel_x`` seen [m/s].
    contact
        For a race stopped by a gym collision: whether the car's footprint touched the map's occupied
        cells there (:func:`footprint_contact`); ``None`` otherwise. The gym flags a collision from its
        lidar's time to collision (``ttc_thresh`` 0.005 s), which can fire near a wall without contact
        (f1tenth_gym issue #91).
    clearance
        The footprint's distance from the nearest occupied cell at that collision [m] (0 on contact).
    """

    controller: str
    lap_times: tuple[float, ...]
    laps_requested: int
    event: str = ""
    solve_times: tuple[float, ...] = field(default=(), repr=False)
    max_speed: float = 0.0
    contact: bool | None = None
    clearance: float | None = None

    @property
    def completed(self) -> bool:
        """Every requested lap completed."""
        return len(self.lap_times) >= self.laps_requested

    @property
    def mean_lap_time(self) -> float:
        """Mean of the laps after the first (the flying laps) [s]; the first lap if it is the only one."""
        laps = self.lap_times[1:] or self.lap_times
        return float(np.mean(laps)) if laps else float("nan")

    def table(self, limits_lap_time: float | None = None) -> list[str]:
        """The lap-time table, one lap a line, then the mean of the flying laps (and its share of the limits)."""
        lines = [f"{self.controller} in the F1TENTH gym: {len(self.lap_times)}/{self.laps_requested} laps"]
        lines += [f"  lap {i + 1:>3}  {t:8.3f} s" for i, t in enumerate(self.lap_times)]
        tail = f"  mean flying lap {self.mean_lap_time:.3f} s"
        if limits_lap_time is not None and self.lap_times:
            tail += f" ({100 * limits_lap_time / self.mean_lap_time:.1f} % of the vehicle limits' speed)"
        lines.append(tail)
        if self.solve_times:
            lines.append(f"  mean CT {1e3 * float(np.mean(self.solve_times)):.2f} ms, max v {self.max_speed:.2f} m/s")
        if self.event:
            lines.append(f"  stopped: {self.event}")
        return lines


def race_in_gym(
    controller: Controller,
    env: Any,
    track: Track,
    laps: int,
    *,
    reference: Raceline | None = None,
    start: tuple[float, float, float] | None = None,
    lap_timeout: float = 60.0,
    control_period: float = CONTROL_PERIOD,
    on_lap: Callable[[int, float], None] | None = None,
) -> GymRace:
    """Race ``controller`` for ``laps`` laps in ``env`` from a standing start.

    Parameters
    ----------
    controller
        Any vpbo controller (``make_controller(setup, theta)``).
    env
        A gym environment made with :func:`gym_config` (one agent, ``features`` observation).
    track
        The vpbo track of the gym's map (exported to it, or made from it with
        :func:`track_from_gym_map`): the lap counting.
    laps
        Laps to race [-].
    reference
        The controller's reference line (``setup.reference``): the car starts at its origin, at its
        heading, where :func:`vpbo.race.run_race` starts it, so that a race here and one in vpbo's
        simulator start from the same pose.
    start
        Start pose ``(x, y, yaw)`` of the CG [m, m, rad] instead (one of ``reference`` and ``start``
        is needed).
    lap_timeout
        Longest allowed lap [s].
    control_period
        Controller period [s], a multiple of the gym's timestep.
    on_lap
        Called with the lap number and its time after each lap.

    Raises
    ------
    ConfigError
        Neither ``reference`` nor ``start``, or a control period that is not a multiple of the gym's step.
    """
    dt = float(env.unwrapped.timestep)
    hold = round(control_period / dt)
    if hold < 1 or abs(hold * dt - control_period) > 1e-9:
        raise ConfigError(f"control period {control_period} s is not a multiple of the gym's step {dt} s")
    if start is None:
        if reference is None:
            raise ConfigError("race_in_gym needs the reference line (reference=setup.reference) or a start pose")
        p = np.asarray(reference.curve.position(0.0), dtype=float).reshape(2)
        start = (float(p[0]), float(p[1]), float(np.asarray(reference.curve.heading(0.0)).reshape(())))
    obs, _ = env.reset(options={"poses": np.array([start], dtype=float)})
    agent = obs["agent_0"]
    t = 0.0
    observation = observation_from_gym(agent, t)
    controller.reset(observation)
    length = track.length
    s_prev = float(track.project(np.array([observation.x, observation.y]))[0])
    progress = 0.0
    lap_start = 0.0
    lap_times: list[float] = []
    solve_times: list[float] = []
    max_speed = 0.0
    event = ""
    contact: bool | None = None
    clearance: float | None = None
    while len(lap_times) < laps and not event:
        out = controller.step(observation)
        solve_times.append(out.solve_time)
        action = action_from_command(out.command)
        deltas = []
        for _ in range(hold):
            obs, _, _, _, _ = env.step(action)
            t += dt
            agent = obs["agent_0"]
            deltas.append(float(agent["delta"]))
            s = float(track.project(np.array([float(agent["pose_x"]), float(agent["pose_y"])]))[0])
            progress += wrap_offset(s - s_prev, length)
            s_prev = s
            max_speed = max(max_speed, float(agent["linear_vel_x"]))
            if progress >= (len(lap_times) + 1) * length and len(lap_times) < laps:
                lap_times.append(t - lap_start)
                lap_start = t
                if on_lap is not None:
                    on_lap(len(lap_times), lap_times[-1])
            if int(agent["collision"]):
                params = env.unwrapped.params
                contact, clearance = footprint_contact(
                    env.unwrapped.track, float(agent["pose_x"]), float(agent["pose_y"]),
                    float(agent["pose_theta"]), float(params["length"]), float(params["width"]))
                seen = "the footprint touches the map's walls" if contact else (
                    f"no contact: the footprint is {clearance:.3f} m from the nearest wall")
                event = f"collision at t={t:.2f} s (lap {len(lap_times) + 1}; {seen})"
                break
            if t - lap_start > lap_timeout:
                event = f"timeout: lap {len(lap_times) + 1} longer than {lap_timeout:g} s"
                break
        observation = observation_from_gym(agent, t, observation.psi, delta=float(np.mean(deltas[-2:])))
    return GymRace(controller=getattr(controller, "name", type(controller).__name__), lap_times=tuple(lap_times),
                   laps_requested=laps, event=event, solve_times=tuple(solve_times), max_speed=max_speed,
                   contact=contact, clearance=clearance)


def make_env(map_name: Any, vehicle: VehicleParams) -> Any:
    """``gymnasium.make("f1tenth_gym:f1tenth-v0", config=gym_config(map_name, vehicle))``, unrendered."""
    gymnasium = _require_gym()
    return gymnasium.make("f1tenth_gym:f1tenth-v0", config=gym_config(map_name, vehicle))
