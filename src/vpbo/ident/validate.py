"""Validation on the windows held out of the fit: open-loop prediction error over 1 s.

For every held-out window (:mod:`vpbo.ident.segments`) and every car compared, the initial
state is fitted to the first :attr:`~vpbo.ident.fit.FitSettings.estimate` seconds of
measurements with that car (as a state estimator would), and the car then predicts the rest of
the window open loop from the logged commands. The error is the distance between the predicted
and the measured position.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from vpbo.ident.fit import FitSettings, fit_stage, initial_states
from vpbo.ident.model import Car, simulate_segments, substep_for
from vpbo.ident.segments import LogData

__all__ = ["Validation", "validate"]


@dataclass(frozen=True)
class Validation:
    """Open-loop prediction errors of one car on the held-out windows.

    Attributes
    ----------
    horizon
        Prediction horizon [s].
    windows
        Number of windows [-].
    rms
        Per window, the RMS position error over the horizon [m], shape (W,).
    final
        Per window, the position error at the end of the horizon [m], shape (W,).
    predicted
        Per window, the predicted states over the horizon, shape (W, K, 7).
    measured
        Per window, the measured ``[x, y, yaw, speed]``, shape (W, K, 4).
    """

    horizon: float
    windows: int
    rms: np.ndarray = field(repr=False)
    final: np.ndarray = field(repr=False)
    predicted: np.ndarray = field(repr=False)
    measured: np.ndarray = field(repr=False)

    @property
    def mean_rms(self) -> float:
        """Mean over the windows of the RMS position error [m]."""
        return float(np.mean(self.rms)) if self.rms.size else float("nan")

    @property
    def mean_final(self) -> float:
        """Mean over the windows of the position error after the horizon [m]."""
        return float(np.mean(self.final)) if self.final.size else float("nan")


def validate(car: Car, data: tuple[LogData, ...] | list[LogData], settings: FitSettings) -> Validation:
    """The open-loop prediction error of ``car`` over the held-out windows of ``data``."""
    est = max(2, round(settings.estimate / settings.dt))
    total = round(settings.window / settings.dt)
    horizon_steps = total - est
    est_settings = replace(settings, segment=est * settings.dt)
    windows = [replace(d, fit_starts=d.holdout_starts) for d in data]
    states = [initial_states(w, est, car.vehicle.wheelbase, car.vehicle.steer_max) for w in windows]
    if sum(s.shape[0] for s in states) == 0:
        empty = np.zeros(0)
        return Validation(horizon_steps * settings.dt, 0, empty, empty, np.zeros((0, horizon_steps + 1, 7)),
                          np.zeros((0, horizon_steps + 1, 4)))
    fitted = fit_stage(car, (), windows, states, est_settings, max_nfev=10, robust=False)
    substeps = max(substep_for(car, settings.dt), 2)
    preds, meas = [], []
    for w, x0 in zip(windows, fitted.states, strict=True):
        if x0.shape[0] == 0:
            continue
        t0 = w.grid.t[w.fit_starts]
        pred = simulate_segments(car, w.commands, t0, x0, total, settings.dt, substeps)[:, est:, :]
        idx = w.fit_starts[:, None] + np.arange(est, total + 1)[None, :]
        preds.append(pred)
        meas.append(w.grid.meas[idx])
    p, m = np.concatenate(preds), np.concatenate(meas)
    err = np.hypot(p[:, :, 0] - m[:, :, 0], p[:, :, 1] - m[:, :, 1])
    return Validation(horizon_steps * settings.dt, p.shape[0], np.sqrt(np.mean(err**2, axis=1)), err[:, -1], p, m)
