"""Racing opponents: their prediction over the horizon, the decision to follow or pass, and the stage rows.

:class:`OpponentRows` is the part of :meth:`MpccPlanner.step_with_opponents
<vpbo.planner.mpcc.MpccPlanner.step_with_opponents>` that knows about other
cars. It changes nothing of the OCP's shape: it only rewrites, after
:meth:`~vpbo.planner.mpcc.MpccPlanner._stage_params`, the per-stage
parameters the planner already has, and caps the commanded speed.

Notes
-----
**Prediction.** A tracked car's centre of gravity is projected onto the
ego's reference line (arc length ``s_o``, unwrapped next to the ego's, and
lateral offset ``d_o``, positive to the left). Over the horizon it keeps
its offset, and either its speed along the line: at stage ``k``, ``k T_s``
after the observation, it is at ``s_o + v_o k T_s`` (:func:`predict_progress`),
or (``profile_prediction``, the default) the ego's RVP scaled to its speed
now, so that it is predicted to brake where the profile brakes
(:func:`predict_on_profile`).

**Overlap.** The ego's CG at stage ``k`` is ``rear_to_cg`` ahead of the
stage's arc length ``s̄_k`` (the rear axle's, from the warm start). The two
cars overlap longitudinally at stage ``k`` when ``|s_o,k − s̄_k − rear_to_cg|
< (l_ego + l_o) / 2 + gap``, or when the same holds for the ego driving its
RVP speeds from where it is now (``s_cg,0 + T_s Σ_{j<k} v_rvp,j``): the warm
start of a car that follows never reaches the car ahead, the free run does.
The decision looks at the free run's overlap alone (it does not depend on
the last plan, so it does not flip with it); the rows hold at both.

**Rows.** Passing on the left means ``e_con >= d_o + (w_ego + w_o) / 2 +
clearance`` at the overlapping stages: the lower boundary row
``STAGE.bound_lo`` is raised to that; passing on the right lowers
``STAGE.bound_hi`` to ``d_o − (...)``; neither further from the ego's
offset now ``e_0`` than ``lateral_rate k T_s`` (the row asks for no faster
lateral move than that), nor further than ``shift`` beyond the warm start's
contouring error at the stage (the row moves a little per tick, so that the
one QP of the real-time iteration stays near its linearisation), nor beyond
the other row (the
track keeps priority over the opponent), and the corridor rows
(``STAGE.corr_lo``, ``STAGE.corr_hi``) at those stages are widened to the
boundary rows so that they do not hold the ego on the line. Both rows are the planner's exact
penalty on the track boundaries, so an infeasible row costs, it does not
break the QP. Following changes no row: it lowers the RVP speed
``STAGE.v_rvp`` of each stage to at most :func:`follow_speed` of the
excess ``g_k − g*`` of the predicted gap between the bumpers at the stage
over the gap to keep ``g* = min_gap + v_o follow_time``, so the plan closes
in on a gap larger than ``g*`` no faster than it can brake to ``v_o`` there,
and drops back from a smaller one. In any mode, when the ego is behind the opponent now
(their lateral offsets closer than ``(w_ego + w_o) / 2 + clearance / 2``)
and the gap between the bumpers is below ``min_gap``, the commanded speed
is capped at ``v_o + cap_gain (gap − min_gap)`` (never below 0), the last
resort: a blocked pass follows.

**Decision** (:meth:`OpponentRows.decide`), per opponent ahead within
``look_ahead`` (nearest first; a car whose CG is behind the ego's by more
than the half lengths plus ``gap`` is not the ego's to avoid). The room of a
side is the smallest, over the overlapping stages, of how far the track's
boundary row leaves the ego beyond the side's row (the left: ``bound_hi −
(d_o + ...)``). A side is open when its room is at least ``min_room`` and
the lateral move it asks for by the first overlapping stage ``k0`` is at
most ``lateral_rate k0 T_s``. A pass starts (from follow) on the open side
with more room when that room is at least ``min_room + hysteresis`` and the
ego's RVP speed over the overlap exceeds the opponent's speed by
``speed_margin`` (so passes start where the opponent is slower than the
ego's profile: in its braking zones and out of the corners), and when the
free run is past the opponent by the end of the horizon (the pass completes
within it), and when, from now to the end of the overlap, the reference
line's curvature is at most ``max_curvature`` and the ego's RVP speed drops
by at most ``brake_margin`` (a pass starts on a straight and ends before the
braking zone: one still alongside into a corner leaves the ego on the wrong
side of the line at the apex, too fast). A pass goes
on while its side's room stays above ``-abort_room`` or the cars overlap at
stage 0 (beside each other, where backing off is no way out; the other side is taken only when
this one closes and the other is open), and ends in follow when neither
side is open. With no overlapping stage the mode stays as it is.

Alone (no opponent within ``look_ahead``) nothing is changed, so the plan
and the command are those of :meth:`~vpbo.planner.mpcc.MpccPlanner.step`
to the last bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from vpbo._config import Range, check_fields, checked
from vpbo.control import Command, ControlOutput, Observation, TrackedCar
from vpbo.planner.ocp import STAGE
from vpbo.planner.spec import CarLimits
from vpbo.raceline import Raceline

__all__ = ["Mode", "OpponentRows", "OvertakeSettings", "Predicted", "follow_speed", "overlap_stages",
           "predict_on_profile", "predict_progress"]

Mode = Literal["follow", "left", "right"]
"""What the ego does about one opponent."""


@dataclass(frozen=True)
class OvertakeSettings:
    """Settings of the decision layer and of the rows (see the module notes).

    A value outside its range raises :class:`~vpbo.errors.ConfigError`.

    Attributes
    ----------
    look_ahead
        Largest arc length ahead of the ego's CG at which a car is considered [m], > 0.
    profile_prediction
        Predict a car on the ego's speed profile scaled to its speed now (:func:`predict_on_profile`)
        rather than at constant speed (:func:`predict_progress`).
    gap
        Longitudinal gap beyond the two half lengths within which the cars overlap [m], >= 0.
    clearance
        Lateral clearance between the two footprints when passing [m], >= 0.
    min_room
        Room a side must leave beyond the passing row to be open [m], >= 0.
    hysteresis
        Extra room needed to start a pass [m], >= 0.
    abort_room
        A pass goes on while its side's room is above ``-abort_room`` [m], >= 0.
    speed_margin
        Excess of the ego's RVP speed over the opponent's speed needed to start a pass [m/s], >= 0.
    lateral_rate
        Fastest lateral move a pass may ask for before the overlap [m/s], > 0.
    shift
        Largest lateral move of a passing row beyond the warm start's contouring error, per tick [m], > 0.
    max_curvature
        Largest curvature of the reference line until the end of the overlap where a pass may start [1/m], > 0.
    brake_margin
        Largest drop of the ego's RVP speed until the end of the overlap where a pass may start [m/s], > 0.
    follow_time
        Time gap kept behind a followed car [s], >= 0.
    min_gap
        Smallest gap between the bumpers; below it the commanded speed is capped [m], >= 0.
    cap_gain
        Gain of the followed speed on a gap shorter than the one to keep [1/s], > 0.
    follow_decel
        Deceleration at which a following ego closes in on the gap to keep [m/s^2], > 0.
    """

    look_ahead: float = checked(15.0, Range(0.0, closed="neither"))
    profile_prediction: bool = True
    gap: float = checked(0.4, Range(0.0))
    clearance: float = checked(0.25, Range(0.0))
    min_room: float = checked(0.05, Range(0.0))
    hysteresis: float = checked(0.1, Range(0.0))
    abort_room: float = checked(0.2, Range(0.0))
    speed_margin: float = checked(0.3, Range(0.0))
    lateral_rate: float = checked(1.5, Range(0.0, closed="neither"))
    shift: float = checked(0.1, Range(0.0, closed="neither"))
    max_curvature: float = checked(0.05, Range(0.0, closed="neither"))
    brake_margin: float = checked(1.0, Range(0.0, closed="neither"))
    follow_time: float = checked(0.3, Range(0.0))
    min_gap: float = checked(0.3, Range(0.0))
    cap_gain: float = checked(2.0, Range(0.0, closed="neither"))
    follow_decel: float = checked(4.0, Range(0.0, closed="neither"))

    def __post_init__(self) -> None:
        check_fields(self, what="overtake settings")


@dataclass(frozen=True)
class Predicted:
    """One tracked car on the ego's reference line.

    Attributes
    ----------
    car
        Its index in the race [-].
    s
        Arc length of its CG now, unwrapped next to the ego's [m].
    d
        Its lateral offset, positive to the left [m].
    v
        Its speed [m/s] (>= 0).
    length, width
        Its footprint [m].
    """

    car: int
    s: float
    d: float
    v: float
    length: float
    width: float


def predict_progress(s: float, v: float, t_s: float, n: int) -> np.ndarray:
    """Arc lengths (n,) [m] of a car at ``s`` [m] with constant progress speed ``v`` [m/s] at the stages
    ``k = 0 .. n-1``, ``k t_s`` [s] apart: ``s + v k t_s``."""
    return s + v * t_s * np.arange(n)


def predict_on_profile(s: float, v: float, t_s: float, n: int, reference: Raceline) -> np.ndarray:
    """Arc lengths (n,) [m] of a car at ``s`` [m] and speed ``v`` [m/s] that drives ``reference``'s speed
    profile scaled to its speed now: ``s_{k+1} = s_k + t_s v v_ref(s_k) / v_ref(s)``."""
    curve = reference.curve
    length = curve.length
    nodes = np.append(curve.s, length)
    speeds = np.append(np.asarray(reference.v, dtype=float), float(reference.v[0]))

    def speed(at: float) -> float:  # Raceline.speed of one arc length, without its per-call tables
        r = float(np.mod(at, length))
        return float(np.interp(r - length if r >= length else r, nodes, speeds))

    out = np.empty(n)
    out[0] = s
    scale = v / max(speed(s), 1e-3)
    for k in range(1, n):
        out[k] = out[k - 1] + t_s * scale * speed(float(out[k - 1]))
    return out


def overlap_stages(s_opp: np.ndarray, s_ego_cg: np.ndarray, reach: float) -> np.ndarray:
    """Whether (bool (n,)) the two CGs at arc lengths ``s_opp`` and ``s_ego_cg`` (n,) [m] are within ``reach`` [m]."""
    return np.asarray(np.abs(s_opp - s_ego_cg) < reach, dtype=bool)


def follow_speed(v_o: float, excess: np.ndarray, settings: OvertakeSettings) -> np.ndarray:
    """The RVP speed [m/s] of a stage whose gap exceeds the gap to keep by ``excess`` (n,) [m] behind a car at
    ``v_o`` [m/s]: ``sqrt(v_o² + 2 b excess)`` (the speed from which braking at ``b = follow_decel`` reaches
    ``v_o`` at the gap to keep) for ``excess >= 0``, else ``v_o + cap_gain excess``, never below ``v_o / 2``."""
    closing = np.sqrt(v_o * v_o + 2.0 * settings.follow_decel * np.maximum(excess, 0.0))
    falling = np.maximum(v_o + settings.cap_gain * np.minimum(excess, 0.0), 0.5 * v_o)
    return np.asarray(np.where(excess >= 0.0, closing, falling), dtype=float)


@dataclass
class _Tick:
    """What one tick knows of the opponents (between :meth:`OpponentRows.begin` and :meth:`OpponentRows.end`)."""

    opponents: tuple[TrackedCar, ...]
    cap: float = math.inf


class OpponentRows:
    """The opponent logic of one planner (see the module notes).

    Parameters
    ----------
    reference
        The planner's reference line.
    car
        The ego's geometry (``rear_to_cg``, ``car_length``, ``car_width``).
    t_s
        Stage spacing of the OCP [s].
    settings
        The decision and row settings.
    """

    def __init__(self, reference: Raceline, car: CarLimits, t_s: float,
                 settings: OvertakeSettings | None = None) -> None:
        self.reference = reference
        self.car = car
        self.t_s = t_s
        self.settings = OvertakeSettings() if settings is None else settings
        self.modes: dict[int, Mode] = {}
        self._tick: _Tick | None = None

    def reset(self) -> None:
        """Forget the decisions."""
        self.modes = {}
        self._tick = None

    @property
    def active(self) -> bool:
        """Whether the current tick has opponents within range (only between begin and end)."""
        return self._tick is not None

    def begin(self, obs: Observation, opponents: tuple[TrackedCar, ...]) -> bool:
        """Start a tick; returns False (and stays inactive) when no opponent is within ``look_ahead`` of ``obs``."""
        reach = self.settings.look_ahead + self.car.car_length
        near = tuple(o for o in opponents if math.hypot(o.x - obs.x, o.y - obs.y) <= reach)
        self._tick = _Tick(near) if near else None
        if not near:
            self.modes = {}
        return self._tick is not None

    def end(self, out: ControlOutput) -> ControlOutput:
        """End the tick: ``out`` with its speed capped when following too close."""
        tick, self._tick = self._tick, None
        if tick is None or not out.command.v > tick.cap:
            return out
        return replace(out, command=Command(tick.cap, out.command.delta))

    def locate(self, s_ego: float, opponents: tuple[TrackedCar, ...]) -> list[Predicted]:
        """The opponents on the reference line near the ego's rear axle at ``s_ego`` (unwrapped) [m],
        those ahead within ``look_ahead`` of its CG (or overlapping it), nearest first."""
        curve, cfg = self.reference.curve, self.settings
        length = curve.length
        s_cg = s_ego + self.car.rear_to_cg
        found: list[Predicted] = []
        for o in opponents:
            s_w, d = curve.project(np.array([o.x, o.y]), s_hint=np.array(curve.wrap(s_cg)),
                                   window=cfg.look_ahead + o.length)
            ds = (float(s_w) - float(curve.wrap(s_cg)) + 0.5 * length) % length - 0.5 * length
            behind = 0.5 * (self.car.car_length + o.length) + cfg.gap
            if -behind < ds <= cfg.look_ahead:
                found.append(Predicted(o.car, s_cg + ds, float(d), max(o.speed, 0.0), o.length, o.width))
        return sorted(found, key=lambda p: p.s)

    def apply(self, P: np.ndarray, x0: np.ndarray, X: np.ndarray) -> np.ndarray:
        """The stage parameters ``P`` (np, N+1) with every opponent kept out (see the module notes).

        ``x0`` is the initial state (its arc length ``x0[3]`` and position ``x0[0:2]``), ``X``
        (nx, N+1) the warm start (its positions ``X[0:2]``).
        Returns ``P`` itself when no opponent is ahead, else a modified copy.
        """
        tick = self._tick
        if tick is None:
            return P
        ahead = self.locate(float(x0[3]), tick.opponents)
        self.modes = {car: mode for car, mode in self.modes.items() if any(p.car == car for p in ahead)}
        if not ahead:
            return P
        P = P.copy()
        cfg, car = self.settings, self.car
        n = P.shape[1]
        s_cg = P[STAGE.ref_s] + car.rear_to_cg
        tan = P[STAGE.span("tan_x", "tan_y")]
        ref = P[STAGE.span("ref_x", "ref_y")]
        e_now = float(tan[0, 0] * (x0[1] - ref[1, 0]) - tan[1, 0] * (x0[0] - ref[0, 0]))
        e_warm = tan[0] * (X[1] - ref[1]) - tan[1] * (X[0] - ref[0])
        free = s_cg[0] + self.t_s * np.concatenate([[0.0], np.cumsum(P[STAGE.v_rvp, :-1])])
        for opp in ahead:
            s_o = predict_on_profile(opp.s, opp.v, self.t_s, n, self.reference) if cfg.profile_prediction \
                else predict_progress(opp.s, opp.v, self.t_s, n)
            reach = 0.5 * (car.car_length + opp.length) + cfg.gap
            alongside = overlap_stages(s_o, free, reach)
            over = overlap_stages(s_o, s_cg, reach) | alongside
            mode = self.decide(opp, P, alongside, e_now)
            side = 0.5 * (car.car_width + opp.width) + cfg.clearance
            lo, hi = P[STAGE.bound_lo, over], P[STAGE.bound_hi, over]
            ramp = np.minimum(e_now + cfg.lateral_rate * self.t_s * np.arange(n), e_warm + cfg.shift) - e_now
            if mode == "left":
                P[STAGE.bound_lo, over] = np.minimum(np.maximum(lo, np.minimum(opp.d + side, e_now + ramp[over])), hi)
            elif mode == "right":
                ramp = np.maximum(e_now - cfg.lateral_rate * self.t_s * np.arange(n), e_warm - cfg.shift) - e_now
                P[STAGE.bound_hi, over] = np.maximum(np.minimum(hi, np.maximum(opp.d - side, e_now + ramp[over])), lo)
            if mode != "follow":
                P[STAGE.corr_lo, over] = P[STAGE.bound_lo, over]
                P[STAGE.corr_hi, over] = P[STAGE.bound_hi, over]
            else:
                want = cfg.min_gap + opp.v * cfg.follow_time
                gaps = s_o - s_cg - 0.5 * (car.car_length + opp.length)
                P[STAGE.v_rvp] = np.minimum(P[STAGE.v_rvp], follow_speed(opp.v, gaps - want, cfg))
            bumper = opp.s - (float(x0[3]) + car.rear_to_cg) - 0.5 * (car.car_length + opp.length)
            behind = abs(e_now - opp.d) < side - 0.5 * cfg.clearance
            if behind and bumper < cfg.min_gap:
                tick.cap = min(tick.cap, max(opp.v + cfg.cap_gain * (bumper - cfg.min_gap), 0.0))
        return P

    def rooms(self, opp: Predicted, P: np.ndarray, over: np.ndarray) -> tuple[float, float]:
        """Room [m] on the left and on the right of ``opp`` over the stages ``over`` (bool (n,)) of ``P``."""
        side = 0.5 * (self.car.car_width + opp.width) + self.settings.clearance
        left = float(np.min(P[STAGE.bound_hi, over] - (opp.d + side)))
        right = float(np.min((opp.d - side) - P[STAGE.bound_lo, over]))
        return left, right

    def decide(self, opp: Predicted, P: np.ndarray, over: np.ndarray, e_now: float) -> Mode:
        """The mode for ``opp`` this tick, from its last one (see the module notes); updates :attr:`modes`.

        ``over`` (bool (n,)) are the stages of ``P`` where the ego's free run overlaps ``opp``, ``e_now`` the
        ego's lateral offset now [m].
        """
        cfg = self.settings
        last = self.modes.get(opp.car, "follow")
        if not over.any():
            return last
        completes = not over[-1]
        k0 = int(np.argmax(over))
        left, right = self.rooms(opp, P, over)
        side = 0.5 * (self.car.car_width + opp.width) + cfg.clearance
        reach = cfg.lateral_rate * k0 * self.t_s
        open_left = left >= cfg.min_room and (opp.d + side) - e_now <= reach
        open_right = right >= cfg.min_room and e_now - (opp.d - side) <= reach
        if last != "follow" and over[0]:
            mode: Mode = last  # alongside now: the pass goes on (backing off beside the car is no way out)
        elif last == "left" and left >= -cfg.abort_room:
            mode = "left"
        elif last == "right" and right >= -cfg.abort_room:
            mode = "right"
        elif last != "follow" and (open_left or open_right):
            mode = "left" if open_left and (left >= right or not open_right) else "right"
        else:
            faster = float(np.mean(P[STAGE.v_rvp, over])) > opp.v + cfg.speed_margin
            pick_left = open_left and (left >= right or not open_right)
            best: Mode = "left" if pick_left else "right"
            room = left if pick_left else right
            window = slice(0, int(np.nonzero(over)[0][-1]) + 1)
            straight = float(np.max(np.abs(self.reference.curve.curvature(P[STAGE.ref_s, window])))) \
                <= cfg.max_curvature and float(np.min(P[STAGE.v_rvp, window])) >= float(P[STAGE.v_rvp, 0]) \
                - cfg.brake_margin
            mode = best if (open_left or open_right) and faster and completes and straight \
                and room >= cfg.min_room + cfg.hysteresis else "follow"
        self.modes[opp.car] = mode
        return mode
