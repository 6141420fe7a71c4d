"""Cutting logs into the segments of the fit and the windows held out for validation.

Each log's measurement grid is cut into chunks of two fit segments; every
:attr:`~vpbo.ident.fit.FitSettings.holdout_every`-th chunk (from the third on) is held out of
the fit and serves the open-loop validation, the others are fitted. Segments where the car
stands or crawls (mean speed below ``min_speed``) carry no information on the dynamics and are
dropped.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vpbo.ident.logs import DriveLog, Grid
from vpbo.ident.model import CommandSignal

__all__ = ["LogData", "prepare"]


@dataclass(frozen=True)
class LogData:
    """One log, prepared for the fit.

    Attributes
    ----------
    log
        The log.
    grid
        Its measurements on the fit's grid.
    commands
        Its command signal (clipped to the base car's ranges).
    fit_starts
        Grid index of the first point of every fit segment, shape (S,).
    contiguous
        ``contiguous[k]``: fit segment ``k + 1`` starts where segment ``k`` ends, shape (S - 1,).
    holdout_starts
        Grid index of the first point of every held-out window, shape (H,).
    """

    log: DriveLog
    grid: Grid
    commands: CommandSignal
    fit_starts: np.ndarray = field(repr=False)
    contiguous: np.ndarray = field(repr=False)
    holdout_starts: np.ndarray = field(repr=False)


def prepare(log: DriveLog, *, dt: float, segment_steps: int, window_steps: int, holdout_every: int,
            min_speed: float, v_max: float, steer_max: float) -> LogData:
    """Cut ``log`` into fit segments and held-out windows (see the module notes).

    Parameters
    ----------
    log
        A checked log.
    dt
        Grid step [s].
    segment_steps
        Grid steps per fit segment [-].
    window_steps
        Grid steps of a held-out window [-] (at most two segments' worth).
    holdout_every
        Every this-many-th chunk is held out [-]; 0 holds out nothing.
    min_speed
        Segments of a lower mean measured speed are dropped [m/s].
    v_max, steer_max
        The command ranges [m/s, rad].
    """
    grid = log.resampled(dt)
    commands = CommandSignal(log.cmd_t, np.clip(log.cmd_v, 0.0, v_max), np.clip(log.cmd_delta, -steer_max, steer_max))
    chunk = 2 * segment_steps
    n_chunks = (grid.t.size - 1) // chunk
    fit: list[int] = []
    held: list[int] = []
    speed = grid.meas[:, 3]
    for c in range(n_chunks):
        start = c * chunk
        if holdout_every > 0 and c % holdout_every == 2 % holdout_every and c >= 2:
            if np.mean(speed[start:start + window_steps + 1]) >= min_speed and start + window_steps < grid.t.size:
                held.append(start)
            continue
        for k in (start, start + segment_steps):
            if np.mean(speed[k:k + segment_steps + 1]) >= min_speed:
                fit.append(k)
    starts = np.array(fit, dtype=int)
    contiguous = np.diff(starts) == segment_steps if starts.size > 1 else np.zeros(0, dtype=bool)
    return LogData(log, grid, commands, starts, contiguous, np.array(held, dtype=int))
