"""Figures of closed-loop runs: trajectory coloured by speed, speed over s, solve times, cost.

Like :mod:`vpbo.viz.track`, nothing here touches pyplot's global state; new
axes come from :func:`vpbo.viz.figure.axes_for`.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.axes import Axes
from matplotlib.ticker import FuncFormatter

from vpbo.viz.figure import axes_for, new_figure, save_figure
from vpbo.viz.track import plot_track

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from vpbo.race import RaceLog
    from vpbo.raceline import Raceline
    from vpbo.track import Track

LEGEND_LAPS = 6
"""Largest number of laps :func:`plot_speed_over_s` labels one by one."""


def plot_trajectory(
    log: RaceLog, track: Track | None = None, ax: Axes | None = None, lap: int | None = None,
    reference: Raceline | None = None,
) -> Axes:
    """Driven path on the track, coloured by speed [m/s], with the reference line and the start.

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
    reference
        The controller's reference line, drawn thin and dashed under the path;
        ``None`` leaves it out.

    Returns
    -------
    matplotlib.axes.Axes
        The axes, with equal aspect, metres on both axes, a colourbar of the
        speed [m/s], the start marked by a dot and an arrow in the direction
        of travel, and a title naming the laps drawn.
    """
    ax = axes_for(ax, (7.0, 5.0))
    if track is not None:
        plot_track(track, ax, centerline=False)
    if reference is not None:
        xy = np.vstack([reference.curve.xy, reference.curve.xy[:1]])
        ax.plot(xy[:, 0], xy[:, 1], color="0.45", linestyle="--", linewidth=0.8,
                label=f"reference line ({reference.kind})")
    rows = log.samples if lap is None else log.lap_samples(lap)
    speed = np.hypot(rows[:, 4], rows[:, 5])
    sc = ax.scatter(rows[:, 1], rows[:, 2], c=speed, s=2, cmap="viridis")
    ax.figure.colorbar(sc, ax=ax, label="speed [m/s]")
    if rows.shape[0]:
        x0, y0, psi0 = float(rows[0, 1]), float(rows[0, 2]), float(rows[0, 3])
        size = 1.5 if track is None else min(1.5, 0.05 * track.length)
        ax.plot([x0], [y0], "o", color="crimson", markersize=6, label="start", zorder=5)
        ax.annotate("", xy=(x0 + size * np.cos(psi0), y0 + size * np.sin(psi0)), xytext=(x0, y0),
                    arrowprops={"arrowstyle": "-|>", "color": "crimson", "linewidth": 1.5}, zorder=5)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    which = "all laps" if lap is None else f"lap {lap}"
    ax.set_title(f"{log.controller} on {log.track}: {which}, {log.completed_laps}/{len(log.laps)} laps completed")
    ax.legend(loc="best", fontsize="small")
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


def lap_start_times(log: RaceLog) -> np.ndarray:
    """Times at which laps 1, 2, ... of a race began [s], shape ``(n_laps - 1,)`` (empty for one lap)."""
    lap = log.column("lap")
    t = log.column("t")
    if lap.size == 0:
        return np.zeros(0)
    change = np.flatnonzero(np.diff(lap) != 0) + 1
    return t[change - 1]


def plot_speed_over_s(
    log: RaceLog, reference: Raceline | None = None, ax: Axes | None = None, lap: int | None = None,
    track: Track | None = None, limits: Raceline | None = None,
) -> Axes:
    """Speed [m/s] over the lap's progress [m], with the reference profile (RVP) and the vehicle limits if given.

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
        Only this lap (all laps if None). With up to :data:`LEGEND_LAPS`
        laps each is labelled in the legend; with more, the laps are
        coloured by their number (a colourbar "lap"), and the first, the
        fastest and the last are named in the legend.
    track
        The race's track.
    limits
        The vehicle-limits line (the plant's full grip), drawn solid red over
        the same progress as ``reference``.

    Returns
    -------
    matplotlib.axes.Axes
    """
    import matplotlib as mpl

    ax = axes_for(ax, (7.0, 5.0))
    laps = [lap] if lap is not None else sorted({int(v) for v in log.column("lap")})
    times = {r.index: r.lap_time for r in log.laps}
    done = [i for i in laps if np.isfinite(times.get(i, np.nan))]
    fastest = min(done, key=lambda i: times[i]) if done else None
    many = len(laps) > LEGEND_LAPS
    cmap = mpl.colormaps["viridis"]
    norm = mpl.colors.Normalize(vmin=min(laps, default=0), vmax=max(max(laps, default=1), 1))
    for i in laps:
        rows = log.lap_samples(i)
        if rows.shape[0] < 2:
            continue
        prog = rows[:, 10] - rows[0, 10]
        t_lap = times.get(i, np.nan)
        text = f"lap {i}" + (f" ({t_lap:.2f} s)" if np.isfinite(t_lap) else " (not completed)")
        if many:
            named = i in (laps[0], laps[-1], fastest)
            label = (text + (", fastest" if i == fastest else "")) if named else None
            ax.plot(prog, np.hypot(rows[:, 4], rows[:, 5]), lw=1.2 if named else 0.6, alpha=0.9 if named else 0.35,
                    color=cmap(norm(i)), label=label)
        else:
            ax.plot(prog, np.hypot(rows[:, 4], rows[:, 5]), lw=0.9, alpha=0.8, label=text)
    if many:
        ax.figure.colorbar(mpl.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, label="lap")
    for line, style, what in ((limits, "-", "vehicle limits"), (reference, "--", "reference profile (RVP)")):
        if line is None:
            continue
        x, v = profile_over_centerline(line, track) if track is not None else (line.s, line.v)
        color = "crimson" if line is limits else "black"
        ax.plot(x, v, style, color=color, lw=1.0, label=f"{what}, {line.friction_scale:g} μg")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small", loc="lower right")
    ax.set_xlabel("progress in lap [m]")
    ax.set_ylabel("speed [m/s]")
    which = f"lap {lap}" if lap is not None else f"{len(laps)} laps"
    ax.set_title(f"{log.controller} on {log.track}: speed over the lap, {which}")
    return ax


def plot_solve_times(log: RaceLog, ax: Axes | None = None, budget: float = 0.05) -> Axes:
    """Histogram of the controller's computation time per tick [ms], with its mean, p99 and the budget.

    Parameters
    ----------
    log
        The run.
    ax
        Axes to draw on (a new figure if None).
    budget
        The real-time budget of one tick, the control period [s] (20 Hz: 0.05 s).

    Returns
    -------
    matplotlib.axes.Axes
        Logarithmic time axis [ms], so that sub-millisecond ticks and the
        budget are both readable; vertical lines at the mean, the 99th
        percentile and the budget.
    """
    ax = axes_for(ax, (7.0, 5.0))
    t = log.column("solve_time")
    t = t[np.isfinite(t) & (t > 0)] * 1e3
    limit = budget * 1e3
    if t.size:
        lo = min(float(t.min()), limit) * 0.8
        hi = max(float(t.max()), limit) * 1.25
        ax.hist(t, bins=np.geomspace(lo, hi, 60).tolist(), color="tab:blue", alpha=0.8)
        mean, p99 = float(t.mean()), float(np.percentile(t, 99))
        ax.axvline(mean, color="black", lw=1.2, label=f"mean {mean:.2f} ms")
        ax.axvline(p99, color="tab:orange", lw=1.2, ls="--", label=f"p99 {p99:.2f} ms")
    ax.axvline(limit, color="crimson", lw=1.5, label=f"budget {limit:.0f} ms (control period)")
    ax.set_xscale("log")
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.set_xlabel("computation time per tick [ms]")
    ax.set_ylabel("ticks")
    ax.set_title(f"{log.controller} on {log.track}: {t.size} control ticks")
    ax.legend(fontsize="small")
    return ax


def plot_cost(log: RaceLog, ax: Axes | None = None) -> Axes:
    """Plan cost over time (the paper's Fig. 8), with a vertical line where each lap begins."""
    ax = axes_for(ax, (7.0, 5.0))
    t, c = log.column("t"), log.column("cost")
    ok = np.isfinite(c)
    ax.plot(t[ok], c[ok], lw=0.8)
    for k, t0 in enumerate(lap_start_times(log)):
        ax.axvline(float(t0), color="0.6", lw=0.6, ls=":", label="lap start" if k == 0 else None)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("plan cost [-]")
    ax.set_title(f"{log.controller} on {log.track}: plan cost per control tick")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small")
    return ax


RACE_FIGURES: tuple[str, ...] = ("trajectory.png", "speed.png", "solve_time.png", "cost.png")
"""Files of :func:`save_race_figures` (``cost.png`` only for the planners)."""


def race_figures(
    log: RaceLog, track: Track | None, reference: Raceline | None, limits: Raceline | None = None,
) -> list[tuple[str, Figure]]:
    """The race's figures, ``(file name, figure)``: trajectory, speed, solve times and, for planners, cost."""
    jobs: list[tuple[str, Callable[[Axes], object]]] = [
        ("trajectory.png", lambda ax: plot_trajectory(log, track, ax, reference=reference)),
        ("speed.png", lambda ax: plot_speed_over_s(log, reference, ax, track=track, limits=limits)),
        ("solve_time.png", lambda ax: plot_solve_times(log, ax))]
    if np.isfinite(log.column("cost")).any():
        jobs.append(("cost.png", lambda ax: plot_cost(log, ax)))
    out = []
    for name, draw in jobs:
        fig = new_figure()
        draw(fig.add_subplot())
        out.append((name, fig))
    return out


def save_race_figures(
    log: RaceLog, track: Track, reference: Raceline, directory: str | os.PathLike[str],
    limits: Raceline | None = None,
) -> list[str]:
    """Write trajectory.png, speed.png, solve_time.png (and cost.png) into ``directory`` (:func:`race_figures`)."""
    paths = []
    for name, fig in race_figures(log, track, reference, limits):
        path = os.path.join(os.fspath(directory), name)
        save_figure(fig, path, dpi=110)
        paths.append(path)
    return paths
