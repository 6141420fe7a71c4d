"""Racing opponents: their prediction over the horizon, the decision to follow or pass, and the stage rows.

:class:`OpponentRows` is the part of :meth:`MpccPlanner.step_with_opponents
<vpbo.planner.mpcc.MpccPlanner.step_with_opponents>` that knows about other
cars. It changes nothing of the OCP's shape: it only rewrites, after
:meth:`~vpbo.planner.mpcc.MpccPlanner._stage_params`, the per-stage
parameters the planner already has, and caps the commanded speed.

Notes
-----
The formulation is in ``docs/paper.md`` (Racing opponents); in short:

**Projection.** A car seen at the last tick is projected onto the ego's reference line by a local
search (:meth:`~vpbo.geometry.ClosedCurve.locate`) from its last arc length; a new one by a windowed
:meth:`~vpbo.geometry.ClosedCurve.project`. Arc length ``s_o`` (unwrapped next to the ego's) and
lateral offset ``d_o`` (positive to the left).

**Prediction.** Over the horizon a car keeps its offset and either its speed
(:func:`predict_progress`) or (``profile_prediction``, the default) drives the ego's RVP scaled to
its speed now (:func:`predict_on_profile`, in closed form on the profile's :class:`ProfileClock`),
so that it brakes where the profile brakes. The decision predicts both cars over ``pass_time``,
the ego as a free run on its profile from its speed now, speeding up at ``pass_accel``.

**Overlap.** The ego's CG at stage ``k`` is ``rear_to_cg`` ahead of the stage's arc length; the cars
overlap when ``|s_o,k − s_cg,k| < (l_ego + l_o) / 2 + gap``, for the warm start and for the free run.

**Rows.** Passing on the left raises the lower boundary row ``STAGE.bound_lo`` at the overlapping
stages to ``d_o + (w_ego + w_o) / 2 + clearance`` (the right lowers ``STAGE.bound_hi``), no faster
than ``lateral_rate`` from the ego's offset now, at most ``shift`` beyond the warm start's
contouring error, never beyond the other row; the corridor rows there are widened to them. At the stages
in a hairpin the rows stay until the ego leads the car by ``return_gap`` more.

**Follow.** The RVP speed of each stage is lowered to :func:`follow_speed` of the predicted gap's
excess over ``min_gap + v_o follow_time``; and, in any mode, with a car ahead in the ego's lane
(:meth:`OpponentRows.in_lane`: overlapping it laterally now, or ahead of its nose and moving across into
it, at its lateral speed from its sightings of the last 0.5 s, within the time the ego takes to react and
brake to its speed), the commanded speed is capped by :func:`envelope_speed` (the speed from which the ego,
after ``reaction``, brakes at ``brake_decel`` and stays ``min_gap`` behind the car's predicted
progress at every stage of the pass time). No row of the OCP bounds the progress from above, so the
longitudinal bound is this cap on the command, the plan's speeds shaped to match. On the way out from behind a car
in a pass, its cap never asks for more braking over a stage than the grip left beside the lateral acceleration
(:meth:`OpponentRows.brake_floor`).

**Decision** (:meth:`OpponentRows.decide`). A pass starts when the free run gets past the car within
``pass_time`` (past: ahead by the reach and ``pass_gap``), faster on average by ``speed_margin``, on the
inside of the first bend of the free run if it is a hairpin (curvature above ``hairpin_curvature``) or,
before a faster bend and on a straight, on the side with more room, that side leaving ``min_room + hysteresis``
along the overlap and in the stages' own rows and, on the outside of the first bend of the free run, only when the
free run is past the car before that bend. It goes on while
its room in the stages stays above ``-abort_room`` or the cars are side by side now; when the first
bend of the horizon turns away from its side before the ego is past, it is given up: beside the car
the ego keeps its side and drops back at the follow speeds (:attr:`OpponentRows.backing`), behind
it it follows. Beside the lane of a car it would follow, the ego turns in behind it only once it is slower
than the speed envelope behind the car; until then it keeps its side the same way (its rows, the follow speeds).

The follow speeds are never below what braking from the commanded speed reaches by a stage
(:func:`grip_brake_run`): at ``brake_decel``, or in a bend at the grip left beside the lateral
acceleration on the reference line's curvature, whichever is less; a plan whose last third stops
progressing (:meth:`OpponentRows.stalled`) is replaced by a cold guess at the next tick.

Alone (no opponent within ``look_ahead``) nothing is changed, so the plan and the command are those of
:meth:`~vpbo.planner.mpcc.MpccPlanner.step` to the last bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from vpbo._config import Range, check_fields, checked
from vpbo.control import Command, ControlOutput, Observation, TrackedCar
from vpbo.geometry.angles import wrap_offset
from vpbo.planner.ocp import STAGE
from vpbo.planner.opponents_predict import (
    ProfileClock,
    envelope_speed,
    grip_brake_run,
    grip_share,
    lateral_speed,
    overlap_stages,
    predict_on_profile,
    predict_progress,
)
from vpbo.planner.spec import CarLimits
from vpbo.raceline import Raceline

__all__ = ["Mode", "OpponentRows", "OvertakeSettings", "Predicted", "ProfileClock", "envelope_speed",
           "follow_speed", "grip_brake_run", "grip_share", "lateral_speed", "overlap_stages", "predict_on_profile",
           "predict_progress"]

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
    hairpin_curvature
        Curvature above which a bend is passed on its inside only [1/m], > 0; before a faster bend, as on a
        straight, a pass takes the side with more room (the line takes the inside of a fast bend at its apex).
    follow_time
        Time gap kept behind a followed car [s], >= 0.
    min_gap
        Smallest gap between the bumpers; below it the commanded speed is capped [m], >= 0.
    cap_gain
        Gain of the followed speed on a gap shorter than the one to keep [1/s], > 0.
    follow_decel
        Deceleration at which a following ego closes in on the gap to keep [m/s^2], > 0.
    pass_time
        Time over which the decision predicts both cars to see whether a pass completes [s], > 0.
    pass_accel
        Acceleration of the ego's free run from its speed now up to its profile [m/s^2], > 0.
    pass_pace
        Share of its profile's speed up to which the ego's free run speeds up [-], in (0, 1].
    pass_after
        Time after the predicted end of a pass over which its side must still have room to start it [s], >= 0.
    pass_gap
        Extra lead [m] beyond the half lengths and ``gap`` the ego keeps its side by before it returns to the line
        in front of the passed car, >= 0.
    return_gap
        Extra lead [m] beyond the half lengths and ``gap`` by which the ego leads a car it passes before its side's
        rows end at the stages in a hairpin (curvature above ``hairpin_curvature``), >= 0: out of a hairpin the
        ego, slow and turned off the line, stays on its side until it is clear of the passed car.
    brake_decel
        The ego's braking in the speed envelope behind a car [m/s^2], > 0.
    reaction
        Time the ego keeps its speed before it brakes, in the speed envelope [s], >= 0.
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
    hairpin_curvature: float = checked(0.25, Range(0.0, closed="neither"))
    follow_time: float = checked(0.3, Range(0.0))
    min_gap: float = checked(0.3, Range(0.0))
    cap_gain: float = checked(2.0, Range(0.0, closed="neither"))
    follow_decel: float = checked(4.0, Range(0.0, closed="neither"))
    pass_time: float = checked(3.0, Range(0.0, closed="neither"))
    pass_accel: float = checked(3.0, Range(0.0, closed="neither"))
    pass_pace: float = checked(1.0, Range(0.0, 1.0, closed="right"))
    pass_after: float = checked(0.0, Range(0.0))
    pass_gap: float = checked(0.0, Range(0.0))
    return_gap: float = checked(1.0, Range(0.0))
    brake_decel: float = checked(6.5, Range(0.0, closed="neither"))
    reaction: float = checked(0.15, Range(0.0))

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
    vd
        Its lateral speed, positive to the left [m/s] (:func:`lateral_speed` of its sightings over the last
        :data:`_LATERAL_WINDOW`; 0 for a new car).
    """

    car: int
    s: float
    d: float
    v: float
    length: float
    width: float
    vd: float = 0.0


def follow_speed(v_o: float, excess: np.ndarray, settings: OvertakeSettings) -> np.ndarray:
    """The RVP speed [m/s] of a stage whose gap exceeds the gap to keep by ``excess`` (n,) [m] behind a car at
    ``v_o`` [m/s]: ``sqrt(v_o² + 2 b excess)`` (the speed from which braking at ``b = follow_decel`` reaches
    ``v_o`` at the gap to keep) for ``excess >= 0``, else ``v_o + cap_gain excess``, never below ``v_o / 2``."""
    closing = np.sqrt(v_o * v_o + 2.0 * settings.follow_decel * np.maximum(excess, 0.0))
    falling = np.maximum(v_o + settings.cap_gain * np.minimum(excess, 0.0), 0.5 * v_o)
    return np.asarray(np.where(excess >= 0.0, closing, falling), dtype=float)


_TRACK_TIME = 0.5
"""Longest time [s] since a car's last sighting for which its projection is a local search from there."""

_TRACK_WINDOW = 1.5
"""Half width [m] of that local search around the predicted arc length."""

_LATERAL_WINDOW = 0.5
"""Time [s] over which a car's sightings give its lateral speed (:attr:`Predicted.vd`)."""

_STALL_SHARE = 0.1
"""Share of the profile's progress below which a plan's last third counts as stalled (:meth:`OpponentRows.stalled`)."""


@dataclass
class _Tick:
    """What one tick knows of the opponents (between :meth:`OpponentRows.begin` and :meth:`OpponentRows.end`)."""

    opponents: tuple[TrackedCar, ...]
    cap: float = math.inf
    floor: float = 0.0
    """The lowest command the cap of a car being passed may ask for [m/s] (:meth:`OpponentRows.brake_floor`)."""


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
        self._seen: dict[int, tuple[float, float]] = {}
        self._offsets: dict[int, list[tuple[float, float]]] = {}
        self._clock = ProfileClock.of(reference)
        self.backing: set[int] = set()
        """The cars beside which a pass is given up: the side's rows stay, the speed follows."""

    def reset(self) -> None:
        """Forget the decisions."""
        self.modes = {}
        self._tick = None
        self._seen = {}
        self._offsets = {}
        self.backing = set()

    @property
    def active(self) -> bool:
        """Whether the current tick has opponents within range (only between begin and end)."""
        return self._tick is not None

    def begin(self, obs: Observation, opponents: tuple[TrackedCar, ...]) -> bool:
        """Start a tick; returns False (and stays inactive) when no opponent is within ``look_ahead`` of ``obs``."""
        reach = self.settings.look_ahead + self.car.car_length
        near = tuple(o for o in opponents if math.hypot(o.x - obs.x, o.y - obs.y) <= reach)
        self._tick = _Tick(near, floor=self.brake_floor(obs)) if near else None
        if not near:
            self.modes = {}
        return self._tick is not None

    def end(self, out: ControlOutput, steer: Callable[[float], float] | None = None) -> ControlOutput:
        """End the tick: ``out`` with its speed capped behind a car (see the module notes).

        ``steer`` maps a speed [m/s] to the steering command [rad] of the plan's first stage at that speed (the
        planner's steady-state correction depends on the speed); without it the steering is kept.
        """
        tick, self._tick = self._tick, None
        if tick is None or not out.command.v > tick.cap:
            return out
        delta = out.command.delta if steer is None else steer(tick.cap)
        return replace(out, command=Command(tick.cap, delta))

    def brake_floor(self, obs: Observation) -> float:
        """The lowest speed command [m/s] the cap of a car being passed asks for at ``obs``: its speed less what the
        grip left beside its lateral acceleration ``|v_x r|`` brakes over one stage (:func:`grip_share`).

        On the way out from behind a car (a pass not given up, the car still ahead of the ego's nose), a command
        dropped below it (the car's speed servo brakes in proportion to the drop) took the grip the car needed to turn,
        and it spun or left the track beside the car it was to keep clear of. Following, alongside, and dropping back
        beside a car, the cap brakes as hard as it asks.
        """
        share = grip_share(abs(obs.vx * obs.yaw_rate), self.car.a_y_max)
        return max(obs.vx - self.car.a_x_max * share * self.t_s, 0.0)

    def stalled(self, X: np.ndarray) -> bool:
        """Whether the plan ``X`` (nx, N+1) has given up its progress: over the last third of its stages less than
        :data:`_STALL_SHARE` of what the profile's speed there would give (stuck behind a car, turning in place)."""
        n = X.shape[1]
        k = (2 * n) // 3
        v_ref = float(self._clock.at(self._clock.speeds, np.array(X[3, -1])))
        return bool(X[3, -1] - X[3, k] < _STALL_SHARE * v_ref * self.t_s * (n - 1 - k))

    def locate(self, s_ego: float, opponents: tuple[TrackedCar, ...]) -> list[Predicted]:
        """The opponents on the reference line near the ego's rear axle at ``s_ego`` (unwrapped) [m],
        those ahead within ``look_ahead`` of its CG (or overlapping it), nearest first.

        A car seen at the last tick (at most :data:`_TRACK_TIME` ago) is projected by a local search
        (:meth:`~vpbo.geometry.ClosedCurve.locate`) within :data:`_TRACK_WINDOW` of where its last arc length
        and speed put it now; a new car, or one whose foot point falls at the edge of that window, by a search
        of the line from the ego's CG to ``look_ahead`` and its length beyond.
        """
        curve, cfg = self.reference.curve, self.settings
        length = curve.length
        s_cg = s_ego + self.car.rear_to_cg
        s_cg_w = float(curve.wrap(s_cg))
        found: list[Predicted] = []
        seen: dict[int, tuple[float, float]] = {}
        offsets: dict[int, list[tuple[float, float]]] = {}
        for o in opponents:
            last = self._seen.get(o.car)
            s_w = math.nan
            if last is not None and 0.0 <= o.t - last[0] <= _TRACK_TIME:
                guess = last[1] + max(o.speed, 0.0) * (o.t - last[0])
                s_l, d_l = curve.locate(o.x, o.y, guess, _TRACK_WINDOW)
                if abs(s_l - guess) < 0.95 * _TRACK_WINDOW:
                    s_w, d = s_l % length, d_l
            if s_w != s_w:
                s_p, d_p = curve.project(np.array([o.x, o.y]), s_hint=np.array(s_cg_w),
                                         window=cfg.look_ahead + o.length)
                s_w, d = float(s_p), float(d_p)
            seen[o.car] = (o.t, s_w)
            history = [(t, d_t) for t, d_t in self._offsets.get(o.car, ()) if 0.0 <= o.t - t < _LATERAL_WINDOW]
            history.append((o.t, float(d)))
            offsets[o.car] = history
            ds = wrap_offset(s_w - s_cg_w, length)
            behind = 0.5 * (self.car.car_length + o.length) + cfg.gap
            if -behind < ds <= cfg.look_ahead:
                vd = lateral_speed([t for t, _ in history], [d_t for _, d_t in history])
                found.append(Predicted(o.car, s_cg + ds, float(d), max(o.speed, 0.0), o.length, o.width, vd))
        self._seen, self._offsets = seen, offsets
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
        self.backing &= set(self.modes)
        if not ahead:
            return P
        P = P.copy()
        cfg, car, clock = self.settings, self.car, self._clock
        n = P.shape[1]
        m = max(n, int(math.ceil(cfg.pass_time / self.t_s)) + 1)
        s_cg = P[STAGE.ref_s] + car.rear_to_cg
        s_now = float(x0[3]) + car.rear_to_cg
        tan = P[STAGE.span("tan_x", "tan_y")]
        ref = P[STAGE.span("ref_x", "ref_y")]
        e_now = float(tan[0, 0] * (x0[1] - ref[1, 0]) - tan[1, 0] * (x0[0] - ref[0, 0]))
        e_warm = tan[0] * (X[1] - ref[1]) - tan[1] * (X[0] - ref[0])
        v_cmd = max(float(x0[4]), 0.0) if x0.size > 4 else float(P[STAGE.v_rvp, 0])
        if cfg.profile_prediction:
            v_ref = float(np.interp(np.mod(s_now, clock.length), clock.nodes, clock.speeds))
            v_now = v_cmd if x0.size > 4 else v_ref
            free_m = predict_on_profile(s_now, v_now, self.t_s, m, clock, ramp=cfg.pass_accel / max(v_ref, 1.0),
                                        top=cfg.pass_pace)
        else:  # at the RVP speeds of the stages, the last one beyond them
            v_run = np.concatenate([P[STAGE.v_rvp, :-1], np.full(m - n + 1, P[STAGE.v_rvp, -1])])
            free_m = s_cg[0] + self.t_s * np.concatenate([[0.0], np.cumsum(v_run[: m - 1])])
        free = free_m[:n]
        kappa_cg = clock.at(clock.kappa, s_cg)  # the line's curvature at the stages: the hairpin rows, the follow floor
        brake_run: np.ndarray | None = None
        for opp in ahead:
            s_m = predict_on_profile(opp.s, opp.v, self.t_s, m, clock) if cfg.profile_prediction \
                else predict_progress(opp.s, opp.v, self.t_s, m)
            s_o = s_m[:n]
            reach = 0.5 * (car.car_length + opp.length) + cfg.gap
            alongside = overlap_stages(s_o, free, reach, cfg.pass_gap)
            over = overlap_stages(s_o, s_cg, reach, cfg.pass_gap) | alongside
            mode = self.decide(opp, P, alongside, e_now, s_m, free_m)
            side = 0.5 * (car.car_width + opp.width) + cfg.clearance
            gaps_m = s_m - s_now - 0.5 * (car.car_length + opp.length) - cfg.min_gap
            if mode == "follow" and opp.s > s_now and abs(e_now - opp.d) >= self.lane_band(opp) \
                    and envelope_speed(gaps_m, self.t_s, cfg.brake_decel, cfg.reaction) < v_cmd:
                mode = "left" if e_now > opp.d else "right"  # too fast to get in behind it: keep the side, drop back
                self.modes[opp.car] = mode
                self.backing.add(opp.car)
            if mode != "follow" and cfg.return_gap > 0.0:  # in a hairpin the rows stay until clear of the car
                hairpin = np.abs(kappa_cg) > cfg.hairpin_curvature
                lead = cfg.pass_gap + cfg.return_gap
                leading = overlap_stages(s_o, s_cg, reach, lead) | overlap_stages(s_o, free, reach, lead)
                over = over | (hairpin & leading)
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
            if mode == "follow" or opp.car in self.backing:
                want = cfg.min_gap + opp.v * cfg.follow_time
                gaps = s_o - s_cg - 0.5 * (car.car_length + opp.length)
                if brake_run is None:  # what braking within the grip reaches
                    brake_run = grip_brake_run(v_cmd, kappa_cg, car.a_x_max, car.a_y_max, cfg.brake_decel, self.t_s)
                floor = brake_run
                P[STAGE.v_rvp] = np.minimum(P[STAGE.v_rvp], np.maximum(follow_speed(opp.v, gaps - want, cfg), floor))
            if opp.s > s_now and self.in_lane(opp, e_now, v_cmd, gaps_m[0] + cfg.min_gap):
                cap = envelope_speed(gaps_m, self.t_s, cfg.brake_decel, cfg.reaction)
                if gaps_m[0] < 0.0:
                    cap = min(cap, max(opp.v + cfg.cap_gain * float(gaps_m[0]), 0.0))
                if mode != "follow" and opp.car not in self.backing and gaps_m[0] + cfg.min_gap > 0.0:
                    cap = max(cap, tick.floor)  # on the way out from behind it: no harder than the grip left
                tick.cap = min(tick.cap, cap)
        return P

    def in_lane(self, opp: Predicted, e_now: float, v: float, bumper_gap: float) -> bool:
        """Whether the car ``opp`` ahead is in the ego's lane now or gets into it within the ego's braking time (the
        speed envelope then caps the command; see the module notes).

        The lanes overlap when the lateral offsets, the ego's ``e_now`` [m] and the car's, are closer than the half
        widths and half the clearance. Within the braking time: the car is ahead of the ego's nose (``bumper_gap``
        [m] > 0) and its offset moved on at its lateral speed, ``d_o + vd t``, gets that close to ``e_now`` by a
        stage ``t = k t_s`` up to ``reaction + max(v - v_o, 0) / brake_decel``, the time the ego at ``v`` [m/s] takes
        to react and brake to the car's speed.
        """
        cfg = self.settings
        band = self.lane_band(opp)
        if abs(e_now - opp.d) < band:
            return True
        if not bumper_gap > 0.0:
            return False  # beside it: the passing rows keep the sides
        t_b = cfg.reaction + max(v - opp.v, 0.0) / cfg.brake_decel
        t = self.t_s * np.arange(int(math.ceil(t_b / self.t_s - 1e-9)) + 1)
        return bool(np.any(np.abs(e_now - (opp.d + opp.vd * t)) < band))

    def lane_band(self, opp: Predicted) -> float:
        """Lateral distance [m] below which the ego and ``opp`` share a lane: half widths and half the clearance."""
        return 0.5 * (self.car.car_width + opp.width) + 0.5 * self.settings.clearance

    def rooms(self, opp: Predicted, P: np.ndarray, over: np.ndarray) -> tuple[float, float]:
        """Room [m] on the left and on the right of ``opp`` over the stages ``over`` (bool (n,)) of ``P``."""
        side = 0.5 * (self.car.car_width + opp.width) + self.settings.clearance
        left = float(np.min(P[STAGE.bound_hi, over] - (opp.d + side)))
        right = float(np.min((opp.d - side) - P[STAGE.bound_lo, over]))
        return left, right

    def decide(self, opp: Predicted, P: np.ndarray, over: np.ndarray, e_now: float,
               s_opp: np.ndarray | None = None, s_free: np.ndarray | None = None) -> Mode:
        """The mode for ``opp`` this tick, from its last one (see the module notes); updates :attr:`modes`.

        ``over`` (bool (n,)) are the stages of ``P`` where the ego's free run overlaps ``opp``, ``e_now`` the
        ego's lateral offset now [m]; ``s_opp`` and ``s_free`` (m,), m >= n, the opponent's predicted arc lengths
        and the ego's free run on its profile over the pass time (default: the constant-speed prediction and
        the free run at the RVP speeds of ``P``, over its n stages).
        """
        cfg, car = self.settings, self.car
        last = self.modes.get(opp.car, "follow")
        n = P.shape[1]
        if s_opp is None or s_free is None:
            s_opp = predict_progress(opp.s, opp.v, self.t_s, n)
            s_free = P[STAGE.ref_s, 0] + car.rear_to_cg + self.t_s * np.concatenate(
                [[0.0], np.cumsum(P[STAGE.v_rvp, :-1])])
        reach = 0.5 * (car.car_length + opp.length) + cfg.gap
        side = 0.5 * (car.car_width + opp.width) + cfg.clearance
        if last != "follow" and (opp.car in self.backing or self._outside_bend(last, s_opp[:n], s_free[:n], reach)):
            if over[0]:
                self.backing.add(opp.car)  # beside it on the outside of the coming bend: keep the side, drop back
                return last
            self.backing.discard(opp.car)
            self.modes[opp.car] = "follow"
            return "follow"
        if over.any():
            left, right = self.rooms(opp, P, over)
            k0 = int(np.argmax(over))
            lateral = cfg.lateral_rate * k0 * self.t_s
            open_left = left >= cfg.min_room and (opp.d + side) - e_now <= lateral
            open_right = right >= cfg.min_room and e_now - (opp.d - side) <= lateral
            if last != "follow" and over[0]:
                return last  # alongside now: the pass goes on (backing off beside the car is no way out)
            if last == "left" and left >= -cfg.abort_room:
                return "left"
            if last == "right" and right >= -cfg.abort_room:
                return "right"
            if last != "follow" and (open_left or open_right):
                mode: Mode = "left" if open_left and (left >= right or not open_right) else "right"
                self.modes[opp.car] = mode
                return mode
        mode = self._start(opp, e_now, s_opp, s_free, reach, side)
        if mode != "follow" and over.any():  # the stages' own rows (the footprint's room) must leave it open too
            room = self.rooms(opp, P, over)[0 if mode == "left" else 1]
            mode = mode if room >= cfg.min_room + cfg.hysteresis else "follow"
        if mode == "follow" and last != "follow" and not over.any():
            mode = last  # no overlap within the horizon: the pass stands as it is
        self.modes[opp.car] = mode
        return mode

    def _outside_bend(self, mode: Mode, s_opp: np.ndarray, s_free: np.ndarray, reach: float,
                      kappa: np.ndarray | None = None) -> bool:
        """Whether the first bend of the horizon (curvature above ``max_curvature``) turns away from ``mode``'s side
        and the ego's free run ``s_free`` (n,) is not past ``s_opp`` (n,) by ``reach`` [m] when it gets there;
        ``kappa`` (n,) is the line's curvature at ``s_free`` when the caller has it."""
        if kappa is None:
            kappa = self._clock.at(self._clock.kappa, s_free)
        bends = np.nonzero(np.abs(kappa) > self.settings.max_curvature)[0]
        if bends.size == 0:
            return False
        b = int(bends[0])
        outside = kappa[b] < 0.0 if mode == "left" else kappa[b] > 0.0
        return bool(outside and s_free[b] - s_opp[b] < reach + self.settings.pass_gap)

    def _start(self, opp: Predicted, e_now: float, s_opp: np.ndarray, s_free: np.ndarray, reach: float,
               side: float) -> Mode:
        """Whether a pass starts (the side) or the ego follows, from the predictions over the pass time."""
        cfg, clock = self.settings, self._clock
        rel = s_free - s_opp
        clear = np.nonzero(rel >= reach + cfg.pass_gap)[0]
        overlap = (rel > -reach) & (rel < reach + cfg.pass_gap)
        if clear.size == 0 or not overlap[: clear[0]].any():
            return "follow"  # the free run does not get past within the pass time (or is past already)
        k_end = int(clear[0])
        k0 = int(np.argmax(overlap))
        stop = min(k_end + int(math.ceil(cfg.pass_after / self.t_s)), s_free.size)
        keep = overlap[k0:stop] | (np.arange(k0, stop) >= k_end)
        over_s = s_free[k0:stop][keep]
        margin = 0.5 * self.car.car_width + cfg.clearance
        left = float(np.min(clock.at(clock.d_left, over_s) - margin - (opp.d + side)))
        right = float(np.min((opp.d - side) + clock.at(clock.d_right, over_s) - margin))
        kappa = clock.at(clock.kappa, s_free)
        bends = np.nonzero(np.abs(kappa) > cfg.max_curvature)[0]
        i = int(bends[0]) if bends.size else 0
        lateral = cfg.lateral_rate * k0 * self.t_s
        can_left = left >= cfg.min_room + cfg.hysteresis and (opp.d + side) - e_now <= lateral \
            and not self._outside_bend("left", s_opp, s_free, reach, kappa)
        can_right = right >= cfg.min_room + cfg.hysteresis and e_now - (opp.d - side) <= lateral \
            and not self._outside_bend("right", s_opp, s_free, reach, kappa)
        faster = float(np.mean(np.diff(s_free[: k_end + 1]) - np.diff(s_opp[: k_end + 1]))) / self.t_s \
            >= cfg.speed_margin
        if not faster:
            return "follow"
        if abs(float(kappa[i])) <= cfg.hairpin_curvature:  # a straight or a fast bend: the side with more room
            if can_left and (left >= right or not can_right):
                return "left"
            return "right" if can_right else "follow"
        inside: Mode = "left" if kappa[i] > 0.0 else "right"  # a corner: its inside only
        return inside if (can_left if inside == "left" else can_right) else "follow"
