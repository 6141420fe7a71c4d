"""Driving the F1TENTH gym open loop in an open area and logging it, for ``vpbo identify``.

The gym plays a team's car: :func:`make_open_env` makes the gym with its own default car (no
``params`` passed, so nothing of vpbo's presets goes in) on :func:`open_area`, an empty square
map; :func:`drive_in_gym` feeds it a command sequence (such as
:func:`vpbo.ident.plan.plan_commands`) and records what a localization filter would: the pose
and the forward speed with Gaussian noise, and the commands sent.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vpbo.ident.logs import DriveLog
from vpbo.integrations.f1tenth_gym import FEATURES, GYM_TIMESTEP, _require_gym, gym_config
from vpbo.vehicle import VehicleParams

__all__ = ["drive_in_gym", "make_open_env", "open_area"]


def open_area(size: float = 160.0, resolution: float = 0.1) -> Any:
    """A gym ``Track``: a free square of side ``size`` [m] centred on the origin, walled at its edge."""
    _require_gym()
    from f1tenth_gym.envs.track import Raceline
    from f1tenth_gym.envs.track import Track as GymTrack
    from f1tenth_gym.envs.track.track import TrackSpec

    n = round(size / resolution)
    occupancy = np.full((n, n), 255.0, dtype=np.float32)
    occupancy[:2, :] = occupancy[-2:, :] = occupancy[:, :2] = occupancy[:, -2:] = 0.0
    spec = TrackSpec(name="open_area", image=None, resolution=resolution, origin=(-size / 2, -size / 2, 0.0),
                     negate=0, occupied_thresh=0.65, free_thresh=0.196)
    # The gym's reset functions need a reference line even when the start pose is given: a circle.
    a = np.linspace(0.0, 2.0 * np.pi, 200, endpoint=False)
    ring = Raceline(0.25 * size * np.cos(a), 0.25 * size * np.sin(a), np.ones_like(a))
    return GymTrack(spec=spec, occupancy_map=occupancy, filepath=None, ext=None, centerline=ring, raceline=ring)


def make_open_env(vehicle: VehicleParams | None = None) -> Any:
    """The gym on :func:`open_area`; ``vehicle=None`` keeps the gym's own default car."""
    gymnasium = _require_gym()
    config = gym_config(open_area(), vehicle or VehicleParams.f1tenth_gym())
    if vehicle is None:
        del config["params"]  # the gym's default_config car
    return gymnasium.make("f1tenth_gym:f1tenth-v0", config=config)


def drive_in_gym(env: Any, commands: np.ndarray, *, start: tuple[float, float, float] = (-50.0, 0.0, 0.0),
                 log_every: int = 2, noise: tuple[float, float, float] = (0.02, 0.0175, 0.1),
                 seed: int = 0) -> DriveLog:
    """Feed the gym a command sequence open loop and log it.

    Parameters
    ----------
    env
        A one-agent gym environment with the ``features`` observation (:func:`make_open_env`).
    commands
        Shape (K, 3): time [s], speed [m/s], steering [rad], evenly spaced from 0, each held for
        the gym steps up to the next.
    start
        Start pose ``(x, y, yaw)`` [m, m, rad].
    log_every
        Gym steps between logged measurements [-].
    noise
        Standard deviations of the measurement noise on position [m], yaw [rad] and speed [m/s].
    seed
        Seed of the noise.

    Returns
    -------
    DriveLog
        Pose and forward speed (``linear_vel_x``) every ``log_every`` gym steps, and the commands.
    """
    dt = float(env.unwrapped.timestep) if hasattr(env, "unwrapped") else GYM_TIMESTEP
    obs, _ = env.reset(options={"poses": np.array([start], dtype=float)})
    keys = ("pose_x", "pose_y", "pose_theta", "linear_vel_x")
    assert all(k in FEATURES for k in keys)
    agent = obs["agent_0"]
    rows = [[0.0, *(float(agent[k]) for k in keys)]]
    period = float(commands[1, 0] - commands[0, 0]) if len(commands) > 1 else 0.05
    hold = max(1, round(period / dt))
    step = 0
    for _, v, d in commands:
        action = np.array([[d, v]], dtype=np.float32)
        for _ in range(hold):
            obs, _, _, _, _ = env.step(action)
            step += 1
            if step % log_every == 0:
                agent = obs["agent_0"]
                rows.append([step * dt, *(float(agent[k]) for k in keys)])
    a = np.array(rows)
    log = DriveLog("F1TENTH gym", a[:, 0], a[:, 1], a[:, 2], np.unwrap(a[:, 3]), a[:, 4], commands[:, 0].copy(),
                   commands[:, 1].copy(), commands[:, 2].copy())
    return log.with_noise(pos=noise[0], yaw=noise[1], speed=noise[2], seed=seed)
