"""The VPMPCC / MPCC optimal control problem as stage functions.

The OCP of the paper's eq. (6) is separable by stage. With the previous
inputs carried in the state, every term of the cost and every constraint
involves one stage only, so the whole problem is described by two CasADi
functions that do not depend on the horizon:

``stage(x, u, p, q) -> out``
    for stages ``k = 0 .. N-1``: the Euler step of eq. (1), the cost and
    the path constraints, with their first derivatives and the (exact,
    constant) cost Hessian, packed into one column.
``terminal(x, p, q) -> out``
    the cost at the last state ``x_N`` with its derivatives.

States (VPMPCC) ``x = [p_x, p_y, φ, s, v⁻, δ⁻, v_p⁻]`` (rear-axle position
[m], yaw [rad], arc length [m], the inputs of the previous stage); inputs
``u = [v, δ, v_p, σ_c, σ_f, σ_b]`` (speed [m/s], steering [rad], projected
speed [m/s], slacks of the corridor, friction and track-boundary
constraints). MPCC drops ``v_p``
(``ṡ = v``).

Per-stage parameters ``p`` (:data:`STAGE_PARAMS`) carry the reference line
linearised at the previous plan's arc length; global parameters ``q``
(:data:`GLOBAL_PARAMS`) carry every weight, so a new θ never recompiles.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass
from typing import Literal

import casadi as ca

from vpbo._config import OneOf, check_value
from vpbo.errors import ParamsError
from vpbo.planner import dynamics, kinematic
from vpbo.planner.params import ParamTable

Regularization = Literal["step", "absolute"]
"""Where the regularisation acts (:data:`REGULARIZATIONS`)."""

REGULARIZATIONS: tuple[str, ...] = typing.get_args(Regularization)
"""What the regularisation of weight ``reg`` acts on: ``"step"``, the QP's step (``2 reg`` added to
the Hessian only, so the cost and its gradient, and the plan's optimum, stay as they are);
``"absolute"``, the absolute states and inputs (``reg (‖x‖² + ‖u‖²)`` added to every stage's cost,
which grows with the unwrapped arc length and heading over a race; planner version 0.1)."""

Model = Literal["kinematic", "dynamic"]
"""The prediction models (:data:`MODELS`)."""

MODELS: tuple[str, ...] = typing.get_args(Model)
"""Prediction models: the kinematic bicycle of eq. (1) or the dynamic single-track model of
:mod:`vpbo.planner.dynamics` (the ``dynamics`` addition)."""

STAGE_PARAMS: tuple[str, ...] = (
    "ref_x", "ref_y", "tan_x", "tan_y", "ref_s", "v_rvp", "corr_lo", "corr_hi", "du_scale",
    "dsteer_scale", "bound_lo", "bound_hi", "ay_lim", "dv_lo",
)
"""Per-stage parameters: reference point [m], unit tangent, its arc length [m],
RVP speed [m/s], corridor bounds on the contouring error [m], the factor
(0 or 1) on the input-change penalty of that stage, and the factor [-] on
its steering-change term (the squared gain from the planned steering angle
to the steering command sent to the car, 1 without a correction), and the
track-boundary bounds on the contouring error [m] (the room to each
boundary less half the car width and a margin), the stage's lateral
acceleration limit [m/s^2] and its largest speed decrease [m/s] (the
combined grip left by the previous plan's longitudinal and lateral
acceleration at that stage)."""

GLOBAL_PARAMS: tuple[str, ...] = (
    "q_v", "gamma", "q_con", "q_lag", "q_dv", "q_ddelta", "q_dvp",
    "t_s", "wheelbase", "v_max", "e_con_max", "e_lag_max", "a_y_max",
    "slack_lin", "slack_quad", "dsteer_max", "dv_up", "dv_down", "reg",
    "slip_gain", "bound_lin",
)
"""Global parameters: the weights of θ (``q_v`` already divided by its
normalisation), T_s [s], L [m], v_max [m/s], error normalisations [m],
lateral-acceleration limit [m/s^2], slack penalties, the largest steering
change per stage [rad], the largest speed increase and decrease per stage
[m/s], the weight of the Hessian regularisation (``reg``, of the QP step or
of the absolute states and inputs, see :data:`REGULARIZATIONS`), the
rear-axle slip gain [rad/(m/s^2)] of the prediction model and the
exact-penalty weight of the track-boundary slack."""

STAGE: ParamTable = ParamTable(STAGE_PARAMS)
"""Positions of :data:`STAGE_PARAMS` in the per-stage parameter vector ``p``."""

GLOBAL: ParamTable = ParamTable(GLOBAL_PARAMS)
"""Positions of :data:`GLOBAL_PARAMS` in the global parameter vector ``q``; with the dynamic model
the vehicle's :data:`~vpbo.planner.dynamics.DYNAMIC_PARAMS` follow them, from ``len(GLOBAL)`` on."""


_CASADI = kinematic.Trig(ca.cos, ca.sin, ca.tan)


@dataclass(frozen=True)
class StageLayout:
    """Sizes and packing of the stage functions' outputs.

    Attributes
    ----------
    formulation
        ``"vpmpcc"`` or ``"mpcc"``.
    friction_aware
        Whether the friction constraint rows exist.
    model
        ``"kinematic"`` or ``"dynamic"`` (:data:`MODELS`): the dynamic model appends
        ``[v_x, v_y, r, δ]`` to the state and :data:`vpbo.planner.dynamics.DYNAMIC_PARAMS`
        to the global parameters.
    regularization
        ``"step"`` or ``"absolute"`` (:data:`REGULARIZATIONS`): where the regularisation
        ``reg`` enters.
    nx, nu, ng
        Numbers of states, inputs and path-constraint rows per stage.
    n_out, n_out_terminal
        Lengths of the packed outputs of ``stage`` and ``terminal``.
    """

    formulation: str
    friction_aware: bool
    model: str = "kinematic"
    regularization: str = "step"

    def __post_init__(self) -> None:
        # the same rules, and the same messages, as PlannerSpec's Shape
        check_value(self.model, OneOf(MODELS), "model", error=ParamsError)
        check_value(self.regularization, OneOf(REGULARIZATIONS), "regularization", error=ParamsError)

    @property
    def dynamic(self) -> bool:
        """True for the dynamic single-track prediction model."""
        return self.model == "dynamic"

    @property
    def vp(self) -> bool:
        """True when v_p is an input (VPMPCC)."""
        return self.formulation == "vpmpcc"

    @property
    def n_in(self) -> int:
        """Number of chassis/progress inputs (3 for VPMPCC, 2 for MPCC)."""
        return 3 if self.vp else 2

    @property
    def nx(self) -> int:
        """Number of states: ``[p_x, p_y, φ, s]``, the previous inputs and, with the dynamic model,
        ``[v_x, v_y, r, δ]`` (kinematic: 7 for VPMPCC, 6 for MPCC; dynamic: 11, 10)."""
        return 4 + self.n_in + (4 if self.dynamic else 0)

    @property
    def n_slack(self) -> int:
        """Number of slack inputs ``σ_c, σ_f, σ_b`` (3)."""
        return 3

    @property
    def nu(self) -> int:
        """Number of inputs: the chassis/progress inputs and the slacks (6 for VPMPCC, 5 for MPCC)."""
        return self.n_in + self.n_slack

    @property
    def ng(self) -> int:
        """Number of path-constraint rows per stage: two corridor rows, the steering and speed
        changes, two track-boundary rows, and when friction aware two lateral-acceleration rows
        (6 or 8)."""
        return 6 + (2 if self.friction_aware else 0)

    @property
    def np_stage(self) -> int:
        """Number of per-stage parameters, ``len(STAGE_PARAMS)`` (14)."""
        return len(STAGE)

    @property
    def nq(self) -> int:
        """Number of global parameters: ``len(GLOBAL_PARAMS)`` (21), and with the dynamic model
        the vehicle's :data:`~vpbo.planner.dynamics.DYNAMIC_PARAMS` after them (46)."""
        return len(GLOBAL) + (len(dynamics.DYNAMIC) if self.dynamic else 0)

    def blocks(self) -> dict[str, tuple[int, int]]:
        """Shape of each packed block of ``stage``, in packing order (column-major)."""
        nx, nu, ng = self.nx, self.nu, self.ng
        return {
            "f": (nx, 1), "A": (nx, nx), "B": (nx, nu),
            "l": (1, 1), "gx": (nx, 1), "gu": (nu, 1),
            "Q": (nx, nx), "S": (nu, nx), "R": (nu, nu),
            "h": (ng, 1), "C": (ng, nx), "D": (ng, nu), "lh": (ng, 1), "uh": (ng, 1),
        }

    def terminal_blocks(self) -> dict[str, tuple[int, int]]:
        """Shape of each packed block of ``terminal``."""
        nx = self.nx
        return {"l": (1, 1), "gx": (nx, 1), "Q": (nx, nx)}

    def offsets(self, terminal: bool = False) -> dict[str, tuple[int, int, int]]:
        """``name -> (start, rows, cols)`` into the packed output column."""
        out: dict[str, tuple[int, int, int]] = {}
        pos = 0
        for name, (r, c) in (self.terminal_blocks() if terminal else self.blocks()).items():
            out[name] = (pos, r, c)
            pos += r * c
        return out

    @property
    def n_out(self) -> int:
        """Length of the packed output column of ``stage``: the sum of the sizes of :meth:`blocks`."""
        return sum(r * c for r, c in self.blocks().values())

    @property
    def n_out_terminal(self) -> int:
        """Length of the packed output column of ``terminal``, ``1 + nx + nx²``."""
        return sum(r * c for r, c in self.terminal_blocks().values())


def _errors(x: ca.SX, p: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Contouring and lag errors of eq. (2), the reference linearised at ``ref_s``."""
    ref = p[STAGE.span("ref_x", "ref_y")]
    tan = p[STAGE.span("tan_x", "tan_y")]
    nrm = ca.vertcat(-tan[1], tan[0])
    dp = x[0:2] - ref
    e_con = ca.dot(nrm, dp)
    e_lag = ca.dot(tan, dp) - (x[3] - p[STAGE.ref_s])
    return e_con, e_lag


def _state_cost(x: ca.SX, p: ca.SX, q: ca.SX) -> ca.SX:
    e_con, e_lag = _errors(x, p)
    return (q[GLOBAL.q_con] * (e_con / q[GLOBAL.e_con_max]) ** 2
            + q[GLOBAL.q_lag] * (e_lag / q[GLOBAL.e_lag_max]) ** 2)


def _stage(
    lay: StageLayout, x: ca.SX, u: ca.SX, p: ca.SX, q: ca.SX
) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
    """One stage of the OCP: ``(x_next, cost, h, lower, upper)``, the path constraints
    ``lower <= h <= upper``."""
    n_in = lay.n_in
    g = GLOBAL.split(q)
    q_v, gamma, t_s, wheelbase, v_max = g["q_v"], g["gamma"], g["t_s"], g["wheelbase"], g["v_max"]
    q_dv, q_dd, q_dvp = g["q_dv"], g["q_ddelta"], g["q_dvp"]
    slack_lin, slack_quad, bound_lin, reg = g["slack_lin"], g["slack_quad"], g["bound_lin"], g["reg"]
    dsteer_max, dv_up, dv_down = g["dsteer_max"], g["dv_up"], g["dv_down"]
    a_y_max, slip_gain = g["a_y_max"], g["slip_gain"]
    v, delta = u[0], u[1]
    # MPCC ties progress to the speed: the commanded one, or with the dynamic model the car's own,
    # which lags the command through the speed servo.
    vp = u[2] if lay.vp else (x[4 + n_in] if lay.dynamic else u[0])
    sig_c, sig_f, sig_b = u[n_in], u[n_in + 1], u[n_in + 2]
    if lay.dynamic:
        # The car's own dynamics: x[4 + n_in:] = [v_x, v_y, r, δ], the commands v, δ.
        d = q[len(GLOBAL):]
        body = ca.vertcat(x[0:3], x[4 + n_in:])
        nxt = dynamics.step(body, v, delta, d, t_s)
        a_y = body[3] * body[5]
        x_next = ca.vertcat(nxt[0:3], x[3] + t_s * vp, u[0:n_in], nxt[3:])
    else:
        # Eq. (1), with the rear-axle slip: the axle's velocity turns away from its heading by the
        # linear steady-state slip angle at the planned lateral acceleration (0 without it).
        a_y = kinematic.lateral_acceleration(v, delta, wheelbase, _CASADI)
        course = x[2] - slip_gain * a_y
        px, py, phi = kinematic.euler_step(x[0], x[1], x[2], v, delta, t_s, wheelbase, _CASADI, course)
        x_next = ca.vertcat(px, py, phi, x[3] + t_s * vp, u[0:n_in])
    du = u[0:n_in] - x[4:4 + n_in]
    dsteer_scale = p[STAGE.dsteer_scale]
    w_du = ca.vertcat(q_dv, q_dd * dsteer_scale, q_dvp) if lay.vp else ca.vertcat(q_dv, q_dd * dsteer_scale)
    cost = (
        _state_cost(x, p, q)
        - gamma * vp / v_max * t_s
        + p[STAGE.du_scale] * ca.sum1(w_du * du**2)
        + slack_lin * (sig_c + sig_f) + slack_quad * (sig_c**2 + sig_f**2 + sig_b**2)
        + bound_lin * sig_b
    )
    if lay.regularization == "absolute":
        cost = cost + reg * (ca.sumsqr(x) + ca.sumsqr(u))
    if lay.vp:
        cost = cost + q_v * (v - p[STAGE.v_rvp]) ** 2
    e_con, _ = _errors(x, p)
    rows: list[ca.SX] = [e_con + sig_c, e_con - sig_c, delta - x[5], v - x[4], e_con + sig_b, e_con - sig_b]
    lo: list[ca.SX | float] = [p[STAGE.corr_lo], -ca.inf, -dsteer_max, -ca.fmin(dv_down, p[STAGE.dv_lo]),
                               p[STAGE.bound_lo], -ca.inf]
    hi: list[ca.SX | float] = [ca.inf, p[STAGE.corr_hi], dsteer_max, dv_up, ca.inf, p[STAGE.bound_hi]]
    if lay.friction_aware:
        a_lim = ca.fmin(a_y_max, p[STAGE.ay_lim])
        rows += [a_y - sig_f, a_y + sig_f]
        lo += [-ca.inf, -a_lim]
        hi += [a_lim, ca.inf]
    return x_next, cost, ca.vertcat(*rows), ca.vertcat(*lo), ca.vertcat(*hi)


def _terminal_cost(lay: StageLayout, x: ca.SX, p: ca.SX, q: ca.SX) -> ca.SX:
    cost = _state_cost(x, p, q)
    if lay.regularization == "absolute":
        cost = cost + q[GLOBAL.reg] * ca.sumsqr(x)
    return cost


def build_stage_functions(
    formulation: str, friction_aware: bool, model: str = "kinematic", regularization: str = "step"
) -> tuple[ca.Function, ca.Function, StageLayout]:
    """Build the stage and terminal functions of the OCP.

    Parameters
    ----------
    formulation
        ``"vpmpcc"`` or ``"mpcc"``.
    friction_aware
        Include the soft lateral-acceleration limit.
    model
        The prediction model, one of :data:`MODELS`.
    regularization
        Where the regularisation acts, one of :data:`REGULARIZATIONS`.

    Returns
    -------
    stage
        ``stage(x (nx,), u (nu,), p (14,), q (nq,)) -> out (n_out,)``.
    terminal
        ``terminal(x (nx,), p (14,), q (nq,)) -> out (n_out_terminal,)``.
    layout
        Sizes and packing of the outputs.
    """
    lay = StageLayout(formulation, friction_aware, model, regularization)
    nx, nu = lay.nx, lay.nu
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    p = ca.SX.sym("p", lay.np_stage)
    q = ca.SX.sym("q", lay.nq)
    x_next, cost, h, lo, hi = _stage(lay, x, u, p, q)

    grad_x = ca.gradient(cost, x)
    grad_u = ca.gradient(cost, u)
    # The step regularisation acts on the QP's Hessian only: it damps increments and
    # leaves the cost and its gradient, and so the plan's optimum, unchanged.
    step = lay.regularization == "step"
    hess = ca.hessian(cost, ca.vertcat(x, u))[0]
    if step:
        hess = hess + 2.0 * q[GLOBAL.reg] * ca.SX.eye(nx + nu)
    packed = {
        "f": x_next, "A": ca.jacobian(x_next, x), "B": ca.jacobian(x_next, u),
        "l": cost, "gx": grad_x, "gu": grad_u,
        "Q": hess[0:nx, 0:nx], "S": hess[nx:, 0:nx], "R": hess[nx:, nx:],
        "h": h, "C": ca.jacobian(h, x), "D": ca.jacobian(h, u),
        "lh": lo, "uh": hi,
    }
    out = ca.vertcat(*[ca.vec(ca.densify(packed[k])) for k in lay.blocks()])
    stage = ca.Function("vpbo_stage", [x, u, p, q], [out], ["x", "u", "p", "q"], ["out"])

    cost_n = _terminal_cost(lay, x, p, q)
    hess_n = ca.hessian(cost_n, x)[0]
    if step:
        hess_n = hess_n + 2.0 * q[GLOBAL.reg] * ca.SX.eye(nx)
    out_n = ca.vertcat(cost_n, ca.gradient(cost_n, x), ca.vec(ca.densify(hess_n)))
    terminal = ca.Function("vpbo_terminal", [x, p, q], [out_n], ["x", "p", "q"], ["out"])
    return stage, terminal, lay


def build_nlp(
    formulation: str, friction_aware: bool, horizon: int, model: str = "kinematic",
    regularization: str = "step",
) -> tuple[dict[str, ca.SX], StageLayout]:
    """The same OCP as one NLP in stage order, for general NLP solvers.

    Variables ``w = [x_0, u_0, x_1, u_1, ..., x_N]``; parameters
    ``[x0 (nx), P (np*N+np), q (nq)]``. Constraints per stage: the dynamics
    gap, then the path constraints. Bounds of ``g`` are returned as SX
    expressions of the parameters.

    Returns
    -------
    A dict with keys ``x``, ``p``, ``f``, ``g``, ``lbg``, ``ubg`` and ``x0_sym`` (the ``x0``
    symbol, the first ``nx`` entries of ``p``), and the layout.
    """
    lay = StageLayout(formulation, friction_aware, model, regularization)
    nx, nu = lay.nx, lay.nu
    P = ca.SX.sym("P", lay.np_stage, horizon + 1)
    q = ca.SX.sym("q", lay.nq)
    x0 = ca.SX.sym("x0", nx)
    xs = [ca.SX.sym(f"x{k}", nx) for k in range(horizon + 1)]
    us = [ca.SX.sym(f"u{k}", nu) for k in range(horizon)]
    w: list[ca.SX] = []
    g: list[ca.SX] = []
    lbg: list[ca.SX] = []
    ubg: list[ca.SX] = []
    f = ca.SX(0.0)
    for k in range(horizon):
        x_next, cost, h, lo, hi = _stage(lay, xs[k], us[k], P[:, k], q)
        w += [xs[k], us[k]]
        f += cost
        g += [x_next - xs[k + 1], h]
        lbg += [ca.SX.zeros(nx), lo]
        ubg += [ca.SX.zeros(nx), hi]
    w.append(xs[horizon])
    f += _terminal_cost(lay, xs[horizon], P[:, horizon], q)
    nlp = {
        "x": ca.vertcat(*w), "p": ca.vertcat(x0, ca.vec(P), q), "f": f,
        "g": ca.vertcat(*g), "lbg": ca.vertcat(*lbg), "ubg": ca.vertcat(*ubg), "x0_sym": x0,
    }
    return nlp, lay
