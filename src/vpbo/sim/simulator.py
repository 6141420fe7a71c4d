"""Dynamic single-track simulator: the high-fidelity plant.

The car is a rigid single-track ("bicycle") body with Pacejka Magic-Formula
lateral tyre forces, a speed servo with speed-dependent drive limit, a
steering servo with lag and rate limit, command latency and measurement
noise. It is driven by chassis commands (:class:`vpbo.control.Command`)
and integrated by fixed-step fourth-order Runge-Kutta, each sub-step one call
of the same equations compiled to C (:mod:`vpbo.sim.compiled`) or, without a
C compiler, on plain Python floats, with the same results to the last bit.

The dynamics are in :mod:`vpbo.sim.dynamics`, the settings in
:mod:`vpbo.sim.config`.

Events end a step early: the footprint leaving the track (checked at least
every ``track_check_distance`` of travel and at the end of every step), a
spin (body slip or yaw rate beyond what the path allows) and non-finite
states.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from vpbo.control import Command, Observation
from vpbo.errors import ConfigError
from vpbo.sim.compiled import load_rk4
from vpbo.sim.config import SimConfig
from vpbo.sim.dynamics import build_rhs, clip_command, rhs_constants, scaled_vehicle, stable_substep
from vpbo.track.index import TrackIndex
from vpbo.vehicle import VehicleParams

BANG_BANG_DEADBAND = 1e-4
"""A ``bang_bang`` steering servo holds still within this distance of its command [rad] (the gym's)."""

if TYPE_CHECKING:
    from vpbo.track.model import Track

STATE_NAMES: tuple[str, ...] = ("x", "y", "psi", "vx", "vy", "r", "delta")
"""Names of the entries of the state vector, in order."""

EventKind = Literal["off_track", "spin", "non_finite"]


@dataclass(frozen=True)
class CarState:
    """State of the simulated car at one instant.

    Attributes
    ----------
    t
        Time since the last reset [s].
    x, y
        Position of the centre of gravity [m].
    psi
        Yaw angle [rad], continuous (not wrapped to a 2 pi interval).
    vx, vy
        Body-frame longitudinal and lateral velocity of the CG [m/s].
    r
        Yaw rate [rad/s].
    delta
        Actual steering angle [rad].
    """

    t: float
    x: float
    y: float
    psi: float
    vx: float
    vy: float
    r: float
    delta: float

    @property
    def speed(self) -> float:
        """Speed of the CG, ``hypot(vx, vy)`` [m/s]."""
        return math.hypot(self.vx, self.vy)

    @property
    def slip_angle(self) -> float:
        """Body slip angle ``atan2(vy, vx)`` [rad]; 0 at standstill."""
        return math.atan2(self.vy, self.vx)

    def rear_axle_position(self, l_r: float) -> tuple[float, float]:
        """Position of the rear-axle centre [m], ``l_r`` [m] behind the CG."""
        return self.x - l_r * math.cos(self.psi), self.y - l_r * math.sin(self.psi)

    def as_array(self) -> np.ndarray:
        """The state vector ``[x, y, psi, vx, vy, r, delta]``, shape (7,)."""
        return np.array([self.x, self.y, self.psi, self.vx, self.vy, self.r, self.delta])


@dataclass(frozen=True)
class SimEvent:
    """Something that ends a run.

    Attributes
    ----------
    t
        Time of detection [s].
    kind
        ``"off_track"``, ``"spin"`` or ``"non_finite"``.
    message
        Human-readable reason with the relevant numbers.
    """

    t: float
    kind: EventKind
    message: str


@dataclass(frozen=True)
class StepResult:
    """Outcome of :meth:`Simulator.step`.

    Attributes
    ----------
    state
        State at the end of the step, or at the event.
    event
        The first event detected in the step, else ``None``.
    """

    state: CarState
    event: SimEvent | None = None


class Simulator:
    """The dynamic single-track plant, stepped one control period at a time.

    Parameters
    ----------
    vehicle
        Nominal vehicle parameters (what the controller believes).
    track
        Track for the off-track test and :meth:`reset_on_track`; ``None``
        simulates an open area.
    config
        Simulator settings, including the model-mismatch factors.
    compiled
        Integrate with the compiled RK4 sub-step (:mod:`vpbo.sim.compiled`: the same results to
        the last bit, several times faster) when a C compiler is available; ``False``, or without
        a compiler (with a warning), the Python step.

    Notes
    -----
    A fresh simulator stands still at the start of the track (``s = 0``,
    on the centerline) or at the origin heading along +x without a track.
    """

    def __init__(
        self,
        vehicle: VehicleParams,
        track: Track | None = None,
        config: SimConfig = SimConfig(),  # noqa: B008
        *,
        compiled: bool = True,
    ) -> None:
        if not isinstance(vehicle, VehicleParams):
            raise ConfigError(f"vehicle must be VehicleParams, got {type(vehicle).__name__}")
        if not isinstance(config, SimConfig):
            raise ConfigError(f"config must be SimConfig, got {type(config).__name__}")
        self._vehicle = vehicle
        self._track = track
        self._config = config
        self._eff = scaled_vehicle(vehicle, config)
        self._substep = min(config.dt, stable_substep(self._eff, config))
        rhs = build_rhs(
            self._eff, config.load_transfer, config.blend_speed_low, config.blend_speed_high,
            config.dt,
        )
        self._rhs = rhs
        rk4 = load_rk4() if compiled else None
        self._rk4 = None if rk4 is None else rk4.bind(rhs_constants(
            self._eff, config.load_transfer, config.blend_speed_low, config.blend_speed_high, config.dt))
        self._queue: deque[tuple[float, float, float]] = deque()
        self._active = (0.0, 0.0)
        self._steer_queue: deque[tuple[float, float]] = deque()
        self._steer_active = 0.0
        self._rng = np.random.default_rng(config.seed)
        self._t = 0.0
        self._x = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._s_hint: float | None = None
        self._seg = 0
        self._index = (
            TrackIndex(track, self._eff.length, self._eff.width) if track is not None else None
        )
        self._travel = 0.0
        ev = self._eff
        self._tan_steer_l = math.tan(ev.steer_max) / ev.wheelbase
        self._a_lat = ev.a_lat_max
        if track is not None:
            self.reset_on_track()
        else:
            self.reset(0.0, 0.0, 0.0)

    # ------------------------------------------------------------ properties
    @property
    def state(self) -> CarState:
        """The current state."""
        return CarState(self._t, *self._x)

    @property
    def compiled(self) -> bool:
        """Whether the sub-steps run compiled (:mod:`vpbo.sim.compiled`)."""
        return self._rk4 is not None

    @property
    def vehicle(self) -> VehicleParams:
        """The nominal vehicle parameters."""
        return self._vehicle

    @property
    def effective_vehicle(self) -> VehicleParams:
        """The simulated vehicle after the model-mismatch factors (see
        :func:`scaled_vehicle`)."""
        return self._eff

    @property
    def track(self) -> Track | None:
        """The track, or ``None``."""
        return self._track

    @property
    def config(self) -> SimConfig:
        """The simulator settings."""
        return self._config

    @property
    def substep(self) -> float:
        """Largest sub-step actually used [s]: ``config.dt`` unless the tyre
        dynamics need a smaller one for RK4 stability."""
        return self._substep

    @property
    def track_s(self) -> float | None:
        """Arc length of the CG's projection at the last track check [m], in
        ``[0, track.length)``; ``None`` without a track."""
        return self._s_hint

    # ------------------------------------------------------------ resets
    def reset(self, x: float, y: float, psi: float, v: float = 0.0) -> CarState:
        """Place the car and clear the actuators, the command queue and time.

        Parameters
        ----------
        x, y
            CG position [m].
        psi
            Yaw [rad].
        v
            Initial forward speed [m/s], ``>= 0``; the speed servo holds it
            until the first command takes effect.

        Returns
        -------
        CarState
            The new state, at ``t = 0``.
        """
        vals = [float(x), float(y), float(psi), float(v)]
        if not all(math.isfinite(a) for a in vals):
            raise ConfigError(f"reset pose must be finite, got x={x}, y={y}, psi={psi}, v={v}")
        if vals[3] < 0.0:
            raise ConfigError(f"reset speed must be >= 0, got {v}")
        self._x = (vals[0], vals[1], vals[2], vals[3], 0.0, 0.0, 0.0)
        self._t = 0.0
        self._queue.clear()
        self._active = clip_command(self._eff, vals[3], 0.0)
        self._steer_queue.clear()
        self._steer_active = 0.0
        self._rng = np.random.default_rng(self._config.seed)
        self._travel = 0.0
        self._s_hint = None
        if self._track is not None and self._index is not None:
            s, _ = self._track.project(np.array([vals[0], vals[1]]))
            self._s_hint = float(s)
            self._seg = self._index.index_of(self._s_hint)
        return self.state

    def reset_on_track(self, s: float = 0.0, d: float = 0.0, v: float = 0.0) -> CarState:
        """Place the car on the track, heading along the centerline tangent.

        Parameters
        ----------
        s
            Arc length along the centerline [m] (wrapped).
        d
            Lateral offset of the CG, positive to the left [m].
        v
            Initial forward speed [m/s].
        """
        if self._track is None:
            raise ConfigError("reset_on_track needs a simulator with a track")
        if not (math.isfinite(s) and math.isfinite(d)):
            raise ConfigError(f"reset position must be finite, got s={s}, d={d}")
        c = self._track.centerline
        p = np.asarray(c.position(s), dtype=float).reshape(2)
        n = np.asarray(c.normal(s), dtype=float).reshape(2)
        psi = float(np.asarray(c.heading(s)).reshape(()))
        return self.reset(float(p[0] + d * n[0]), float(p[1] + d * n[1]), psi, v)

    # ------------------------------------------------------------ stepping
    def step(self, command: Command, duration: float) -> StepResult:
        """Integrate for ``duration`` seconds holding ``command``.

        Parameters
        ----------
        command
            Commanded speed [m/s] (clipped to ``[0, v_max]``) and steering
            angle [rad] (clipped to ``+-steer_max``), issued now and applied
            after the configured latency.
        duration
            Length of the step [s], split into ``ceil(duration / substep)``
            equal RK4 sub-steps.

        Returns
        -------
        StepResult
            The state at the end of the step, or at the first event (the
            integration stops there).

        Raises
        ------
        ConfigError
            For a non-finite command or a non-positive duration.
        """
        v_raw, d_raw = float(command.v), float(command.delta)
        if not (math.isfinite(v_raw) and math.isfinite(d_raw)):
            raise ConfigError(f"command must be finite, got v={command.v}, delta={command.delta}")
        duration = float(duration)
        if not (math.isfinite(duration) and duration > 0.0):
            raise ConfigError(f"step duration must be positive and finite, got {duration}")
        cfg = self._config
        n = max(1, math.ceil(duration / self._substep - 1e-9))
        h = duration / n
        hh = 0.5 * h
        h6 = h / 6.0
        t0 = self._t
        queue = self._queue
        cmd = clip_command(self._eff, v_raw, d_raw)
        if cfg.latency > 0.0:
            queue.append((t0 + cfg.latency, cmd[0], cmd[1]))
        else:
            queue.clear()
            self._active = cmd
        vc, dc = self._active
        steer_delay = self._eff.steer_delay
        steer_queue = self._steer_queue
        if steer_delay > 0.0:
            steer_queue.append((t0 + cfg.latency + steer_delay, cmd[1]))
        bang_bang = self._eff.steer_servo == "bang_bang"
        rhs, rk4 = self._rhs, self._rk4
        isfinite = math.isfinite
        steer_max = self._eff.steer_max
        spin_check = cfg.spin_min_speed * cfg.spin_min_speed
        slip_max, yaw_factor = cfg.spin_slip_angle, cfg.spin_yaw_factor
        tan_steer_l, a_lat, atan2 = self._tan_steer_l, self._a_lat, math.atan2
        check_track = cfg.check_track and self._track is not None
        check_dist = cfg.track_check_distance
        eps = 1e-3 * h
        x, y, psi, vx, vy, r, d = self._x
        travel = self._travel
        for i in range(n):
            t = t0 + i * h
            while queue and queue[0][0] <= t + eps:
                _, vc, dc = queue.popleft()
            ds = dc
            if steer_delay > 0.0:
                while steer_queue and steer_queue[0][0] <= t + eps:
                    self._steer_active = steer_queue.popleft()[1]
                ds = self._steer_active
            if bang_bang:
                # The gym's servo: full rate towards the command for the whole sub-step.
                gap = ds - d
                ds = d if abs(gap) <= BANG_BANG_DEADBAND else d + (1e6 if gap > 0.0 else -1e6)
            if rk4 is not None:
                nx, ny, npsi, nvx, nvy, nr, nd = rk4((x, y, psi, vx, vy, r, d, vc, ds, h))
            else:
                a1, b1, c1, d1, e1, f1, g1 = rhs(psi, vx, vy, r, d, vc, ds)
                a2, b2, c2, d2, e2, f2, g2 = rhs(
                    psi + hh * c1, vx + hh * d1, vy + hh * e1, r + hh * f1, d + hh * g1, vc, ds
                )
                a3, b3, c3, d3, e3, f3, g3 = rhs(
                    psi + hh * c2, vx + hh * d2, vy + hh * e2, r + hh * f2, d + hh * g2, vc, ds
                )
                a4, b4, c4, d4, e4, f4, g4 = rhs(
                    psi + h * c3, vx + h * d3, vy + h * e3, r + h * f3, d + h * g3, vc, ds
                )
                nx = x + h6 * (a1 + 2.0 * (a2 + a3) + a4)
                ny = y + h6 * (b1 + 2.0 * (b2 + b3) + b4)
                npsi = psi + h6 * (c1 + 2.0 * (c2 + c3) + c4)
                nvx = vx + h6 * (d1 + 2.0 * (d2 + d3) + d4)
                nvy = vy + h6 * (e1 + 2.0 * (e2 + e3) + e4)
                nr = r + h6 * (f1 + 2.0 * (f2 + f3) + f4)
                nd = d + h6 * (g1 + 2.0 * (g2 + g3) + g4)
            t_end = t0 + (i + 1) * h if i < n - 1 else t0 + duration
            if not (
                isfinite(nx) and isfinite(ny) and isfinite(npsi) and isfinite(nvx)
                and isfinite(nvy) and isfinite(nr) and isfinite(nd)
            ):
                self._store(t, (x, y, psi, vx, vy, r, d), vc, dc, travel)
                new = (nx, ny, npsi, nvx, nvy, nr, nd)
                bad = [nm for nm, val in zip(STATE_NAMES, new, strict=True) if not isfinite(val)]
                ev = SimEvent(t_end, "non_finite", f"state became non-finite ({', '.join(bad)}) "
                              f"at t={t_end:.3f} s; the state reported is the last finite one")
                return StepResult(self.state, ev)
            if nd > steer_max:
                nd = steer_max
            elif nd < -steer_max:
                nd = -steer_max
            x, y, psi, vx, vy, r, d = nx, ny, npsi, nvx, nvy, nr, nd
            sp2 = vx * vx + vy * vy
            if sp2 > spin_check:
                # _spin_reason's tests inline; it is called for the message once one fails.
                speed = math.sqrt(sp2)
                r_path = min(speed * tan_steer_l, a_lat / speed)
                if abs(atan2(vy, vx)) > slip_max or abs(r) > yaw_factor * r_path:
                    why = self._spin_reason(vx, vy, r, speed) or "spin"
                    self._store(t_end, (x, y, psi, vx, vy, r, d), vc, dc, 0.0)
                    return StepResult(self.state, SimEvent(t_end, "spin", why))
            if check_track:
                travel += math.sqrt(sp2) * h
                if travel >= check_dist or i == n - 1:
                    travel = 0.0
                    msg = self._off_track_reason(x, y, psi)
                    if msg is not None:
                        self._store(t_end, (x, y, psi, vx, vy, r, d), vc, dc, 0.0)
                        return StepResult(
                            self.state, SimEvent(t_end, "off_track", f"{msg} at t={t_end:.3f} s")
                        )
        self._store(t0 + duration, (x, y, psi, vx, vy, r, d), vc, dc, travel)
        return StepResult(self.state, None)

    def _store(
        self, t: float, x: tuple[float, ...], vc: float, dc: float, travel: float
    ) -> None:
        self._t = t
        self._x = x  # type: ignore[assignment]
        self._active = (vc, dc)
        self._travel = travel

    def _spin_reason(self, vx: float, vy: float, r: float, speed: float) -> str | None:
        cfg = self._config
        slip = math.atan2(vy, vx)
        if abs(slip) > cfg.spin_slip_angle:
            return (
                f"spin: body slip {slip:+.2f} rad exceeds {cfg.spin_slip_angle:.2f} rad "
                f"at {speed:.2f} m/s"
            )
        r_path = min(speed * self._tan_steer_l, self._a_lat / speed)
        if abs(r) > cfg.spin_yaw_factor * r_path:
            return (
                f"spin: yaw rate {r:+.2f} rad/s exceeds {cfg.spin_yaw_factor:g} x the "
                f"{r_path:.2f} rad/s the path allows at {speed:.2f} m/s"
            )
        return None

    def _off_track_reason(self, x: float, y: float, psi: float) -> str | None:
        track, index = self._track, self._index
        assert track is not None and index is not None
        seg, s, d = index.locate(x, y, self._seg)
        self._seg = seg
        self._s_hint = s
        if index.surely_inside(seg, d, psi):
            return None
        vp = self._eff
        if track.footprint_inside(x, y, psi, vp.length, vp.width, s_hint=s):
            return None
        return f"off track: footprint left the track at s={s:.2f} m (CG offset d={d:+.2f} m)"

    # ------------------------------------------------------------ sensing
    def observe(self) -> Observation:
        """What the controller measures now.

        Returns
        -------
        Observation
            The current state, with seeded Gaussian noise on ``x, y, psi,
            vx, vy`` when the config asks for it.
        """
        t, (x, y, psi, vx, vy, r, d) = self._t, self._x
        cfg = self._config
        if cfg.noise_pos > 0.0 or cfg.noise_yaw > 0.0 or cfg.noise_speed > 0.0:
            z = self._rng.standard_normal(5)
            x += cfg.noise_pos * float(z[0])
            y += cfg.noise_pos * float(z[1])
            psi += cfg.noise_yaw * float(z[2])
            vx += cfg.noise_speed * float(z[3])
            vy += cfg.noise_speed * float(z[4])
        return Observation(t=t, x=x, y=y, psi=psi, vx=vx, vy=vy, yaw_rate=r, delta=d)
