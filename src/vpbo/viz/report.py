"""Self-contained HTML reports of a race and of a tuning run (``vpbo report``).

A :class:`~vpbo.viz.page.Report` is a title, a line of key figures and a
list of sections, each an HTML fragment, rendered as one page with its
figures embedded (:mod:`vpbo.viz.page`). The race report is built here
(:func:`race_report`, :func:`race_report_from_dir`), the tuning report in
:mod:`vpbo.viz.report_tuning`; :func:`report_for_dir` tells the two kinds of
output directory apart.
"""

from __future__ import annotations

import html
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vpbo.errors import LogError, VpboError
from vpbo.viz.page import Report, figure_html, table_html
from vpbo.viz.race import race_figures
from vpbo.viz.report_tuning import tuning_report

if TYPE_CHECKING:
    from vpbo.race import RaceLog
    from vpbo.raceline import Raceline
    from vpbo.track import Track

__all__ = ["race_report", "race_report_from_dir", "report_for_dir", "report_kind"]

# ----------------------------------------------------------------- races


def _table2(s: Mapping[str, Any], limits: Mapping[str, Any] | None, name: str, laps: int | None) -> str:
    header = ("method", "lap time [s]", "vs limit", "mean v_p [m/s]", "of limit", "max v [m/s]", "laps",
              "mean CT [ms]", "p99 CT [ms]", "std ax [m/s²]")
    rows: list[tuple[Any, ...]] = []
    lap_time = s.get("mean_lap_time")
    vp = s.get("mean_vp")
    vs = of = "-"
    if limits:
        rows.append(("vehicle limits (full grip)", limits["lap_time"], "-", limits["mean_vp"], "-",
                     limits["max_speed"], "-", "-", "-", "-"))
        if lap_time is not None and vp is not None and np.isfinite(lap_time):
            vs = f"{100.0 * (lap_time - limits['lap_time']) / lap_time:.2f} %"
            of = f"{100.0 * vp / limits['mean_vp']:.2f} %"

    def ms(v: float | None) -> float | None:
        return None if v is None or not np.isfinite(v) else 1e3 * v

    rows.append((name, lap_time, vs, vp, of, s.get("max_speed"),
                 f"{s.get('laps_completed')}/{laps if laps is not None else s.get('laps_attempted')}",
                 ms(s.get("mean_solve_time")), ms(s.get("p99_solve_time")), s.get("std_ax")))
    return table_html(header, rows)


def _lap_table(log: RaceLog) -> str:
    header = ("lap", "status", "lap time [s]", "mean v_p [m/s]", "max v [m/s]", "max |d| [m]", "max slip [rad]",
              "mean CT [ms]", "max CT [ms]", "fallbacks")
    rows = [(lap.index, "ok" if lap.completed else (lap.failure or "unfinished"),
             lap.lap_time if lap.completed else None, lap.mean_vp if lap.completed else None, lap.max_speed,
             lap.max_abs_d, lap.max_slip, 1e3 * lap.mean_solve_time, 1e3 * lap.max_solve_time, lap.fallbacks)
            for lap in log.laps]
    return table_html(header, rows)


def race_report(
    log: RaceLog, context: Mapping[str, Any] | None = None, track: Track | None = None,
    reference: Raceline | None = None, limits: Raceline | None = None,
) -> Report:
    """The report of one race: key figures, set-up, the Table II row, the lap table and the race figures.

    Parameters
    ----------
    log
        The race.
    context
        What ``vpbo race`` recorded (``summary.json``'s ``"race"``: track,
        planner, θ, params, the vehicle-limits row, versions), or ``None``.
    track, reference, limits
        The track, the reference line and the vehicle-limits line for the
        figures (each may be ``None``; the figures then leave it out).

    Returns
    -------
    Report
        Titled ``vpbo race: CONTROLLER on TRACK``; the key line names the
        laps completed and the best and mean lap times [s].
    """
    ctx = dict(context or {})
    s = log.summary()
    done = [lap.lap_time for lap in log.laps if lap.completed]
    requested = ctx.get("laps_requested")
    laps_text = f"{s['laps_completed']}/{requested if requested is not None else len(log.laps)} laps completed"
    if done:
        key = (f"{laps_text}; best lap time {min(done):.3f} s, mean lap time {np.mean(done):.3f} s, "
               f"mean v_p {s['mean_vp']:.3f} m/s")
    else:
        key = f"{laps_text}; no lap completed"
    if log.event:
        key += f"; stopped: {log.event}"
    label = ctx.get("planner_label")
    name = log.controller + (f" ({label})" if label and label != log.controller else "")
    sections: list[tuple[str, str]] = [("Table II metrics", _table2(s, ctx.get("limits"), name, requested)
                                        + "<p class='note'>Over the completed laps; vs limit = (T − T_limits) / T, "
                                          "of limit = mean v_p over the limits line's.</p>")]
    sections.append(("Laps", _lap_table(log)))
    figs = race_figures(log, track, reference, limits)
    sections.append(("Figures", "".join(figure_html(fig, name) for name, fig in figs)))
    rows: list[tuple[str, Any]] = [("track", ctx.get("track", log.track)), ("track file", ctx.get("track_spec")),
                                   ("controller", name), ("parameters", ctx.get("params")),
                                   ("reference length [m]", log.reference_length), ("fallbacks", s["fallbacks"])]
    theta = ctx.get("theta")
    body = table_html(None, rows)
    if theta:
        body += "<p>θ</p>" + table_html(list(theta), [list(theta.values())])
    if ctx.get("options"):
        body += "<p>set-up options</p><pre>" + html.escape(json.dumps(ctx["options"], indent=1)) + "</pre>"
    if ctx.get("versions"):
        body += "<p>versions</p>" + table_html(list(ctx["versions"]), [list(ctx["versions"].values())])
    sections.append(("Set-up and versions", body))
    return Report(f"vpbo race: {log.controller} on {log.track}", key, tuple(sections), "race")


def _rebuild(ctx: Mapping[str, Any]) -> tuple[Track | None, Raceline | None, Raceline | None]:
    """The track, reference line and limits line of a recorded race, when they can be rebuilt."""
    from vpbo.race import SetupOptions, make_setup
    from vpbo.track import load_track
    from vpbo.vehicle import VehicleParams

    source = str(ctx.get("track_source") or "")
    spec = source[len("builtin:"):] if source.startswith("builtin:") else source
    if not spec or not (source.startswith("builtin:") or Path(spec).is_file()):
        return None, None, None
    try:
        track = load_track(spec)
        options = dict(ctx.get("options") or {})
        if isinstance(options.get("additions"), list):
            options["additions"] = tuple(options["additions"])
        vehicle = VehicleParams.from_dict(ctx["vehicle"], "vehicle") if isinstance(ctx.get("vehicle"), dict) else None
        setup = make_setup(track, str(ctx.get("planner", "vpmpcc")), vehicle, options=SetupOptions(**options))
    except (VpboError, TypeError, ValueError):
        return None, None, None
    return track, setup.reference, setup.limits


def race_report_from_dir(directory: str | os.PathLike[str]) -> Report:
    """The report of a race output directory (``summary.json`` and ``log.csv`` of ``vpbo race``).

    The track, reference line and limits line are rebuilt from what
    ``summary.json`` recorded when the track is a built-in one or its file
    still exists; otherwise the figures show the driven path alone.

    Raises
    ------
    LogError
        Not a race output directory.
    """
    from vpbo.race import RaceLog

    d = Path(directory)
    log = RaceLog.load(d)
    data = json.loads((d / "summary.json").read_text(encoding="utf-8"))
    ctx = data.get("race") if isinstance(data.get("race"), dict) else {}
    track, reference, limits = _rebuild(ctx)
    return race_report(log, ctx, track, reference, limits)


def report_kind(directory: str | os.PathLike[str]) -> str:
    """``"tuning"`` for a tuning run's directory, ``"race"`` for a race output directory.

    Raises
    ------
    LogError
        ``directory`` is neither (no ``settings.json`` and ``evaluations.jsonl``,
        nor ``summary.json`` and ``log.csv``), or not a directory.
    """
    from vpbo.tuning.log import LOG_NAME
    from vpbo.tuning.result import SETTINGS_NAME

    d = Path(directory)
    if not d.is_dir():
        raise LogError(f"{d}: not a directory")
    if (d / SETTINGS_NAME).is_file() and (d / LOG_NAME).is_file():
        return "tuning"
    if (d / "summary.json").is_file() and (d / "log.csv").is_file():
        return "race"
    raise LogError(f"{d}: neither a tuning run ({SETTINGS_NAME}, {LOG_NAME}) nor a race output "
                   "(summary.json, log.csv)")


def report_for_dir(directory: str | os.PathLike[str]) -> Report:
    """The report of a tuning run's directory or of a race output directory, whichever ``directory`` is.

    Raises
    ------
    LogError
        ``directory`` is neither (:func:`report_kind`), or holds a malformed file.
    """
    if report_kind(directory) == "tuning":
        return tuning_report(directory)
    return race_report_from_dir(directory)
