"""The report page of ``vpbo identify``: the estimates, the validation, and the fit drawn over the data.

Figures: the measured and predicted yaw rate and lateral acceleration over the fit segments, and
each axle's lateral force per load against its slip angle, the identified and base curves over
the points the measurements give. The measured yaw rate and lateral acceleration are
Savitzky-Golay derivatives (0.25 s window) of the measured pose; an axle's measured force comes
from the two balance equations ``F_f cos(delta) + F_r = m a_y`` and ``l_f F_f cos(delta) - l_r F_r
= I_z r'``, at the fitted slip angles.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from scipy.signal import savgol_filter

from vpbo.ident.identify import Identification
from vpbo.ident.model import PARAMS, lateral_force, simulate_segments, slip_angles, substep_for
from vpbo.ident.validate import Validation
from vpbo.vehicle import G
from vpbo.viz.figure import new_figure
from vpbo.viz.page import Report, figure_html, table_html

__all__ = ["identify_report", "measured_motion"]


def measured_motion(t: np.ndarray, meas: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Yaw rate [rad/s], its derivative [rad/s^2] and lateral acceleration [m/s^2] from measured pose, shape (N,)."""
    w = max(5, int(round(0.25 / dt)) | 1)
    if meas.shape[0] <= w:
        z = np.zeros(meas.shape[0])
        return z, z, z
    yaw = meas[:, 2]
    r = savgol_filter(yaw, w, 3, deriv=1, delta=dt)
    rd = savgol_filter(yaw, w, 3, deriv=2, delta=dt)
    ax = savgol_filter(meas[:, 0], w, 3, deriv=2, delta=dt)
    ay = savgol_filter(meas[:, 1], w, 3, deriv=2, delta=dt)
    lat = -ax * np.sin(yaw) + ay * np.cos(yaw)
    return r, rd, lat


def _series(ident: Identification) -> dict[str, np.ndarray]:
    """Measured and predicted signals over every fit segment, concatenated in time."""
    car, s = ident.car, ident.settings
    steps = s.segment_steps
    out: dict[str, list[np.ndarray]] = {k: [] for k in ("t", "r_m", "r_p", "ay_m", "ay_p", "rd_m", "af", "ar", "d")}
    substeps = max(substep_for(car, s.dt), 2)
    for d, x0 in zip(ident.data, ident.states, strict=True):
        if x0.shape[0] == 0:
            continue
        r_m, rd_m, ay_m = measured_motion(d.grid.t, d.grid.meas, s.dt)
        pred = simulate_segments(car, d.commands, d.grid.t[d.fit_starts], x0, steps, s.dt, substeps)[:, :-1, :]
        idx = (d.fit_starts[:, None] + np.arange(steps)[None, :]).ravel()
        p = pred.reshape(-1, 7)
        vyd = np.gradient(pred[:, :, 4], s.dt, axis=1).ravel()
        out["t"].append(d.grid.t[idx])
        out["r_m"].append(r_m[idx])
        out["rd_m"].append(rd_m[idx])
        out["ay_m"].append(ay_m[idx])
        out["r_p"].append(p[:, 5])
        out["ay_p"].append(vyd + p[:, 3] * p[:, 5])
        af, ar = slip_angles(car, p)
        out["af"].append(af)
        out["ar"].append(ar)
        out["d"].append(p)
    return {k: np.concatenate(v) if v else np.zeros(0) for k, v in out.items()}


def _motion_figure(series: dict[str, np.ndarray]) -> str:
    fig = new_figure((9.0, 5.5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    t = series["t"]
    gaps = np.flatnonzero(np.diff(t) > 0.05) + 1
    for ax, m, p, label in ((ax1, "r_m", "r_p", "yaw rate [rad/s]"), (ax2, "ay_m", "ay_p", "lateral acc. [m/s²]")):
        for k, seg in enumerate(np.split(np.arange(t.size), gaps)):
            ax.plot(t[seg], series[m][seg], color="0.55", lw=0.8, label="measured" if k == 0 else None)
            ax.plot(t[seg], series[p][seg], color="C0", lw=1.0, label="predicted (fit segments)" if k == 0 else None)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    ax1.legend(loc="upper right", fontsize=8)
    ax2.set_xlabel("time [s]")
    return figure_html(fig, "measured and predicted yaw rate and lateral acceleration")


def _tyre_figure(ident: Identification, series: dict[str, np.ndarray]) -> str:
    car, base = ident.car, ident.base
    vp = car.vehicle
    states = series["d"]
    fig = new_figure((9.0, 4.0))
    axes = fig.subplots(1, 2, sharey=True)
    if states.size:
        fast = states[:, 3] > 1.5
        delta = states[:, 6]
        cos_d = np.cos(delta)
        m_ay = vp.mass * series["ay_m"]
        iz_rd = vp.inertia_z * series["rd_m"]
        f_front = (vp.l_r * m_ay + iz_rd) / (vp.wheelbase * cos_d)
        f_rear = (vp.l_f * m_ay - iz_rd) / vp.wheelbase
        fz_f, fz_r = vp.axle_loads()
        points = ((series["af"], f_front / fz_f), (series["ar"], f_rear / fz_r))
    else:
        fast = np.zeros(0, dtype=bool)
        points = ((np.zeros(0), np.zeros(0)), (np.zeros(0), np.zeros(0)))
    for axle, (ax, (alpha, force)) in enumerate(zip(axes, points, strict=True)):
        reach = float(np.percentile(np.abs(alpha[fast]), 99)) if fast.any() else 0.2
        a = np.linspace(-1.3 * reach, 1.3 * reach, 200)
        ax.plot(alpha[fast], force[fast], ".", ms=2, color="0.6", alpha=0.5, label="from the measurements")
        ax.plot(a, lateral_force(car, a, axle), color="C0", lw=1.6, label="identified")
        ax.plot(a, lateral_force(base, a, axle), color="C1", lw=1.0, ls="--", label="base")
        ax.axvspan(-reach, reach, color="C2", alpha=0.06, label="slip range driven (99 %)")
        ax.set_xlabel(f"{'front' if axle == 0 else 'rear'} slip angle [rad]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("lateral force / static load [-]")
    axes[0].legend(loc="lower right", fontsize=7)
    return figure_html(fig, "tyre curves over the data")


def identify_report(ident: Identification, validation: dict[str, Validation], yaml_path: str) -> Report:
    """The report page of an identification."""
    series = _series(ident)
    rows = []
    for e in ident.estimates:
        p = PARAMS[e.name]
        rows.append([e.name, p.label, p.unit, e.value, e.se if e.fitted else None, e.base,
                     "yes" if e.determined else (e.reason if e.fitted else f"no: {e.reason}")])
    table = table_html(["parameter", "what", "unit", "value", "standard error", "base", "determined"], rows)
    vrows = [[name, v.windows, v.horizon, v.mean_rms, v.mean_final] for name, v in validation.items()]
    vtable = table_html(["car", "windows", "horizon [s]", "mean RMS position error [m]",
                         "mean final position error [m]"], vrows)
    ident_v = validation.get("identified")
    base_v = validation.get("base")
    key = f"{sum(e.determined for e in ident.estimates)} of {len(ident.estimates)} parameters determined"
    if ident_v is not None and base_v is not None and ident_v.windows:
        key += (f"; 1 s prediction error {100 * ident_v.mean_rms:.1f} cm against the base car's "
                f"{100 * base_v.mean_rms:.1f} cm ({ident_v.windows} held-out windows)")
    vp = ident.vehicle
    lat_max = vp.a_lat_max
    sections = (
        ("Parameters", table + f"<p class='note'>Vehicle file: {yaml_path}. Command latency "
         f"{ident.car.latency:.4f} s. Peak lateral acceleration mu min(d) g = {lat_max:.2f} m/s² "
         f"({lat_max / G:.2f} g).</p>"),
        ("Validation on held-out windows", vtable),
        ("Yaw rate and lateral acceleration", _motion_figure(series)),
        ("Tyre curves", _tyre_figure(ident, series)),
    )
    return Report(title="Vehicle identification", key=key, sections=sections, kind="identify")


def save_identify_report(ident: Identification, validation: dict[str, Validation], yaml_path: str,
                         path: str | os.PathLike[str]) -> Path:
    """Write :func:`identify_report` to ``path``."""
    return identify_report(ident, validation, yaml_path).save(path)
