"""Racing opponents predicted along the ego's reference line: progress, the profile clock, lateral speed, envelope.

The pure functions of :mod:`vpbo.planner.opponents` (see its notes): a car's predicted progress at constant
speed or on the profile, the overlap of two cars' stages, its lateral speed from its recent sightings, the
speed envelope behind it, and braking within the grip a bend leaves.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vpbo.raceline import Raceline

__all__ = ["MIN_BRAKE_SHARE", "ProfileClock", "envelope_speed", "grip_brake_run", "grip_share", "lateral_speed",
           "overlap_stages", "predict_on_profile", "predict_progress"]

MIN_BRAKE_SHARE = 0.25
"""Share of the longitudinal grip braking may always use, at any lateral acceleration [-]."""


def predict_progress(s: float, v: float, t_s: float, n: int) -> np.ndarray:
    """Arc lengths (n,) [m] of a car at ``s`` [m] with constant progress speed ``v`` [m/s] at the stages
    ``k = 0 .. n-1``, ``k t_s`` [s] apart: ``s + v k t_s``."""
    return s + v * t_s * np.arange(n)


@dataclass(frozen=True)
class ProfileClock:
    """A reference line's speed profile as a clock: its closed node tables.

    Attributes
    ----------
    nodes
        Arc lengths of the nodes, closed by the length (M+1,) [m].
    times
        The profile's time at each node (:attr:`~vpbo.raceline.Raceline.t`), closed by its lap time (M+1,) [s].
    speeds
        The profile's speed at each node, closed by the first (M+1,) [m/s].
    length, lap
        The line's length [m] and the profile's lap time [s].
    kappa, d_left, d_right
        The line's signed curvature [1/m] (positive turning left) and its distances to the left and right
        boundaries [m] at the nodes, closed by the first (M+1,).
    """

    nodes: np.ndarray
    times: np.ndarray
    speeds: np.ndarray
    length: float
    lap: float
    kappa: np.ndarray
    d_left: np.ndarray
    d_right: np.ndarray

    @classmethod
    def of(cls, reference: Raceline) -> ProfileClock:
        """The clock of ``reference``."""
        curve = reference.curve

        def closed(a: np.ndarray) -> np.ndarray:
            a = np.asarray(a, dtype=float)
            return np.append(a, a[0])

        return cls(np.append(curve.s, curve.length), np.append(np.asarray(reference.t, dtype=float),
                                                               reference.lap_time),
                   closed(reference.v), float(curve.length), float(reference.lap_time), closed(reference.kappa),
                   closed(reference.d_left), closed(reference.d_right))

    def at(self, table: np.ndarray, s: np.ndarray) -> np.ndarray:
        """``table`` (one of the node tables, shape (M,)) interpolated at the arc lengths ``s`` (any lap,
        any shape) [m]; the result has the shape of ``s``."""
        return np.asarray(np.interp(np.mod(s, self.length), self.nodes, table), dtype=float)


def predict_on_profile(s: float, v: float, t_s: float, n: int, reference: Raceline | ProfileClock,
                       ramp: float = 0.0, top: float = 1.0) -> np.ndarray:
    """Arc lengths (n,) [m] of a car at ``s`` [m] and speed ``v`` [m/s] that drives ``reference``'s speed
    profile scaled to its speed now, ``ds/dt = c v_ref(s)`` with ``c = v / v_ref(s_0)``, at the stages
    ``k = 0 .. n-1``, ``k t_s`` [s] apart; with ``ramp`` > 0 [1/s] the scale grows by ``ramp`` per second
    from ``c`` up to ``top`` (a car below its profile that speeds up towards it; never beyond ``max(c, top)``).

    Its time on the profile runs ``c`` times as fast as its own, so at stage ``k`` it is where the profile's
    node times (:class:`ProfileClock`) reach ``t_ref(s_0) + t_s Σ_{j<k} c_j``: one interpolation each way, no
    loop over the stages (the profile's speed is taken linear in time between nodes).
    """
    clock = reference if isinstance(reference, ProfileClock) else ProfileClock.of(reference)
    w = float(np.mod(s, clock.length))
    scale = v / max(float(np.interp(w, clock.nodes, clock.speeds)), 1e-3)
    k = np.arange(n, dtype=float)
    if ramp > 0.0 and scale < top:
        c = np.minimum(scale + ramp * t_s * k, top)
        run = t_s * np.concatenate([[0.0], np.cumsum(c[:-1])])
    else:
        run = scale * t_s * k
    tau = float(np.interp(w, clock.nodes, clock.times)) + run
    laps = np.floor(tau / clock.lap)
    ahead = np.interp(tau - laps * clock.lap, clock.times, clock.nodes) + laps * clock.length - w
    out = s + np.maximum(ahead, 0.0)
    out[0] = s
    return np.asarray(out, dtype=float)


def overlap_stages(s_opp: np.ndarray, s_ego_cg: np.ndarray, reach: float, ahead: float = 0.0) -> np.ndarray:
    """Whether (bool (n,)) the two CGs at arc lengths ``s_opp`` and ``s_ego_cg`` (n,) [m] are within ``reach`` [m]
    (the ego ahead: within ``reach + ahead``)."""
    rel = s_ego_cg - s_opp
    return np.asarray((rel > -reach) & (rel < reach + ahead), dtype=bool)


def envelope_speed(gaps: np.ndarray, t_s: float, decel: float, reaction: float) -> float:
    """The largest speed [m/s] from which a car that keeps it for ``reaction`` [s] and then brakes at ``decel``
    [m/s^2] (down to a stop) covers at most ``gaps[k]`` [m] by ``k t_s`` [s], for every ``k >= 1`` of
    ``gaps`` (m,) (0 where a gap is negative).

    Per stage, with ``t = k t_s`` and ``t' = max(t - reaction, 0)``: a car that has stopped by ``t``
    (``v <= decel t'``) covers ``v reaction + v² / (2 decel)``, one still braking ``v t - decel t'² / 2``.
    """
    k = np.arange(1, gaps.size)
    if k.size == 0:
        return math.inf
    g = gaps[1:]
    t = t_s * k
    tp = np.maximum(t - reaction, 0.0)
    stopped = -decel * reaction + np.sqrt((decel * reaction) ** 2 + 2.0 * decel * np.maximum(g, 0.0))
    braking = (g + 0.5 * decel * tp * tp) / t
    v = np.where(stopped <= decel * tp, stopped, braking)
    return float(max(np.min(v), 0.0))


def lateral_speed(times: Sequence[float], offsets: Sequence[float]) -> float:
    """The least-squares slope [m/s] of a car's lateral offsets ``offsets`` [m] against the times ``times`` [s] of its
    sightings (same length): ``Σ (t - t̄)(d - d̄) / Σ (t - t̄)²``; 0 with fewer than three sightings or no time
    between them."""
    t = np.asarray(times, dtype=float)
    if t.size < 3:
        return 0.0
    dt = t - float(np.mean(t))
    den = float(dt @ dt)
    if not den > 0.0:
        return 0.0
    d = np.asarray(offsets, dtype=float)
    return float(dt @ (d - float(np.mean(d)))) / den


def grip_share(a_y: float, a_y_max: float) -> float:
    """Share [-] of the longitudinal grip left beside a lateral acceleration ``a_y`` [m/s²] on the friction ellipse
    of ``a_y_max`` [m/s²]: ``sqrt(1 − (a_y / a_y,max)²)``, never below :data:`MIN_BRAKE_SHARE`."""
    return max(math.sqrt(max(1.0 - (a_y / a_y_max) ** 2, 0.0)), MIN_BRAKE_SHARE)


def grip_brake_run(v0: float, kappa: np.ndarray, a_x_max: float, a_y_max: float, decel: float,
                   t_s: float) -> np.ndarray:
    """Speeds [m/s], shape ``(n,)``, of braking from ``v0`` [m/s] over ``n`` stages of ``t_s`` [s] along a line of
    curvature ``kappa`` [1/m], shape ``(n,)``: at each stage at ``decel`` [m/s²] or at the grip left beside the
    lateral acceleration ``v² |κ|``, whichever is less,
    ``v_{k+1} = max(v_k − min(decel, a_x,max grip_share(v_k² |κ_k|, a_y,max)) t_s, 0)``.

    The floor of the follow speeds (:mod:`vpbo.planner.opponents`): following into a bend, targets that dropped at
    ``brake_decel`` asked the plan to brake with the grip the turn needed, and it slid off (traced on
    ``four_corners`` behind two cars, in the kink after the hairpin at 10 m/s). On a straight it is
    ``max(v0 − decel k t_s, 0)``.
    """
    out = []
    v = v0
    for curvature in np.abs(kappa).tolist():
        out.append(v)
        v = max(v - min(decel, a_x_max * grip_share(v * v * curvature, a_y_max)) * t_s, 0.0)
    return np.array(out)
