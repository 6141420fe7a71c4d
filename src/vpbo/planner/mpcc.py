"""The runtime planner: a :class:`~vpbo.control.Controller` around the OCP.

Per control tick the planner

1. projects the measured rear-axle position onto its reference line (local
   search around the previous arc length; ``s`` stays unwrapped across laps),
2. shifts the previous plan by the control period (not by one stage) as the
   warm start, or builds a cold guess along the reference,
3. evaluates the per-stage references (point, tangent, RVP speed, corridor)
   at the guess's arc lengths,
4. solves (one RTI QP by default) and applies the first input.

A failed solve never raises, and a plan that is not finite is never applied,
whatever the solver reports: the planner applies the shifted previous plan,
counts the fallback, and after ``max_failures`` consecutive failures commands
a braking speed.
"""

from __future__ import annotations

import bisect
import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from vpbo.control import Command, ControlOutput, Observation, TrackedCar
from vpbo.geometry import ClosedCurve
from vpbo.geometry.angles import wrap_angle
from vpbo.planner import dynamics, kinematic
from vpbo.planner.braking import brake_table, speed_drops
from vpbo.planner.codegen import StageFunctions, load_stage_functions
from vpbo.planner.footprint import foot_points, footprint_room
from vpbo.planner.ocp import GLOBAL, STAGE
from vpbo.planner.opponents import OpponentRows
from vpbo.planner.solver import IpoptSolver, QpSolver, SolveResult
from vpbo.planner.spec import PlannerSpec
from vpbo.planner.theta import Theta
from vpbo.raceline import Raceline
from vpbo.vehicle import VehicleParams


@dataclass(frozen=True)
class PlannerStats:
    """Counters of one run of a planner.

    Attributes
    ----------
    ticks
        Number of calls of :meth:`MpccPlanner.step`.
    failures
        Solves that failed (and were replaced by the fallback).
    max_consecutive_failures
        Longest streak of failed solves.
    brakes
        Ticks on which the braking command was applied.
    """

    ticks: int
    failures: int
    max_consecutive_failures: int
    brakes: int


def local_projection(curve: ClosedCurve, point: np.ndarray, s_guess: float, window: float = 2.5) -> float:
    """Arc length of the foot point of ``point`` near ``s_guess``.

    Parameters
    ----------
    curve
        The reference line.
    point
        Position (2,) [m].
    s_guess
        Unwrapped arc length close to the answer [m].
    window
        Half width of the search around ``s_guess`` [m] (see :meth:`~vpbo.geometry.ClosedCurve.locate`).

    Returns
    -------
    The unwrapped arc length [m], on the same lap as ``s_guess``.
    """
    s, _ = curve.locate(float(point[0]), float(point[1]), float(s_guess), window)
    return s


_REG = 1e-6
"""Weight of the regularisation (of the QP step, or of the absolute states, :attr:`PlannerSpec.regularization`)."""

_FAR = 1e3
"""Bound [m] that leaves a constraint row inactive."""

_MATH = kinematic.Trig(math.cos, math.sin, math.tan)

_REF = STAGE.span("ref_x", "ref_y")
_TAN = STAGE.span("tan_x", "tan_y")

_MIN_LATERAL_SHARE = 0.3
"""Share of the lateral grip a stage keeps however hard the previous plan accelerated there [-]."""

_MIN_BRAKE_SHARE = 0.5
"""Share of the braking grip a stage keeps however hard the previous plan turned there [-]."""

PROFILE_PARTS: tuple[str, ...] = ("projection", "warm_start", "references", "stage_functions", "qp_setup",
                                   "hpipm", "qp_readout", "solver_python", "logging")
"""The parts of a tick that :attr:`MpccPlanner.profile` times, in their order within the tick."""


class MpccPlanner:
    """VPMPCC or MPCC planner on a reference line.

    Parameters
    ----------
    reference
        The reference line with its speed profile and corridor: the
        minimum-curvature raceline for VPMPCC, the centerline for MPCC.
    theta
        The nine tunable parameters.
    spec
        Formulation and fixed settings.
    funcs, predictor
        Stage functions from :func:`~vpbo.planner.codegen.load_stage_functions` (see :func:`build_planner`,
        which loads them), and an already built :func:`~vpbo.planner.dynamics.predictor` (``None``: a new one).
    """

    def __init__(self, reference: Raceline, theta: Theta, spec: PlannerSpec, funcs: StageFunctions,
                 predictor: ca.Function | None = None) -> None:
        if funcs.layout.formulation != spec.shape.formulation or (
            funcs.layout.friction_aware != spec.shape.friction_aware
        ) or funcs.layout.model != spec.shape.model or funcs.layout.regularization != spec.shape.regularization:
            raise ValueError("stage functions do not match the planner spec")
        self.reference = reference
        self.spec = spec
        self.funcs = funcs
        self.name: str = spec.shape.formulation
        lay = funcs.layout
        self._lay = lay
        inf = np.inf
        zeros, infs = [0.0] * lay.n_slack, [inf] * lay.n_slack
        if lay.vp:
            self._lbu = np.array([0.0, -spec.car.steer_max, 0.0, *zeros])
            self._ubu = np.array([spec.car.v_max, spec.car.steer_max, spec.car.v_max, *infs])
        else:
            self._lbu = np.array([0.0, -spec.car.steer_max, *zeros])
            self._ubu = np.array([spec.car.v_max, spec.car.steer_max, *infs])
        curve = spec.steering.understeer_curve
        self._understeer_table = ([a for a, _ in curve], [o for _, o in curve])
        a_arr, o_arr = (np.array(col, dtype=float) for col in self._understeer_table)
        self._understeer_slopes = (a_arr, np.diff(o_arr) / np.diff(a_arr))
        self._predict = (predictor if predictor is not None else dynamics.predictor()) if lay.dynamic else None
        self._solver: QpSolver | IpoptSolver | None = None
        self._shift_cache: dict[int, tuple[np.ndarray, ...]] = {}
        self._p_cache: dict[int, np.ndarray] = {}
        tables = (np.asarray(t, dtype=float) for t in (reference.v, reference.d_left, reference.d_right))
        self._ref_tables = (np.append(reference.curve.s, reference.curve.length), *(np.append(a, a[0]) for a in tables))
        self._plan: tuple[np.ndarray, np.ndarray] | None = None
        self._brake_table = brake_table(spec.car.brake_curve) if spec.car.brake_curve else None
        self.opponents = OpponentRows(reference, spec.car, spec.prediction.t_s)
        self.theta = theta
        self.set_theta(theta)
        self.reset(None)

    # ------------------------------------------------------------------ set-up
    @property
    def horizon(self) -> int:
        """Prediction horizon N [stages]."""
        return self.theta.N_p

    def set_theta(self, theta: Theta) -> None:
        """Use new parameters; only a new horizon rebuilds the QP (no compilation)."""
        spec = self.spec
        if self._solver is None or theta.N_p != self._solver.horizon:
            bounds = (self._lbu, self._ubu)
            if spec.solver.scheme == "ipopt":
                self._solver = IpoptSolver(spec.shape.formulation, spec.shape.friction_aware, theta.N_p, bounds,
                                           model=spec.shape.model, regularization=spec.shape.regularization)
            else:
                max_iter = 1 if spec.solver.scheme == "rti" else spec.solver.sqp_max_iter
                self._solver = QpSolver(self.funcs, theta.N_p, bounds, max_iter, spec.solver.sqp_tol,
                                        interface=spec.solver.qp_interface)
            self._plan = None
        self.theta = theta
        q_norm = spec.cost.v_delta_max if spec.cost.vp_normalization == "printed" else spec.cost.v_delta_max**2
        values = {
            "q_v": theta.q_v / q_norm if self._lay.vp else 0.0,
            "gamma": theta.gamma, "q_con": theta.q_con, "q_lag": theta.q_lag,
            "q_dv": theta.q_dv, "q_ddelta": theta.q_ddelta, "q_dvp": theta.q_dvp,
            "t_s": spec.prediction.t_s, "wheelbase": spec.car.wheelbase, "v_max": spec.car.v_max,
            "e_con_max": spec.cost.e_con_max, "e_lag_max": spec.cost.e_lag_max, "a_y_max": spec.car.a_y_max,
            "slack_lin": spec.cost.slack_linear, "slack_quad": spec.cost.slack_quadratic,
            "dsteer_max": spec.car.steer_rate_max * spec.prediction.t_s,
            "dv_up": spec.car.accel_max * spec.prediction.t_s, "dv_down": spec.car.brake_max * spec.prediction.t_s,
            "reg": _REG,
            "slip_gain": spec.prediction.slip_gain, "bound_lin": spec.cost.boundary_weight,
        }
        self._q = np.concatenate([GLOBAL.pack(values), np.asarray(spec.prediction.vehicle_dynamics, dtype=float)])

    def reset(self, obs: Observation | None) -> None:
        """Forget the warm start, the arc-length history and the counters."""
        self._plan = None
        self._s: float | None = None
        self._phi: float | None = None
        self._u_last: np.ndarray | None = None
        self._ticks = 0
        self._failures = 0
        self._streak = 0
        self._max_streak = 0
        self._brakes = 0
        self._prof = np.zeros(len(PROFILE_PARTS))
        self._prof_ticks = 0
        self.opponents.reset()
        if obs is not None:
            self._locate(obs)

    @property
    def stats(self) -> PlannerStats:
        """Counters since the last :meth:`reset`."""
        return PlannerStats(self._ticks, self._failures, self._max_streak, self._brakes)

    @property
    def profile(self) -> dict[str, float]:
        """Mean wall time per tick of each part of :data:`PROFILE_PARTS` since the last :meth:`reset` [ms].

        ``time.perf_counter`` around the Python parts, the compiled loop's clock around its own
        (NaN with a backend that does not time them); ``solver_python`` is the rest of the solve.
        """
        n = max(self._prof_ticks, 1)
        return {name: float(t) * 1e3 / n for name, t in zip(PROFILE_PARTS, self._prof)}

    # ---------------------------------------------------------------- geometry
    def _locate(self, obs: Observation) -> np.ndarray:
        """Initial state x0 (nx,) from an observation; updates s and φ history."""
        spec, curve = self.spec, self.reference.curve
        pred = spec.prediction
        c, sn = math.cos(obs.psi), math.sin(obs.psi)
        px, py, psi = obs.x - spec.car.rear_to_cg * c, obs.y - spec.car.rear_to_cg * sn, obs.psi
        v = max(obs.vx, 0.0)
        body = np.array([px, py, psi, obs.vx, obs.vy, obs.yaw_rate, obs.delta])
        if self._predict is not None:
            if spec.prediction.delay_compensation > 0.0 and self._u_last is not None:
                # the dynamic model over the commands in flight: pose, velocities and steering alike
                body = np.asarray(self._predict(body, float(self._u_last[0]), float(self._u_last[1]),
                                                pred.vehicle_dynamics, pred.delay_compensation)).ravel()
            px, py, psi = float(body[0]), float(body[1]), float(body[2])
        elif spec.prediction.delay_compensation > 0.0 and self._u_last is not None:
            n_sub = max(1, int(math.ceil(spec.prediction.delay_compensation / 0.01)))
            h = spec.prediction.delay_compensation / n_sub
            delta = self._kinematic_steer(v, obs.delta)
            target = float(self._u_last[1])
            alpha = h / max(spec.prediction.steer_time_constant, h)
            slip_gain, wheelbase = spec.prediction.slip_gain, spec.car.wheelbase
            for _ in range(n_sub):
                delta += alpha * (target - delta)
                course = psi - slip_gain * v * v * math.tan(delta) / wheelbase
                px, py, psi = kinematic.euler_step(px, py, psi, v, delta, h, wheelbase, _MATH, course)
        p = np.array([px, py])
        length = curve.length
        if self._s is None:
            s_w, _ = curve.project(p)
            s = float(s_w)
        else:
            s = local_projection(curve, p, self._s + max(obs.vx, 0.0) * spec.prediction.control_period)
            if not abs(s - self._s) < 0.25 * length:
                s_w, _ = curve.project(p)
                s = self._s + (float(s_w) - float(curve.wrap(self._s)) + 0.5 * length) % length - 0.5 * length
        phi = psi if self._phi is None else self._phi + wrap_angle(psi - self._phi)
        self._s, self._phi = s, phi
        if self._u_last is None:
            v0 = max(obs.vx, 0.0)
            self._u_last = np.array([v0, obs.delta, v0][: self._lay.n_in])
        u_prev = self._u_last.copy()
        if spec.prediction.speed_from_measurement:
            u_prev[0] = max(obs.vx, 0.0)
        if self._lay.dynamic:
            return np.concatenate([[p[0], p[1], phi, s], u_prev, body[3:]])
        return np.concatenate([[p[0], p[1], phi, s], u_prev])

    def _cold_guess(self, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lay, spec, N = self._lay, self.spec, self.horizon
        ref = self.reference
        v = max(float(x0[4]), 1.0)
        X = np.zeros((lay.nx, N + 1))
        U = np.zeros((lay.nu, N))
        s = float(x0[3])
        for k in range(N + 1):
            X[3, k] = s
            if k < N:
                v = min(max(v, 0.5 * float(ref.speed(s))), float(ref.speed(s)) + 1.0)
                U[0, k] = v
                if lay.vp:
                    U[2, k] = v
                s += spec.prediction.t_s * v
        sk = X[3]
        X[0:2] = ref.curve.position(sk).T
        heading = np.unwrap(ref.curve.heading(sk))
        X[2] = heading + 2 * np.pi * np.round((x0[2] - heading[0]) / (2 * np.pi))
        kappa = ref.curve.curvature(sk)
        U[1] = np.clip(np.arctan(spec.car.wheelbase * kappa[:N]), -spec.car.steer_max, spec.car.steer_max)
        X[4:4 + lay.n_in, 1:] = U[: lay.n_in]
        if lay.dynamic:
            base = 4 + lay.n_in
            X[base, 1:] = U[0]
            X[base + 2, :N] = U[0] * np.tan(U[1]) / spec.car.wheelbase
            X[base + 2, N] = X[base + 2, N - 1]
            X[base + 3, 1:] = U[1]
        X[:, 0] = x0
        return X, U

    def _shift_weights(self, N: int) -> tuple[np.ndarray, ...]:
        """Indices and weights of :meth:`_shifted` for horizon ``N`` (computed once per horizon)."""
        cached = self._shift_cache.get(N)
        if cached is None:
            k = np.arange(N + 1) + self.spec.prediction.control_period / self.spec.prediction.t_s
            idx = np.minimum(np.floor(k).astype(int), N - 1)
            frac = k - idx
            ku = np.minimum(idx[:N], N - 1)
            cached = (idx, idx + 1, 1 - frac, frac, ku, ku + 1, 1 - frac[:N], frac[:N])
            self._shift_cache[N] = cached
        return cached

    def _shifted(self, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The plan moved forward by one control period (fractional stages)."""
        idx, idx1, w0, w1, ku, ku1, wu0, wu1 = self._shift_weights(U.shape[1])
        X_ext = np.concatenate([X, X[:, -1:] + (X[:, -1:] - X[:, -2:-1])], axis=1)
        Xs = X_ext[:, idx] * w0 + X_ext[:, idx1] * w1
        U_ext = np.concatenate([U, U[:, -1:]], axis=1)
        Us = U_ext[:, ku] * wu0 + U_ext[:, ku1] * wu1
        return Xs, Us

    def _steer_gain_sq(self, U: np.ndarray, out: np.ndarray) -> None:
        """Squared gain d(command)/d(planned steering) at each stage of a plan, into ``out`` (N+1,) [-]."""
        spec = self.spec
        if not spec.steering.command_change_penalty:
            out[:] = 1.0
            return
        n = U.shape[1]
        k = U[0] * U[0] / spec.car.wheelbase
        t = np.tan(U[1])
        slope: np.ndarray | float = spec.steering.understeer_gradient
        if spec.steering.understeer_curve:
            a_tab, slope_tab = self._understeer_slopes
            a_y = np.abs(k * t)
            i = np.clip(np.searchsorted(a_tab, a_y, side="right") - 1, 0, len(slope_tab) - 1)
            slope = np.where(a_y >= a_tab[-1], 0.0, slope_tab[i])
        gain = 1.0 + slope * k * (1.0 + t * t)
        np.multiply(gain, gain, out=out[:n])
        out[n] = out[n - 1]

    def _stage_template(self, n: int) -> np.ndarray:
        """The per-stage parameters (np, n) that do not change from tick to tick (the rest NaN)."""
        P = self._p_cache.get(n)
        if P is None:
            spec = self.spec
            P = np.full((self._lay.np_stage, n), np.nan)
            P[STAGE.du_scale] = 1.0
            if not spec.cost.penalize_first_change:
                P[STAGE.du_scale, 0] = 0.0
            if spec.cost.boundary_weight <= 0.0:
                P[STAGE.bound_lo], P[STAGE.bound_hi] = -_FAR, _FAR
            if spec.car.grip != "ellipse":
                P[STAGE.ay_lim], P[STAGE.dv_lo] = _FAR, _FAR
            if not spec.steering.command_change_penalty:
                P[STAGE.dsteer_scale] = 1.0
            P.flags.writeable = False
            self._p_cache[n] = P
        return P

    def _stage_params(self, s_bar: np.ndarray, U: np.ndarray, v_start: float,
                      psi: np.ndarray | None = None) -> np.ndarray:
        """Per-stage parameters (np, N+1) at the arc lengths ``s_bar`` (N+1,) [m] and headings ``psi``
        (N+1,) [rad] of the guess (``psi`` for :func:`~vpbo.planner.footprint.footprint_room`)."""
        spec, theta = self.spec, self.theta
        P = self._stage_template(s_bar.size).copy()
        pos, tan = self.reference.curve.frame(s_bar)
        P[_REF], P[_TAN], P[STAGE.ref_s] = pos.T, tan.T, s_bar
        nodes, v_tab, left_tab, right_tab = self._ref_tables
        w = self.reference.curve.wrap(s_bar)
        P[STAGE.v_rvp] = np.interp(w, nodes, v_tab)
        d_left, d_right = np.interp(w, nodes, left_tab), np.interp(w, nodes, right_tab)
        half = 0.5 * spec.car.car_width
        factor = theta.xi if spec.cost.corridor_mode == "scale" else 1.0 - theta.xi
        P[STAGE.corr_lo] = -factor * np.maximum(d_right - half, 0.02)
        P[STAGE.corr_hi] = factor * np.maximum(d_left - half, 0.02)
        if spec.steering.command_change_penalty:
            self._steer_gain_sq(U, P[STAGE.dsteer_scale])
        if spec.cost.boundary_weight > 0.0:
            clear = half + spec.cost.boundary_margin
            if spec.cost.boundary_footprint and psi is not None:
                d_left, d_right = footprint_room(spec.car, s_bar, tan, psi, self.reference.curve.wrap,
                                                 (nodes, left_tab, right_tab))
                clear = spec.cost.boundary_margin
            P[STAGE.bound_lo] = -np.maximum(d_right - clear, 0.0)
            P[STAGE.bound_hi] = np.maximum(d_left - clear, 0.0)
        if spec.car.grip == "ellipse":
            self._grip_limits(U, v_start, P[STAGE.ay_lim], P[STAGE.dv_lo])
        if self._brake_table is not None:
            np.minimum(P[STAGE.dv_lo], speed_drops(self._brake_table, U[0], spec.prediction.t_s), out=P[STAGE.dv_lo])
        return P

    def _grip_limits(self, U: np.ndarray, v_start: float, ay_lim: np.ndarray, dv_lo: np.ndarray) -> None:
        """Per-stage lateral-acceleration limit [m/s^2] and largest speed decrease [m/s], into (N+1,) each.

        Sequential convexification of the friction ellipse: each stage's lateral limit is what the
        ellipse leaves beside the previous plan's longitudinal acceleration there, each axle's grip
        scaled by its load under that acceleration (braking unloads the rear axle), and its braking
        limit what the ellipse leaves beside the previous plan's lateral acceleration (never below
        :data:`_MIN_BRAKE_SHARE` of the braking grip); the last stage repeats the one before.
        Only for the ``"ellipse"`` grip model (without it the limits are :data:`_FAR`).
        ``v_start`` is the speed before stage 0 [m/s] (the previous-speed state of x0).
        """
        car, pred = self.spec.car, self.spec.prediction
        n, v = U.shape[1], U[0]
        a_x = np.empty(n)
        a_x[0] = v[0] - v_start
        np.subtract(v[1:], v[:-1], out=a_x[1:])
        a_x /= pred.t_s
        a_y = v * v * np.tan(U[1]) / car.wheelbase
        use_x = np.minimum((a_x / car.a_x_max) ** 2, 1.0 - _MIN_LATERAL_SHARE**2)
        load = np.minimum(1.0 + np.minimum(a_x, 0.0) * pred.load_transfer_front,
                          1.0 - np.maximum(a_x, 0.0) * pred.load_transfer_rear)
        ay_lim[:n] = car.a_y_max * np.sqrt(1.0 - use_x) * np.clip(load, _MIN_LATERAL_SHARE, 1.0)
        use_y = np.minimum((a_y / car.a_y_max) ** 2, 1.0 - _MIN_BRAKE_SHARE**2)
        dv_lo[:n] = pred.t_s * car.a_x_max * np.sqrt(1.0 - use_y)
        ay_lim[n], dv_lo[n] = ay_lim[n - 1], dv_lo[n - 1]

    def _understeer(self, a_y: float) -> float:
        """Steady-state steering beyond the kinematic angle at ``a_y`` [m/s^2], in rad."""
        spec = self.spec
        if not spec.steering.understeer_curve:
            return spec.steering.understeer_gradient * a_y
        a_tab, o_tab = self._understeer_table
        x = abs(a_y)
        i = bisect.bisect_right(a_tab, x) - 1
        if i >= len(a_tab) - 1:
            return math.copysign(o_tab[-1], a_y)
        w = (x - a_tab[i]) / (a_tab[i + 1] - a_tab[i])
        return math.copysign(o_tab[i] + w * (o_tab[i + 1] - o_tab[i]), a_y)

    def _steer_command(self, v: float, delta: float, a_x: float = 0.0) -> float:
        """Kinematic steering plus the steady-state understeer correction [rad].

        With ``spec.steering.load_aware_steering`` the correction is scaled by the car's understeer
        gradient at the longitudinal acceleration ``a_x`` [m/s^2] over its value at rest:
        braking loads the front axle and unloads the rear, so the car needs less steering
        beyond the kinematic angle (it can oversteer), and accelerating needs more.
        """
        spec = self.spec
        a_y = v * v * math.tan(delta) / spec.car.wheelbase
        offset = self._understeer(a_y)
        if spec.steering.load_aware_steering and spec.steering.understeer_gradient > 0.0:
            k_f = spec.steering.understeer_gradient + spec.steering.slip_gain_rear
            rho_f = max(1.0 - a_x * spec.prediction.load_transfer_rear, 0.2)
            rho_r = max(1.0 + a_x * spec.prediction.load_transfer_front, 0.2)
            factor = (k_f / rho_f - spec.steering.slip_gain_rear / rho_r) / spec.steering.understeer_gradient
            offset *= min(max(factor, 0.0), 2.0)
        return float(np.clip(delta + offset, -spec.car.steer_max, spec.car.steer_max))

    def _kinematic_steer(self, v: float, delta: float) -> float:
        """The kinematic angle whose :meth:`_steer_command` is the road-wheel angle ``delta`` [rad]."""
        spec = self.spec
        k = v * v / spec.car.wheelbase
        if not spec.steering.understeer_curve:
            return delta / (1.0 + spec.steering.understeer_gradient * k)
        # kin + offset(k tan kin) rises with kin: bisection between 0 and delta.
        lo, hi = (0.0, delta) if delta >= 0.0 else (delta, 0.0)
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            if mid + self._understeer(k * math.tan(mid)) > delta:
                hi = mid
            else:
                lo = mid
        return 0.5 * (lo + hi)

    # -------------------------------------------------------------------- tick
    def plan(self, obs: Observation) -> tuple[SolveResult, np.ndarray]:
        """Solve once for ``obs`` without applying anything (for tests and benchmarks).

        Returns the solve result and the initial state x0 (nx,).
        """
        clock = time.perf_counter
        t0 = clock()
        x0 = self._locate(obs)
        t1 = clock()
        if self._plan is None or self._plan[1].shape[1] != self.horizon:
            X, U = self._cold_guess(x0)
        else:
            X, U = self._shifted(*self._plan)
            X[2] += 2 * np.pi * np.round((x0[2] - X[2, 0]) / (2 * np.pi))
        X[:, 0] = x0
        t2 = clock()
        s_ref = foot_points(self.reference.curve, X[0:2], X[3]) if self.spec.cost.reference_at_position else X[3]
        P = self._stage_params(s_ref, U, float(x0[4]), X[2])
        P = self.opponents.apply(P, x0, X)
        assert self._solver is not None
        t3 = clock()
        result = self._solver.solve(x0, X, U, P, self._q)
        t4 = clock()
        compiled = result.times
        self._prof[:] += (t1 - t0, t2 - t1, t3 - t2, *compiled, (t4 - t3) - sum(c for c in compiled if c == c), 0.0)
        self._prof_ticks += 1
        return result, x0

    def step(self, obs: Observation) -> ControlOutput:
        """Return the command for ``obs`` (never raises on a failed solve)."""
        t0 = time.perf_counter()
        self._ticks += 1
        spec, n_in = self.spec, self._lay.n_in
        try:
            result, x0 = self.plan(obs)
            ok = result.success
            status = result.status
            if ok and not (np.isfinite(result.X).all() and np.isfinite(result.U).all()):
                # a solver that reports success with a non-finite plan: never apply it
                ok, status = False, f"non-finite solution (reported {result.status!r})"
        except (RuntimeError, ValueError, FloatingPointError) as exc:
            result, ok, status = None, False, f"solver error: {exc}"
        t_solved = time.perf_counter()
        if ok and result is not None:
            self._streak = 0
            self._plan = (result.X, result.U)
            u = result.U[:, 0]
            a_x = (float(u[0]) - float(x0[4])) / spec.prediction.t_s
            command = Command(float(u[0]), self._steer_command(float(u[0]), float(u[1]), a_x))
            self._u_last = np.asarray(u[:n_in], dtype=float)
            cost, fallback = result.cost, False
            X = result.X
        else:
            self._failures += 1
            self._streak += 1
            self._max_streak = max(self._max_streak, self._streak)
            fallback, cost = True, float("nan")
            if self._plan is not None:
                Xs, Us = self._shifted(*self._plan)
                self._plan = (Xs, Us)
                u = Us[:, 0]
                X = Xs
            else:
                u = np.array([max(obs.vx, 0.0), obs.delta, max(obs.vx, 0.0)][:n_in] + [0.0] * self._lay.n_slack)
                X = np.zeros((self._lay.nx, 1))
            v_cmd, delta = float(u[0]), float(u[1])
            if self._streak >= spec.failure.max_failures:
                self._brakes += 1
                v_cmd = spec.failure.brake_speed_factor * max(obs.vx, 0.0)
            command = Command(v_cmd, self._steer_command(v_cmd, delta))
            self._u_last = np.array([v_cmd, delta, v_cmd][:n_in])
        plan_xy = tuple(map(tuple, X[0:2].T.tolist()))
        out = ControlOutput(
            command=command, solve_time=time.perf_counter() - t0, cost=float(cost),
            status=status, fallback=fallback, s=float(self._s if self._s is not None else np.nan),
            plan_xy=plan_xy,
        )
        self._prof[8] += time.perf_counter() - t_solved
        return out

    def step_with_opponents(self, obs: Observation, opponents: tuple[TrackedCar, ...]) -> ControlOutput:
        """:meth:`step` with the ``opponents`` kept out of the plan (:class:`~vpbo.planner.opponents.OpponentRows`);
        with none within its range, exactly :meth:`step`."""
        if not self.opponents.begin(obs, opponents):
            return self.step(obs)
        out, u = self.step(obs), self._u_last
        if self._plan is not None and self.opponents.stalled(self._plan[0]):  # stuck behind a car: start cold
            self._plan = None
        out = self.opponents.end(out, None if u is None else (lambda v: self._steer_command(v, float(u[1]))))
        if u is not None and out.command.v < u[0]:
            u[0] = out.command.v  # the speed applied is the next plan's previous input
        return out


def build_planner(
    reference: Raceline,
    theta: Theta,
    spec: PlannerSpec | None = None,
    *,
    compile: bool = True,
    funcs: StageFunctions | None = None, predictor: ca.Function | None = None,
) -> MpccPlanner:
    """Load (compiling or fetching from the cache) the stage functions and build a planner.

    Parameters
    ----------
    reference
        Reference line (see :class:`MpccPlanner`).
    theta
        Planner parameters.
    spec
        Planner settings; default :meth:`PlannerSpec.for_vehicle` of the default car.
    compile
        Generate and compile C code (cached); False uses the CasADi functions directly.
    funcs, predictor
        Already loaded stage functions, and an already built pose prediction, to reuse.
    """
    if spec is None:
        spec = PlannerSpec.for_vehicle(VehicleParams())
    if funcs is None:
        shape = spec.shape
        funcs = load_stage_functions(shape.formulation, shape.friction_aware, compile=compile, model=shape.model,
                                     regularization=shape.regularization)
    return MpccPlanner(reference, theta, spec, funcs, predictor)
