"""Figures of closed-loop runs: trajectory coloured by speed, speed over s, solve times, cost.

Like :mod:`vpbo.viz.track`, nothing here touches pyplot's global state; new
axes come from :func:`vpbo.viz.figure.axes_for`.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.axes import Axes

from vpbo.viz.figure import axes_for, new_figure, save_figure
from vpbo.viz.track import plot_track

if TYPE_CHECKING:
    from vpbo.race import RaceLog
    from vpbo.raceline import Raceline
    from vpbo.track import Track

LEGEND_LAPS = 6
"""Largest number of laps :func:`plot_speed_over_s` labels one by one."""


def plot_trajectory(
    log: RaceLog, track: Track | None = None, ax: Axes | None = None, lap: int | None = None
) -> Axes:
    """Driven path on the track, coloured by speed [m/s].

    Parameters
    ----------
    log
        The run.
    track
        Its track (boundaries drawn in black, see :func:`vpbo.viz.track.plot_track`);
        ``None`` draws the path alone.
    ax
        Axes to draw on (a new figure if None).
    lap
        Only this lap (all samples if None).

    Returns
    -------
    matplotlib.axes.Axes
        The axes, with equal aspect, metres on both axes and a colourbar of
        the speed [m/s].
    """
    ax = axes_for(ax, (7.0, 5.0))
    if track is not None:
        plot_track(track, ax, centerline=False)
    rows = log.samples if lap is None else log.lap_samples(lap)
    speed = np.hypot(rows[:, 4], rows[:, 5])
    sc = ax.scatter(rows[:, 1], rows[:, 2], c=speed, s=2, cmap="viridis")
    ax.figure.colorbar(sc, ax=ax, label="speed [m/s]")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{log.controller} on {log.track}")
    return ax


def profile_over_centerline(reference: Raceline, track: Track) -> tuple[np.ndarray, np.ndarray]:
    """The reference profile over the abscissa of a race's laps: progress along the centerline.

    A race measures progress on the track's centerline from the foot point
    of the reference line's start (``s = 0``); this maps every node of the
    reference line to that progress.

    Parameters
    ----------
    reference
        The reference line with its speed profile.
    track
        Its track.

    Returns
    -------
    x : numpy.ndarray
        (M,) progress along the centerline from the start, in ``[0, L)`` [m], rising.
    v : numpy.ndarray
        (M,) profile speed at those points [m/s].
    """
    s_c, _ = track.project(reference.curve.xy)
    s0, _ = track.project(reference.curve.position(0.0))
    x = np.mod(s_c - float(s0), track.length)
    x = np.where(x > track.length - 1e-6, 0.0, x)  # the start node itself, a rounding error below L
    order = np.argsort(x, kind="stable")
    return x[order], np.asarray(reference.v)[order]


def plot_speed_over_s(
    log: RaceLog, reference: Raceline | None = None, ax: Axes | None = None, lap: int | None = None,
    track: Track | None = None,
) -> Axes:
    """Speed [m/s] over the lap's progress [m], with the reference profile (RVP) if given.

    Parameters
    ----------
    log
        The run.
    reference
        The reference line whose profile is drawn dashed: over the same
        progress along the centerline as the laps when ``track`` is given
        (:func:`profile_over_centerline`), else over its own arc length [m].
    ax
        Axes to draw on (a new figure if None).
    lap
        Only this lap (all laps if None); with up to :data:`LEGEND_LAPS`
        laps each is labelled in the legend.
    track
        The race's track.

    Returns
    -------
    matplotlib.axes.Axes
    """
    ax = axes_for(ax, (7.0, 5.0))
    laps = [lap] if lap is not None else sorted({int(v) for v in log.column("lap")})
    for i in laps:
        rows = log.lap_samples(i)
        if rows.shape[0] < 2:
            continue
        prog = rows[:, 10] - rows[0, 10]
        label = f"lap {i}" if len(laps) <= LEGEND_LAPS else None
        ax.plot(prog, np.hypot(rows[:, 4], rows[:, 5]), lw=0.8, alpha=0.7, label=label)
    if reference is not None:
        x, v = profile_over_centerline(reference, track) if track is not None else (reference.s, reference.v)
        ax.plot(x, v, "k--", lw=1, label="reference profile")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small")
    ax.set_xlabel("progress in lap [m]")
    ax.set_ylabel("speed [m/s]")
    return ax


def plot_solve_times(log: RaceLog, ax: Axes | None = None) -> Axes:
    """Histogram of the controller's computation time per tick [ms]."""
    ax = axes_for(ax, (7.0, 5.0))
    t = log.column("solve_time")
    t = t[np.isfinite(t)] * 1e3
    ax.hist(t, bins=50)
    ax.set_xlabel("computation time per tick [ms]")
    ax.set_ylabel("ticks")
    return ax


def plot_cost(log: RaceLog, ax: Axes | None = None) -> Axes:
    """Plan cost over time (the paper's Fig. 8)."""
    ax = axes_for(ax, (7.0, 5.0))
    t, c = log.column("t"), log.column("cost")
    ok = np.isfinite(c)
    ax.plot(t[ok], c[ok], lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("plan cost [-]")
    return ax


def save_race_figures(
    log: RaceLog, track: Track, reference: Raceline, directory: str | os.PathLike[str]
) -> list[str]:
    """Write trajectory.png, speed.png, solve_time.png (and cost.png) into ``directory``."""
    paths = []
    jobs = [("trajectory.png", lambda ax: plot_trajectory(log, track, ax)),
            ("speed.png", lambda ax: plot_speed_over_s(log, reference, ax, track=track)),
            ("solve_time.png", lambda ax: plot_solve_times(log, ax))]
    if np.isfinite(log.column("cost")).any():
        jobs.append(("cost.png", lambda ax: plot_cost(log, ax)))
    for name, draw in jobs:
        fig = new_figure()
        draw(fig.add_subplot())
        path = os.path.join(os.fspath(directory), name)
        save_figure(fig, path, dpi=110)
        paths.append(path)
    return paths
