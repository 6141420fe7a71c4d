"""The VTAPP baseline: velocity-tracking adaptive pure pursuit.

VTAPP (Weng et al., 2024) is the paper's second baseline. It follows the
minimum-curvature line by pure pursuit with a look-ahead distance that grows
with speed, and tracks the reference velocity profile (RVP) of that line.

Notes
-----
**Steering.** The pose of the car is first predicted ``pose_preview``
seconds ahead at its current body velocity and yaw rate, which offsets the
lag of the steering servo. From the rear axle of that pose (rear axle = CG -
l_r (cos psi, sin psi)) the pursuit point is the first point of the
reference line, ahead of the rear axle's projection, at the Euclidean
look-ahead distance ``L_d = clip(l0 + k_v v, L_min, L_max)`` (``v`` the
measured speed). With ``alpha`` the angle from the heading to that point and
``l`` its distance, the circle through the rear axle, tangent to the heading
and through the pursuit point, has curvature ``kappa = 2 sin(alpha) / l``
and the kinematic bicycle steers ``delta_kin = atan(L kappa)`` (``L``
wheelbase). The linear steady-state understeer correction ``K_us v^2 kappa
= K_us v^2 tan(delta_kin) / L`` is added (``K_us`` the vehicle's
understeer gradient, clipped at zero), and the sum is clipped to
``±steer_max``. When the rear axle is farther than ``L_d`` from the line no
point ahead lies at that distance; the pursuit point is then the line point
an arc length ``L_d`` ahead of the projection, and ``l`` its actual
distance.

**Speed.** The commanded speed is ``speed_scale`` times the RVP at the arc
length ``s + v t_preview`` ahead of the CG's projection ``s``; with
``t_preview`` near the time constant of the speed servo, the servo's
acceleration request follows the profile's and braking starts in time.
``speed_scale`` below one keeps a margin to the plant's grip, which the RVP
uses up to its friction fraction with the full braking limit.

**Progress.** The CG is projected onto the line with a local search around
the previous projection; the reported arc length is unwrapped across the
start/finish line from the global projection at :meth:`Vtapp.reset`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from vpbo._config import Range, Rule, check_fields
from vpbo.control import Command, ControlOutput, Observation
from vpbo.errors import ParamsError
from vpbo.raceline import Raceline
from vpbo.vehicle import VehicleParams


@dataclass(frozen=True)
class VtappParams:
    """Gains of the VTAPP controller.

    Attributes
    ----------
    lookahead_base
        Look-ahead distance at standstill, ``l0`` [m].
    lookahead_gain
        Growth of the look-ahead distance with speed, ``k_v`` [s].
    lookahead_min, lookahead_max
        Bounds of the look-ahead distance [m].
    speed_preview
        Time ahead at the current speed at which the RVP is read [s].
    speed_scale
        Factor on the RVP speed [-].
    understeer
        Add the steady-state understeer correction to the steering.
    understeer_scale
        Factor on the vehicle's understeer gradient in that correction [-].
    pose_preview
        Time over which the pose is predicted (constant body velocity and
        yaw rate) before the pursuit point is sought [s].
    search_step
        Arc-length step of the search for the pursuit point [m].
    projection_window
        Half width of the local projection search around the previous arc
        length [m].
    """

    field_rules: ClassVar[Mapping[str, Rule]] = {
        **{name: Range(0.0, closed="neither") for name in (
            "lookahead_min", "lookahead_max", "speed_scale", "search_step", "projection_window")},
        **{name: Range(0.0) for name in (
            "lookahead_base", "lookahead_gain", "speed_preview", "understeer_scale", "pose_preview")},
    }

    lookahead_base: float = 0.3
    lookahead_gain: float = 0.15
    lookahead_min: float = 0.6
    lookahead_max: float = 3.0
    speed_preview: float = 0.15
    speed_scale: float = 0.9
    understeer: bool = True
    understeer_scale: float = 1.0
    pose_preview: float = 0.15
    search_step: float = 0.05
    projection_window: float = 3.0

    def __post_init__(self) -> None:
        check_fields(self, what="VTAPP parameter", error=ParamsError)
        if self.lookahead_min > self.lookahead_max:
            raise ParamsError(
                f"VTAPP parameters: lookahead_min ({self.lookahead_min} m) exceeds "
                f"lookahead_max ({self.lookahead_max} m)"
            )

    @classmethod
    def for_vehicle(cls, vehicle: VehicleParams, **changes: object) -> VtappParams:
        """The gains for ``vehicle``: the look-ahead time and the pose preview from its steering servo.

        With pursuit curvature ``2 e_L / L_d^2`` (``e_L`` the lateral offset of the pursuit point,
        about ``e + T_L ė`` for look-ahead time ``T_L = L_d / v``) the lateral error obeys
        ``ë = -(2 / T_L^2) e - (2 / T_L) ė``. A first-order servo lag ``τ`` makes the characteristic
        polynomial ``τ s^3 + s^2 + (2 / T_L) s + 2 / T_L^2``, which the Routh–Hurwitz criterion
        calls stable only for ``T_L > τ``. The look-ahead gain ``k_v`` is the look-ahead time at
        high speed, so ``k_v = τ`` (``steer_time_constant``, never below 0.1 s) keeps the loop
        stable at every speed, and a pose preview of the servo's delay, ``τ`` plus the steering's dead
        time ``steer_delay`` (no floor: a car without lag, such as the F1TENTH gym's, previews only
        its dead time), offsets the delay itself; the dead time counts towards ``k_v`` too.
        ``changes`` override any gain.
        """
        delay = vehicle.steer_response_delay
        return replace(cls(lookahead_gain=max(delay, 0.1), pose_preview=delay), **changes)  # type: ignore[arg-type]

    def lookahead(self, speed: float) -> float:
        """Look-ahead distance ``clip(l0 + k_v v, L_min, L_max)`` [m] at ``speed`` [m/s]."""
        ld = self.lookahead_base + self.lookahead_gain * max(speed, 0.0)
        return min(max(ld, self.lookahead_min), self.lookahead_max)


@dataclass(frozen=True)
class PursuitPoint:
    """The geometry of one pure-pursuit step.

    Attributes
    ----------
    s
        Arc length of the pursuit point on the reference line [m], wrapped.
    x, y
        Pursuit point [m].
    distance
        Distance from the rear axle to the pursuit point [m].
    alpha
        Angle from the car's heading to the pursuit point [rad], in
        ``(-pi, pi]``, positive to the left.
    curvature
        Curvature of the pursuit arc ``2 sin(alpha) / distance`` [1/m].
    """

    s: float
    x: float
    y: float
    distance: float
    alpha: float
    curvature: float


class Vtapp:
    """Velocity-tracking adaptive pure pursuit on a reference line.

    Parameters
    ----------
    reference
        The line to follow and its velocity profile (the minimum-curvature
        line with its RVP in the standard set-up).
    vehicle
        Vehicle parameters: wheelbase, ``l_r``, steering limit and
        understeer gradient.
    params
        Gains; default :meth:`VtappParams.for_vehicle` of ``vehicle``.

    Attributes
    ----------
    name
        ``"vtapp"``.
    """

    name: str = "vtapp"

    def __init__(
        self, reference: Raceline, vehicle: VehicleParams, params: VtappParams | None = None
    ) -> None:
        self.reference = reference
        self.vehicle = vehicle
        self.params = VtappParams.for_vehicle(vehicle) if params is None else params
        gradient = max(vehicle.understeer_gradient(), 0.0) * self.params.understeer_scale
        self._understeer = gradient if self.params.understeer else 0.0
        self._s_wrapped: float | None = None
        self._s_unwrapped = float("nan")

    # ------------------------------------------------------------ interface
    def reset(self, obs: Observation) -> None:
        """Locate the car on the reference line (global projection of the CG)."""
        s, _ = self.reference.curve.project(np.array([obs.x, obs.y]))
        self._s_wrapped = float(s)
        self._s_unwrapped = float(s)

    def step(self, obs: Observation) -> ControlOutput:
        """Return the speed and steering command for the measured state ``obs``."""
        t0 = time.perf_counter()
        s = self._track_progress(obs)
        speed = math.hypot(obs.vx, obs.vy)
        horizon = self.params.pose_preview
        hint = s + speed * horizon - self.vehicle.l_r
        point = self.pursuit_point(self.predict(obs, horizon), speed, hint)
        delta = self.steering(point.curvature, speed)
        v_cmd = self.speed_command(s, speed)
        return ControlOutput(
            command=Command(v=v_cmd, delta=delta),
            solve_time=time.perf_counter() - t0,
            cost=float("nan"),
            status="ok",
            s=self._s_unwrapped,
        )

    # ------------------------------------------------------------ parts
    @property
    def progress(self) -> float:
        """Unwrapped arc length of the car on the reference line [m] (NaN before reset)."""
        return self._s_unwrapped

    def steering(self, curvature: float, speed: float) -> float:
        """Steering angle [rad] for a pursuit arc of ``curvature`` [1/m] at ``speed`` [m/s].

        ``atan(L kappa) + K_us v^2 kappa``, clipped to ``±steer_max``.
        """
        delta = math.atan(self.vehicle.wheelbase * curvature)
        delta += self._understeer * speed * speed * curvature
        limit = self.vehicle.steer_max
        return min(max(delta, -limit), limit)

    def speed_command(self, s: float, speed: float) -> float:
        """Commanded speed [m/s]: the scaled RVP ``v t_preview`` ahead of arc length ``s`` [m]."""
        s_ahead = s + max(speed, 0.0) * self.params.speed_preview
        v_ref = float(self.reference.speed(s_ahead))
        return self.params.speed_scale * v_ref

    @staticmethod
    def predict(obs: Observation, horizon: float) -> Observation:
        """The state ``horizon`` [s] ahead at constant body velocity and yaw rate.

        Parameters
        ----------
        obs
            Measured state.
        horizon
            Prediction time [s]; ``obs`` itself is returned when it is not
            positive.

        Returns
        -------
        Observation
            ``obs`` with time, position and yaw moved on (midpoint rule, four
            steps).
        """
        if horizon <= 0.0:
            return obs
        x, y, psi = obs.x, obs.y, obs.psi
        n = 4
        dt = horizon / n
        for _ in range(n):
            mid = psi + 0.5 * obs.yaw_rate * dt
            x += (obs.vx * math.cos(mid) - obs.vy * math.sin(mid)) * dt
            y += (obs.vx * math.sin(mid) + obs.vy * math.cos(mid)) * dt
            psi += obs.yaw_rate * dt
        return replace(obs, t=obs.t + horizon, x=x, y=y, psi=psi)

    def pursuit_point(self, obs: Observation, speed: float, s_hint: float) -> PursuitPoint:
        """The pursuit point for the car at pose ``obs``.

        Parameters
        ----------
        obs
            Pose of the car (CG position and heading).
        speed
            Speed that sets the look-ahead distance [m/s].
        s_hint
            Arc length near the rear axle's projection [m], the centre of the
            local projection search.

        Returns
        -------
        PursuitPoint
        """
        p = self.params
        curve = self.reference.curve
        cos_psi, sin_psi = math.cos(obs.psi), math.sin(obs.psi)
        rear = np.array([obs.x - self.vehicle.l_r * cos_psi, obs.y - self.vehicle.l_r * sin_psi])
        s_found, d_found = curve.project(rear, s_hint=np.array(s_hint),
                                         window=p.projection_window)
        s_rear, d_rear = float(s_found), float(d_found)
        ld = p.lookahead(speed)
        span = ld + abs(d_rear) + p.search_step
        n = max(2, int(math.ceil(span / p.search_step)) + 1)
        s_grid = s_rear + np.linspace(0.0, span, n)
        pts = curve.position(s_grid)
        dist = np.hypot(pts[:, 0] - rear[0], pts[:, 1] - rear[1])
        if dist[0] >= ld:
            s_goal = s_rear + ld
        else:
            beyond = np.nonzero(dist >= ld)[0]
            if beyond.size == 0:
                s_goal = float(s_grid[-1])
            else:
                j = int(beyond[0])
                w = (ld - dist[j - 1]) / max(float(dist[j] - dist[j - 1]), 1e-12)
                s_goal = float(s_grid[j - 1] + w * (s_grid[j] - s_grid[j - 1]))
        gx, gy = (float(c) for c in curve.position(s_goal))
        dx, dy = gx - float(rear[0]), gy - float(rear[1])
        distance = max(math.hypot(dx, dy), 1e-6)
        alpha = math.atan2(-sin_psi * dx + cos_psi * dy, cos_psi * dx + sin_psi * dy)
        return PursuitPoint(
            s=float(curve.wrap(s_goal)), x=gx, y=gy, distance=distance, alpha=alpha,
            curvature=2.0 * math.sin(alpha) / distance,
        )

    def _track_progress(self, obs: Observation) -> float:
        """Project the CG near the previous arc length; return it wrapped [m]."""
        curve = self.reference.curve
        xy = np.array([obs.x, obs.y])
        if self._s_wrapped is None:
            s, _ = curve.project(xy)
            s_new = float(s)
            self._s_unwrapped = s_new
        else:
            s, _ = curve.project(xy, s_hint=np.array(self._s_wrapped),
                                 window=self.params.projection_window)
            s_new = float(s)
            length = curve.length
            ds = (s_new - self._s_wrapped + 0.5 * length) % length - 0.5 * length
            self._s_unwrapped += ds
        self._s_wrapped = s_new
        return s_new
