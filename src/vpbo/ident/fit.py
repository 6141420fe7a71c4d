"""The fit: multiple shooting of vpbo's plant on logged segments, by robust least squares.

Every fit segment (:mod:`vpbo.ident.segments`) is predicted open loop from its own initial state,
which is fitted with the car's parameters; the residuals are the measured pose and speed less
the predicted ones, in units of the measurement noise (:class:`FitSettings`); each segment's
initial state is free (with weak priors on its fast lateral states), so an error early in a
segment does not carry into the next. The loss is robust
(``soft_l1`` by default) against localization jumps. Standard errors come from the Jacobian at
the optimum (:func:`covariance`).

The stages (:func:`vpbo.ident.identify.identify`): the segment states alone on the base car; the
longitudinal parameters (speed servo, drive and brake limits, drag, latency) from the speed
measurements alone; the steering servo, the tyres and the yaw inertia; then everything
determined together, the latency held at what the speed channel sees (the steering's own dead
time beyond it is ``steer_delay``). Before the tyre
stage each axle's slip range is compared with the peak of its curve
(:func:`vpbo.ident.excitation.tyre_plan`). After the joint stage a parameter whose standard
error is too large (:class:`FitSettings`) is reset to the base car and reported as not
determined, with the reason, and the rest is fitted again.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix

from vpbo.errors import LogError
from vpbo.ident.model import PARAMS, Car, simulate_segments, substep_for
from vpbo.ident.segments import LogData

__all__ = ["FitSettings", "ParamEstimate", "StageFit", "fit_stage", "initial_states"]

_STATE_SCALE = np.array([0.05, 0.05, 0.02, 0.1, 0.05, 0.1, 0.02])
_PRIOR = np.array([0.2, 0.3, 0.1])
"""Standard deviations of the weak priors on a segment's initial ``vy`` [m/s] (around 0), ``r`` [rad/s]
(around the measured yaw's slope) and ``delta`` [rad] (around the recent steering command): the fast
lateral modes decay within a tenth of a second and the pose alone hardly constrains them."""

DELAYS = ("latency", "steer_delay", "steer_time_constant")


@dataclass(frozen=True)
class FitSettings:
    """Settings of the identification.

    Attributes
    ----------
    dt
        Grid step of the resampled measurements [s].
    segment
        Length of a fit segment [s].
    window
        Length of a held-out validation window [s]: an initial-state estimate over
        ``estimate`` then an open-loop prediction over the rest.
    estimate
        Part of a validation window over which the initial state is fitted [s].
    holdout_every
        Every this-many-th chunk of two segments is held out for validation [-].
    min_speed
        Segments slower than this on average are dropped [m/s].
    sigma_pos, sigma_yaw, sigma_speed
        Measurement noise assumed [m, rad, m/s]: the residuals' units.
    loss, f_scale
        The robust loss of :func:`scipy.optimize.least_squares` and its scale [noise units].
    max_nfev
        Most residual evaluations per stage [-].
    jac_scale
        Scale the unknowns by the Jacobian's column norms (``x_scale="jac"``) rather than by their
        typical sizes.
    determined_rel_se
        A parameter is determined when its standard error is at most this fraction of its value
        (of 0.02 s at least for the delays and the servo lag) [-] ...
    weak_rel_se
        ... weakly determined (fitted, and reported as such) up to this fraction ...
    weak_se_delay
        ... and for the delays and the servo lag, up to this standard error [s]; beyond, a
        parameter is not determined and takes the base car's value.
    """

    dt: float = 0.02
    segment: float = 1.0
    window: float = 1.3
    estimate: float = 0.3
    holdout_every: int = 5
    min_speed: float = 0.8
    sigma_pos: float = 0.02
    sigma_yaw: float = 0.0175
    sigma_speed: float = 0.1
    loss: str = "soft_l1"
    f_scale: float = 3.0
    max_nfev: int = 25
    jac_scale: bool = False
    determined_rel_se: float = 0.05
    weak_rel_se: float = 0.25
    weak_se_delay: float = 0.02

    @property
    def segment_steps(self) -> int:
        """Grid steps per fit segment."""
        return max(2, round(self.segment / self.dt))

    @property
    def sigma(self) -> np.ndarray:
        """Noise of ``[x, y, yaw, speed]``, shape (4,)."""
        return np.array([self.sigma_pos, self.sigma_pos, self.sigma_yaw, self.sigma_speed])


@dataclass(frozen=True)
class ParamEstimate:
    """One parameter of the identified car.

    Attributes
    ----------
    name
        The parameter (:data:`vpbo.ident.model.PARAMS`).
    value
        The identified value, or the base value when not determined.
    se
        Its standard error (``nan`` when it was not fitted).
    base
        The base car's value.
    status
        ``"determined"`` (standard error within :attr:`FitSettings.determined_rel_se`),
        ``"weak"`` (fitted, a larger standard error; a tyre factor the slip range reached always
        stays fitted with its curve) or ``"base"`` (not determined: the base value).
    reason
        Why it is not determined (``""`` when it is).
    """

    name: str
    value: float
    se: float
    base: float
    status: str
    reason: str = ""

    @property
    def determined(self) -> bool:
        """Whether the data determine it (``status == "determined"``)."""
        return self.status == "determined"

    @property
    def fitted(self) -> bool:
        """Whether its value comes from the data (determined or weakly determined)."""
        return self.status != "base"


@dataclass(frozen=True)
class StageFit:
    """The outcome of one stage.

    Attributes
    ----------
    car
        The car after the stage.
    states
        The fitted initial states of every log's segments, each shape (S, 7).
    se
        Standard error of each fitted parameter, by name.
    cost
        Final cost of the least squares [-].
    nfev
        Residual evaluations [-].
    """

    car: Car
    states: tuple[np.ndarray, ...] = field(repr=False)
    se: dict[str, float]
    cost: float
    nfev: int


def initial_states(data: LogData, steps: int, wheelbase: float, steer_max: float) -> np.ndarray:
    """First guesses of the segment states from the measurements, shape (S, 7).

    Position, yaw and speed are the measured ones, the yaw rate a central difference over 0.2 s,
    the lateral velocity zero and the steering angle the mean steering command of the 0.2 s before.
    """
    g = data.grid
    k = np.asarray(data.fit_starts, dtype=int)
    w = max(1, round(0.1 / g.dt))
    lo, hi = np.clip(k - w, 0, g.t.size - 1), np.clip(k + w, 0, g.t.size - 1)
    r = (g.meas[hi, 2] - g.meas[lo, 2]) / ((hi - lo) * g.dt)
    delta = np.clip(data.commands.mean(g.t[k] - 0.2, 0.2, 0.0, 1), -steer_max, steer_max)
    return np.column_stack([g.meas[k, 0], g.meas[k, 1], g.meas[k, 2], g.meas[k, 3], np.zeros(k.size), r, delta])


MIN_DYNAMIC_INDEX = 0.3
"""Smallest yaw inertia fitted, as a dynamic index ``I_z / (m l_f l_r)`` [-] (cars sit near 0.5-1.2; the F1TENTH
gym's car at 0.46): below it, a fit of pose and speed alone can trade the inertia against the tyres."""


def _lower(car: Car, name: str) -> float:
    vp = car.vehicle
    if name == "inertia_z":
        return max(PARAMS[name].lower, MIN_DYNAMIC_INDEX * vp.mass * vp.l_f * vp.l_r)
    return PARAMS[name].lower


def _segment_meas(data: LogData, steps: int) -> np.ndarray:
    idx = data.fit_starts[:, None] + np.arange(steps + 1)[None, :]
    out: np.ndarray = data.grid.meas[idx]
    return out


def fit_stage(car: Car, names: tuple[str, ...], data: list[LogData], states: list[np.ndarray],
              settings: FitSettings, max_nfev: int | None = None, robust: bool = True,
              speed_only: bool = False) -> StageFit:
    """Fit the parameters ``names`` and every segment state from ``car`` and ``states``.

    ``states`` holds each log's segment initial states ``[x, y, psi, vx, vy, r, delta]``,
    shape (S, 7) per log.

    ``speed_only`` fits the speed measurements alone (the longitudinal stage: a car whose cornering
    is still far off would otherwise bend the longitudinal parameters to its pose errors).

    Raises
    ------
    LogError
        No segment to fit.
    """
    steps = settings.segment_steps
    sizes = [s.shape[0] for s in states]
    if sum(sizes) == 0:
        raise LogError("no log segment to fit: the car must drive faster than "
                       f"{settings.min_speed:g} m/s for at least {2 * settings.segment:g} s")
    substeps = max(substep_for(car, settings.dt), 2)
    weight = (np.array([0.0, 0.0, 0.0, 1.0]) if speed_only else np.ones(4)) / settings.sigma
    meas = [_segment_meas(d, steps) for d in data]
    priors = [initial_states(d, steps, car.vehicle.wheelbase, car.vehicle.steer_max)[:, 4:] for d in data]
    n_p = len(names)
    p0 = np.array([car.value(n) for n in names])
    lower = np.array([_lower(car, n) for n in names])
    upper = np.array([PARAMS[n].upper for n in names])
    p0 = np.clip(p0, lower, upper)
    pieces = np.concatenate([s.ravel() for s in states]) if states else np.zeros(0)
    z0 = np.concatenate([p0, pieces])
    steer = car.vehicle.steer_max
    s_lo = np.tile([-np.inf] * 6 + [-steer], sum(sizes))
    s_hi = np.tile([np.inf] * 6 + [steer], sum(sizes))
    z0[n_p:] = np.clip(z0[n_p:], s_lo + 1e-9, s_hi - 1e-9)
    lb = np.concatenate([lower, s_lo])
    ub = np.concatenate([upper, s_hi])
    p_scale = np.array([max(abs(v), 0.05 * (PARAMS[n].upper - PARAMS[n].lower), 1e-3) * 0.1
                        for n, v in zip(names, p0, strict=True)])
    x_scale = np.concatenate([p_scale, np.tile(_STATE_SCALE, sum(sizes))])

    def split(z: np.ndarray) -> tuple[Car, list[np.ndarray]]:
        out, pos = [], n_p
        for n in sizes:
            out.append(z[pos:pos + 7 * n].reshape(n, 7))
            pos += 7 * n
        return car.with_values(names, z[:n_p]), out

    def residuals(z: np.ndarray) -> np.ndarray:
        c, xs = split(z)
        parts = []
        for d, x0, m, prior in zip(data, xs, meas, priors, strict=True):
            if x0.shape[0] == 0:
                continue
            t0 = d.grid.t[d.fit_starts]
            pred = simulate_segments(c, d.commands, t0, x0, steps, settings.dt, substeps)
            parts.append(((pred[:, :, :4] - m) * weight).ravel())
            parts.append(((x0[:, 4:] - prior) / _PRIOR).ravel())
        return np.concatenate(parts)

    # Sparsity: a segment's rows depend on the parameters and its own state, its priors on its state alone.
    rows = []
    col = n_p
    row = 0
    for n in sizes:
        per = (steps + 1) * 4
        for s in range(n):
            rows.append((row, per, col + 7 * s, True))
            row += per
        for s in range(n):
            rows.append((row, 3, col + 7 * s, False))  # the priors: the state alone
            row += 3
        col += 7 * n
    sparsity = lil_matrix((row, z0.size), dtype=np.int8)
    for r0, nr, c0, with_params in rows:
        if with_params:
            sparsity[r0:r0 + nr, :n_p] = 1
        sparsity[r0:r0 + nr, c0:c0 + 7] = 1
    # A delay's derivative is a secant over one sub-step: a prediction is piecewise linear in a delay between
    # sub-step multiples (see vpbo.ident.model), and the slope inside one piece misleads the step and the error.
    h = settings.dt / substeps
    diff_step = np.full(z0.size, np.finfo(float).eps ** 0.5)
    diff_step[:n_p] = [h if n in ("latency", "steer_delay") else diff_step[0] for n in names]
    res = least_squares(residuals, z0, bounds=(lb, ub), diff_step=diff_step,
                        x_scale="jac" if settings.jac_scale else x_scale,
                        loss=settings.loss if robust else "linear", f_scale=settings.f_scale, jac_sparsity=sparsity,
                        max_nfev=max_nfev or settings.max_nfev,
                        method="trf", tr_solver="lsmr", tr_options={"atol": 1e-12, "btol": 1e-12})
    fitted, xs = split(res.x)
    se = covariance(res.jac, res.fun, n_p, res.active_mask[:n_p]) if n_p else np.zeros(0)
    return StageFit(fitted, tuple(xs), dict(zip(names, se.tolist(), strict=True)), float(res.cost), int(res.nfev))


def covariance(jac: object, fun: np.ndarray, n_p: int, active: np.ndarray) -> np.ndarray:
    """Standard errors of the first ``n_p`` unknowns from the Jacobian at the optimum.

    ``cov = s^2 (J^T J)^-1`` with ``s`` the robust (median absolute deviation) scale of the
    residuals; the Schur complement eliminates the segment states. A parameter at a bound, or
    one the residuals do not depend on, gets ``inf``.
    """
    j = jac.toarray() if hasattr(jac, "toarray") else np.asarray(jac)
    h = j.T @ j
    used = fun[fun != 0.0]  # residuals of weight 0 (the poses of a speed-only stage) carry no scale
    used = used if used.size else fun
    s = 1.4826 * float(np.median(np.abs(used - np.median(used))))
    s2 = s * s
    a = h[:n_p, :n_p]
    b = h[:n_p, n_p:]
    c = h[n_p:, n_p:]
    try:
        reduced = a - b @ np.linalg.solve(c + 1e-12 * np.eye(c.shape[0]), b.T) if c.size else a
    except np.linalg.LinAlgError:
        reduced = a
    se = np.full(n_p, np.inf)
    diag = np.diag(reduced)
    ok = diag > 1e-12 * max(float(np.max(np.abs(diag))), 1e-300)
    if ok.any():
        sub = reduced[np.ix_(ok, ok)]
        cov = np.linalg.pinv(sub) * s2
        se[ok] = np.sqrt(np.maximum(np.diag(cov), 0.0))
    se[np.asarray(active) != 0] = np.inf
    return se
