"""``identify``: the car from its driving logs, in stages, with what the data do not determine.

See :mod:`vpbo.ident.fit` for the fit and :mod:`vpbo.ident.excitation` for the tests of what the
logs excite. The result, :class:`Identification`, holds the identified car, one
:class:`~vpbo.ident.fit.ParamEstimate` per parameter, and the prepared logs (for the validation
and the report).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from vpbo.errors import LogError
from vpbo.ident import excitation as ex
from vpbo.ident.fit import DELAYS, FitSettings, ParamEstimate, StageFit, fit_stage, initial_states
from vpbo.ident.logs import DriveLog
from vpbo.ident.model import PARAMS, Car, substep_for
from vpbo.ident.segments import LogData, prepare
from vpbo.vehicle import VehicleParams

__all__ = ["Identification", "identify"]

TYRE_FACTORS = frozenset({"b_f", "c_f", "e_f", "mu_d_f", "b_r", "c_r", "e_r", "mu_d_r"})
"""The Magic-Formula factors, fitted as one curve per axle."""

BODY = ("inertia_z",)
"""Body parameters fitted with the lateral ones (the CG position and the mass are measured with scales)."""


@dataclass(frozen=True)
class Identification:
    """An identified car.

    Attributes
    ----------
    car
        The identified car (parameters not determined are the base car's).
    base
        The base car.
    estimates
        Every parameter considered, in :data:`~vpbo.ident.model.PARAMS` order.
    settings
        The fit's settings.
    data
        The prepared logs.
    states
        The fitted segment states of each log, each shape (S, 7).
    stages
        ``(stage name, residual evaluations, cost)`` in order.
    """

    car: Car
    base: Car
    estimates: tuple[ParamEstimate, ...]
    settings: FitSettings
    data: tuple[LogData, ...] = field(repr=False)
    states: tuple[np.ndarray, ...] = field(repr=False)
    stages: tuple[tuple[str, int, float], ...] = ()

    @property
    def vehicle(self) -> VehicleParams:
        """The identified vehicle, ``mu`` normalised to the larger axle's grip, with
        :attr:`~vpbo.vehicle.VehicleParams.stable_braking` on when its braking would make it unstable
        (:meth:`~vpbo.vehicle.VehicleParams.braking_destabilizes`)."""
        v = self.car.normalized()
        return replace(v, stable_braking=True) if v.braking_destabilizes() else v

    def estimate(self, name: str) -> ParamEstimate:
        """The estimate of parameter ``name``."""
        for e in self.estimates:
            if e.name == name:
                return e
        raise KeyError(name)


def _screen(stage: StageFit, names: Sequence[str], settings: FitSettings,
            start: Car) -> tuple[dict[str, str], dict[str, str]]:
    """The parameters not determined (to reset to the base car) and the weakly determined, with the reasons."""
    drop, weak = {}, {}
    for n in names:
        se, v = stage.se.get(n, math.inf), stage.car.value(n)
        if not math.isfinite(se) and abs(v - start.value(n)) <= 1e-6 * max(abs(start.value(n)), 1e-3):
            drop[n] = "the logs do not constrain it (no effect at the base value)"
            continue
        if not math.isfinite(se):
            # No effect at the fitted value (a braking limit beyond the grip, say): the logs bound it on one side.
            weak[n] = f"it has no effect at {v:.4g}: the logs bound it on one side only"
            continue
        scale = max(abs(v), 0.02) if n in DELAYS else max(abs(v), 1e-9)
        rel = se / scale
        if rel <= settings.determined_rel_se:
            continue
        text = f"standard error {se:.3g} {PARAMS[n].unit}, {100 * rel:.0f} % of {scale:.4g}"
        if n in TYRE_FACTORS:
            # The slip range reached this factor (vpbo.ident.excitation.tyre_plan): it stays in the fitted curve,
            # as fixing it at the base value would bend the curve and bias what trades off against it.
            weak[n] = f"fitted with its curve, alone {text}: it trades off against the curve's other factors"
        elif (n in DELAYS and se <= settings.weak_se_delay) or (n not in DELAYS and rel <= settings.weak_rel_se):
            weak[n] = f"weakly determined, {text}"
        else:
            drop[n] = text
    return drop, weak


def _body_plan(tyre_names: Sequence[str]) -> tuple[list[str], dict[str, str]]:
    """The yaw inertia is fitted with the tyres, when some axle's curve is."""
    if any(n in TYRE_FACTORS or n.startswith("mu_c_s") for n in tyre_names):
        return list(BODY), {}
    return [], {n: "no axle cornered enough to fit its tyres" for n in BODY}


def _restart_delays(run: Callable[..., StageFit], stage: str, fit: StageFit, names: Sequence[str], name: str,
                    dt: float) -> StageFit:
    """The stage again from the two sub-step multiples around the fitted delay; the best of the three.

    A delay shifts the commands by a fraction of a sub-step through the mean over the sub-step, so a prediction
    is piecewise linear in it between multiples of the sub-step, and a fit can stop short of a multiple.
    """
    h = dt / max(substep_for(fit.car, dt), 2)
    offset = fit.car.latency if name == "steer_delay" else 0.0
    total = fit.car.value(name) + offset
    best = fit
    for k in {math.floor(total / h + 1e-9), math.ceil(total / h - 1e-9)}:
        value = k * h - offset
        if value < 0.0 or abs(k * h - total) < 0.05 * h:
            continue
        again = run(f"{stage}, from {name} {value:.3f} s", fit.car.with_values((name,), np.array([value])), names,
                    fit.states, 12, speed_only=stage.startswith("longitudinal"))
        if again.cost < best.cost:
            best = again
    return best


def identify(logs: Sequence[DriveLog], base: VehicleParams, *, base_latency: float = 0.0, tyres: str | None = None,
             settings: FitSettings = FitSettings(),  # noqa: B008
             progress: Callable[[str], None] | None = None) -> Identification:
    """Identify the car that drove ``logs``.

    Parameters
    ----------
    logs
        Checked drive logs (:func:`vpbo.ident.logs.load_log`).
    base
        The car for the starting point and for every parameter the logs do not determine.
    base_latency
        The base car's command latency [s].
    tyres
        ``"pacejka"`` or ``"linear"``: the tyre model fitted; ``None``: the base car's.
    settings
        The fit's settings.
    progress
        Called with one line per stage.

    Raises
    ------
    LogError
        Logs without a segment fast enough to fit.
    """
    say = progress or (lambda _: None)
    start = Car.from_base(base, base_latency, tyres)
    steps = settings.segment_steps
    data = [prepare(log, dt=settings.dt, segment_steps=steps,
                    window_steps=round(settings.window / settings.dt), holdout_every=settings.holdout_every,
                    min_speed=settings.min_speed, v_max=start.vehicle.v_max, steer_max=start.vehicle.steer_max)
            for log in logs]
    if sum(d.fit_starts.size for d in data) < 3:
        raise LogError(f"{', '.join(log.source for log in logs)}: too little driving to fit: fewer than 3 segments "
                       f"of {settings.segment:g} s faster than {settings.min_speed:g} m/s")
    states = [initial_states(d, steps, start.vehicle.wheelbase, start.vehicle.steer_max) for d in data]
    stages: list[tuple[str, int, float]] = []
    reasons: dict[str, str] = {}

    def run(name: str, car: Car, names: Sequence[str], st: Sequence[np.ndarray], nfev: int | None = None,
            robust: bool = False, speed_only: bool = False) -> StageFit:
        fit = fit_stage(car, tuple(names), data, list(st), settings, nfev, robust, speed_only)
        stages.append((name, fit.nfev, fit.cost))
        say(f"{name}: {len(names)} parameters, {fit.nfev} evaluations, cost {fit.cost:.4g}")
        return fit

    fit = run("segment states", start, (), states, 8)
    excite = ex.excitation(fit.car, data, fit.states, steps, settings.dt)
    long_names, why = ex.longitudinal_plan(fit.car, excite)
    reasons.update(why)
    fit = run("longitudinal (speed alone)", fit.car, long_names, fit.states, 12, speed_only=True)
    fit = _restart_delays(run, "longitudinal (speed alone)", fit, long_names, "latency", settings.dt)
    # The latency is what the speed channel sees; what the steering sees beyond it is the steering dead time.
    latency_se = fit.se["latency"]
    excite = ex.excitation(fit.car, data, fit.states, steps, settings.dt)
    steer_names, why = ex.steering_plan(fit.car, excite)
    reasons.update(why)
    tyre_names, why = ex.tyre_plan(fit.car, excite)
    reasons.update(why)
    body, why = _body_plan(tyre_names)
    reasons.update(why)
    lateral = [*steer_names, *body, *tyre_names]
    if lateral:
        fit = run("steering, body and tyres", fit.car, lateral, fit.states, 15)
    # Re-test the excitation on the fitted car (a fitted lag can make the rate limit bind), then fit all together.
    excite = ex.excitation(fit.car, data, fit.states, steps, settings.dt)
    names: list[str] = []
    for plan in (ex.longitudinal_plan, ex.steering_plan, ex.tyre_plan):
        got, why = plan(fit.car, excite)
        names += got
        for n in got:
            reasons.pop(n, None)
        reasons.update(why)
    body, why = _body_plan(names)
    for n in body:
        reasons.pop(n, None)
    reasons.update(why)
    names = [n for n in PARAMS if n in set(names) | set(body)]
    reset = start.with_values(tuple(reasons), np.array([start.value(n) for n in reasons])) if reasons else start
    car = reset.with_values(tuple(names), np.array([fit.car.value(n) for n in names]))

    def joint(name: str, car: Car, names: list[str], st: Sequence[np.ndarray], nfev: int | None = None) -> StageFit:
        free = [n for n in names if n != "latency"]
        out = run(name, car, free, st, nfev, robust=True)
        return replace(out, se={**out.se, "latency": latency_se}) if "latency" in names else out

    fit = joint("all together", car, names, fit.states)
    dropped, weak = _screen(fit, names, settings, start)
    if dropped:
        reasons.update(dropped)
        names = [n for n in names if n not in dropped]
        car = fit.car.with_values(tuple(dropped), np.array([start.value(n) for n in dropped]))
        fit = joint("without the undetermined", car, names, fit.states, settings.max_nfev // 2)
        dropped, weak = _screen(fit, names, settings, start)
        for n, text in dropped.items():  # after the refit: at the base value, base; else kept, and weak
            if abs(fit.car.value(n) - start.value(n)) <= 1e-6 * max(abs(start.value(n)), 1e-3):
                names.remove(n)
                reasons[n] = text
            else:
                weak[n] = f"weakly determined, {text}"
    reasons.update(weak)
    relevant = [n for n in PARAMS if n in set(names) | set(reasons)]
    estimates = tuple(
        ParamEstimate(n, fit.car.value(n), fit.se[n] if n in names else float("nan"), start.value(n),
                      ("weak" if n in weak else "determined") if n in names else "base",
                      reasons.get(n, "") if n not in names or n in weak else "")
        for n in relevant
    )
    return Identification(fit.car, start, estimates, settings, tuple(data), fit.states, tuple(stages))
