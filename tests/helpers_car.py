"""Lap logs for the car-tuning tests: a car that drives the reference line at its velocity profile."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vpbo.raceline import Raceline


def reference_lap_log(ref: Raceline, laps: float, path: Path, rate: float = 40.0, scale: float = 1.0) -> Path:
    """Write the log of a car on the reference line at ``scale`` times its speed profile, from t = 1/rate.

    ``laps`` laps are driven from the start of the line; the lap time is ``ref.lap_time / scale``.
    """
    lap = ref.lap_time / scale
    t_nodes = np.append(ref.t, ref.lap_time) / scale
    s_nodes = np.append(ref.s, ref.curve.length)
    t = np.arange(1, int(laps * lap * rate) + 1) / rate
    s = np.interp(np.mod(t, lap), t_nodes, s_nodes)
    xy = ref.curve.position(s)
    yaw = ref.curve.heading(s)
    v = scale * np.interp(s, s_nodes, np.append(ref.v, ref.v[0]))
    rows = np.column_stack([t, xy, yaw, v])
    path.write_text("time,x,y,yaw,speed\n" + "".join(",".join(repr(float(q)) for q in row) + "\n" for row in rows),
                    encoding="utf-8")
    return path
