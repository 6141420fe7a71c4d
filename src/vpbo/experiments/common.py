"""Pieces shared by the experiments: racing a θ, Table II rows, choosing a robust optimum, provenance."""

from __future__ import annotations

import json
import os
import platform
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vpbo._config import atomic_write_text, to_jsonable
from vpbo.planner import Theta
from vpbo.race import RaceLog, RaceSetup, SetupOptions, make_setup
from vpbo.race.setup import vehicle_limits
from vpbo.raceline import Raceline
from vpbo.sim import SimConfig
from vpbo.track import load_track
from vpbo.tuning import package_versions


def setup_for(track: str, controller: str, friction_aware: bool = True) -> RaceSetup:
    """The standard set-up of ``controller`` on a built-in track or track file."""
    return make_setup(load_track(track), controller, options=SetupOptions(friction_aware=friction_aware))


def race(setup: RaceSetup, theta: Theta | None, laps: int, sim: SimConfig = SimConfig()) -> RaceLog:
    """Race ``theta`` (``None`` for VTAPP) for ``laps`` laps from a standing start on a fresh plant."""
    return setup.race(theta, laps, sim)


def _row(lim: Raceline) -> dict[str, float]:
    return {"lap_time": lim.lap_time, "mean_vp": lim.length / lim.lap_time, "max_speed": lim.max_speed}


def limits_row(setup: RaceSetup) -> dict[str, float]:
    """The "vehicle limits" row: lap time [s], mean projected velocity [m/s], max speed [m/s]."""
    return _row(setup.limits)


def plant_limits(setup: RaceSetup, sim: SimConfig) -> dict[str, float]:
    """The limits row of the plant that ``sim`` perturbs (friction and mass scaled)."""
    if sim.mu_scale == 1.0 and sim.mass_scale == 1.0:
        return limits_row(setup)
    vehicle = setup.vehicle.with_overrides(mu=setup.vehicle.mu * sim.mu_scale,
                                           mass=setup.vehicle.mass * sim.mass_scale)
    return _row(vehicle_limits(setup.track, vehicle, setup.options))


def table2_row(log: RaceLog, limits: dict[str, float], laps: int) -> dict[str, Any]:
    """One row of the paper's Table II from a run, beside its limits row.

    Returns
    -------
    dict
        ``mean_lap_time`` [s], ``lap_time_gap`` ((T − T_lim) / T) [-],
        ``mean_vp`` [m/s], ``vp_ratio`` (mean v_p / limits v_p) [-],
        ``max_speed`` [m/s], ``laps`` completed of ``laps_attempted``,
        ``std_ct`` and ``mean_ct`` [ms], ``std_cost`` [-], ``std_ax`` [m/s^2],
        ``max_abs_d`` [m], ``max_slip`` [rad], ``failure``, ``fallbacks``.
    """
    s = log.summary()
    t = s["mean_lap_time"]
    row: dict[str, Any] = to_jsonable({
        "controller": s["controller"],
        "mean_lap_time": t,
        "lap_time_gap": (t - limits["lap_time"]) / t if np.isfinite(t) else float("nan"),
        "mean_vp": s["mean_vp"],
        "vp_ratio": s["mean_vp"] / limits["mean_vp"],
        "max_speed": s["max_speed"],
        "laps": s["laps_completed"],
        "laps_attempted": laps,
        "std_ct": 1e3 * s["std_solve_time"],
        "mean_ct": 1e3 * s["mean_solve_time"],
        "std_cost": s["std_cost"],
        "std_ax": s["std_ax"],
        "max_abs_d": s["max_abs_d"],
        "max_slip": s["max_slip"],
        "failure": s["failure"],
        "fallbacks": s["fallbacks"],
    })
    return row


def provenance() -> dict[str, Any]:
    """Package versions, Python, machine and CPU count of this run."""
    return {
        "versions": package_versions(),
        "python": sys.version.split()[0],
        "machine": f"{platform.system()} {platform.machine()}, {os.cpu_count()} CPUs",
    }


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` as indented JSON atomically."""
    atomic_write_text(path, json.dumps(to_jsonable(data), indent=2) + "\n")


def write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    """Write rows of equal keys as a comma-separated table with a header, atomically."""
    if not rows:
        atomic_write_text(path, "")
        return
    keys = list(rows[0])
    lines = [",".join(keys)]
    for row in rows:
        lines.append(",".join(_cell(row.get(k)) for k in keys))
    atomic_write_text(path, "\n".join(lines) + "\n")


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.6g}"
    text = str(value)
    return f'"{text}"' if "," in text else text

