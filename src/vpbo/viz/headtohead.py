"""The track figure of a race of several cars: every car's path, the overtakes and the contacts marked.

:func:`plot_overtakes` draws from the race as plain types, the ``race.json``
that :meth:`vpbo.race.multilog.MultiRaceLog.write` writes (its
``"overtakes"`` and ``"contacts"``, each with the position and time), and
optionally each car's path; :func:`plot_race_overtakes` draws a
:class:`~vpbo.race.multilog.MultiRaceLog` itself, and
:func:`save_overtake_figure` writes :data:`OVERTAKE_FIGURE` (``vpbo race
--opponent ... --plot``). An overtake is a triangle at the passing car's
position at the first sample of the new order, in the passing car's colour,
numbered in time order with its time and lap beside the figure; a contact
is a red cross at the midpoint of the two cars' centres of gravity.

Like :mod:`vpbo.viz.race`, nothing here touches pyplot's global state.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.axes import Axes

from vpbo.viz.figure import axes_for, new_figure, save_figure
from vpbo.viz.track import plot_track

if TYPE_CHECKING:
    from vpbo.race.multilog import MultiRaceLog
    from vpbo.track import Track

__all__ = ["OVERTAKE_FIGURE", "overtake_figure_from_dir", "plot_overtakes", "plot_race_overtakes",
           "save_overtake_figure"]

OVERTAKE_FIGURE = "overtakes.png"
"""File name of the track figure with the overtakes (``vpbo race --opponent ... --plot``)."""

OVERTAKE_GID = "overtakes"
"""``gid`` of the overtake markers (one line, a point per overtake in time order)."""

CONTACT_GID = "contacts"
"""``gid`` of the contact markers (one line, a point per contact in time order)."""

_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")


def _color(k: int) -> str:
    return _COLORS[k % len(_COLORS)]


def plot_overtakes(
    race: Mapping[str, Any], track: Track | None = None, ax: Axes | None = None,
    paths: Sequence[np.ndarray] | None = None,
) -> Axes:
    """The track with every car's path, the overtakes and the contacts of ``race`` marked.

    Parameters
    ----------
    race
        The race as plain types (:meth:`MultiRaceLog.summary <vpbo.race.multilog.MultiRaceLog.summary>`,
        the content of ``race.json``): ``"cars"`` (each with ``"name"``), ``"overtakes"`` (each with
        ``t``, ``car``, ``passed``, ``x``, ``y``, ``lap``) and ``"contacts"`` (each with ``t``,
        ``cars``, ``x``, ``y``).
    track
        Its track (boundaries, see :func:`vpbo.viz.track.plot_track`); ``None`` leaves it out.
    ax
        Axes to draw on (a new figure if None).
    paths
        Each car's driven positions [m], shape (T_k, 2), in the order of the cars; ``None`` draws none.

    Returns
    -------
    matplotlib.axes.Axes
        Equal aspect, metres on both axes; the overtake markers are the line with ``gid``
        :data:`OVERTAKE_GID`, the contacts that with :data:`CONTACT_GID` (their points in time
        order), and the legend lists the cars and every overtake and contact with its time.
    """
    ax = axes_for(ax, (8.0, 6.0))
    if track is not None:
        plot_track(track, ax, centerline=False)
    names = [str(car["name"]) for car in race.get("cars", [])]
    for k, xy in enumerate(paths or ()):
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        label = names[k] if k < len(names) else f"car {k}"
        ax.plot(xy[:, 0], xy[:, 1], color=_color(k), lw=0.8, alpha=0.7, label=label)
    overtakes = sorted(race.get("overtakes", []), key=lambda o: (o["t"], o["car"]))
    contacts = sorted(race.get("contacts", []), key=lambda c: c["t"])
    ox = [float(o["x"]) for o in overtakes]
    oy = [float(o["y"]) for o in overtakes]
    ax.plot(ox, oy, ls="none", marker="^", ms=9, mfc="none", mec="black", mew=1.2, gid=OVERTAKE_GID,
            label=f"overtakes ({len(overtakes)})", zorder=5)
    for i, o in enumerate(overtakes, start=1):
        car, passed = int(o["car"]), int(o["passed"])
        who = names[car] if car < len(names) else f"car {car}"
        whom = names[passed] if passed < len(names) else f"car {passed}"
        ax.plot([float(o["x"])], [float(o["y"])], ls="none", marker="^", ms=7, color=_color(car), zorder=4,
                label=f"{i}: {who} passes {whom}, t={float(o['t']):.2f} s, lap {int(o['lap'])}")
        ax.annotate(str(i), (float(o["x"]), float(o["y"])), xytext=(5, 5), textcoords="offset points", fontsize=8)
    cx = [float(c["x"]) for c in contacts]
    cy = [float(c["y"]) for c in contacts]
    ax.plot(cx, cy, ls="none", marker="x", ms=10, mew=2.0, color="red", gid=CONTACT_GID,
            label=f"contacts ({len(contacts)})", zorder=6)
    for c in contacts:
        a, b = (int(v) for v in c["cars"])
        ax.annotate(f"t={float(c['t']):.2f} s", (float(c["x"]), float(c["y"])), xytext=(5, -10),
                    textcoords="offset points", fontsize=8, color="red")
        ax.plot([], [], ls="none", marker="x", color="red",
                label=f"contact: {names[a] if a < len(names) else a} and {names[b] if b < len(names) else b}, "
                      f"t={float(c['t']):.2f} s")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{len(overtakes)} overtake{'' if len(overtakes) == 1 else 's'}, "
                 f"{len(contacts)} contact{'' if len(contacts) == 1 else 's'}" + (
        f"; race ended: {race['end']}" if race.get("end") else ""))
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7, frameon=False)
    return ax


def plot_race_overtakes(race: MultiRaceLog, track: Track | None = None, ax: Axes | None = None) -> Axes:
    """:func:`plot_overtakes` of a race of several cars, with every car's logged path."""
    summary = {"cars": [{"name": n} for n in race.names], "end": race.end,
               "overtakes": [o.__dict__ for o in race.overtakes()],
               "contacts": [{"t": c.t, "cars": list(c.cars), "x": c.x, "y": c.y} for c in race.contacts]}
    paths = [np.column_stack([log.column("x"), log.column("y")]) for log in race.logs]
    return plot_overtakes(summary, track, ax, paths)


def save_overtake_figure(race: MultiRaceLog, track: Track | None, directory: str | os.PathLike[str]) -> str:
    """Write :data:`OVERTAKE_FIGURE` of ``race`` into ``directory``; returns its path."""
    fig = new_figure((10.0, 6.0))
    plot_race_overtakes(race, track, fig.add_subplot())
    path = os.path.join(os.fspath(directory), OVERTAKE_FIGURE)
    save_figure(fig, path, dpi=110)
    return path


def overtake_figure_from_dir(directory: str | os.PathLike[str], track: Track | None = None,
                             path: str | os.PathLike[str] | None = None) -> str:
    """Draw the figure of the race that ``vpbo race --opponent ...`` wrote into ``directory``.

    Reads ``race.json`` and each car's ``log.csv`` (the first car's in ``directory``, car ``k``'s in
    ``car<k>/``; a car without its log is drawn without a path) and writes the figure to ``path``
    (default: :data:`OVERTAKE_FIGURE` in ``directory``); returns its path.
    """
    from vpbo.errors import LogError
    from vpbo.race import RaceLog

    folder = Path(directory)
    race = json.loads((folder / "race.json").read_text(encoding="utf-8"))
    paths = []
    for k in range(len(race.get("cars", []))):
        sub = folder if k == 0 else folder / f"car{k}"
        try:
            log = RaceLog.load(sub)
            paths.append(np.column_stack([log.column("x"), log.column("y")]))
        except LogError:
            paths.append(np.zeros((0, 2)))
    fig = new_figure((10.0, 6.0))
    plot_overtakes(race, track, fig.add_subplot(), paths)
    out = os.fspath(path) if path is not None else os.path.join(os.fspath(folder), OVERTAKE_FIGURE)
    save_figure(fig, out, dpi=110)
    return out
