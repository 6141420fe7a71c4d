"""Solvers for the stage-structured OCP of a given horizon.

:class:`QpSolver` linearises the stage functions around a guess (one call of
the compiled stage function mapped over the horizon), assembles the
structured QP with precomputed index maps and solves it with HPIPM. One QP
per call is the real-time iteration (RTI); repeated until the step is
below tolerance it is a full SQP solve. :class:`IpoptSolver` solves the same
OCP as one NLP with plain IPOPT, without code generation (the reference).

Both share :meth:`solve`: ``x0 (nx,)``, a guess ``X (nx, N+1)``,
``U (nu, N)``, per-stage parameters ``P (np, N+1)`` and global ``q (nq,)``.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import casadi as ca
import numpy as np

from vpbo.planner.codegen import DirectQpWarning, StageFunctions
from vpbo.planner.hpipm import HPIPM_SETTINGS, DirectQp, HpipmSettings, QpBackend, stage_order
from vpbo.planner.ocp import build_nlp
from vpbo.planner.qp_casadi import CasadiQp
from vpbo.planner.spec import QP_INTERFACES


@dataclass(frozen=True)
class SolveResult:
    """Outcome of one solve.

    Attributes
    ----------
    X
        Planned states, shape (nx, N+1).
    U
        Planned inputs, shape (nu, N).
    cost
        Objective value of the plan [-].
    success
        True when the solution is finite and satisfies the dynamics.
    status
        Solver status text.
    iterations
        QP or NLP iterations used.
    solve_time
        Wall time [s].
    times
        Wall time [s] of the compiled parts (see :attr:`~vpbo.planner.hpipm.QpLoopResult.times`):
        stage functions, QP set-up, HPIPM, solution read-out; NaN where not timed.
    """

    X: np.ndarray
    U: np.ndarray
    cost: float
    success: bool
    status: str
    iterations: int
    solve_time: float
    times: tuple[float, float, float, float] = (math.nan, math.nan, math.nan, math.nan)


class QpSolver:
    """Structured Gauss-Newton SQP / RTI solver for horizon ``N`` (HPIPM).

    With ``interface="direct"`` and a library that holds the direct QP loop
    (``funcs.direct_qp``), the linearisation, the QP assembly and HPIPM run
    in compiled C (:class:`~vpbo.planner.hpipm.DirectQp`), one call per
    solve. Otherwise (``"casadi"``, or uncompiled stage functions) a QP is
    assembled by a CasADi MX function and solved through CasADi's HPIPM
    ``conic`` interface. Both solve the same QP with the same HPIPM settings.

    Parameters
    ----------
    funcs
        Stage functions (compiled or not).
    horizon
        Number of stages N.
    bounds_u
        ``(lower (nu,), upper (nu,))`` input bounds.
    max_iter
        QPs per call: 1 is RTI.
    tol
        Step tolerance (max-norm) that ends the SQP loop early.
    max_violation
        Largest violation of the QP's constraints accepted as a solution.
    interface
        One of :data:`~vpbo.planner.spec.QP_INTERFACES`; ``"direct"`` falls back to ``"casadi"``
        when the library has no direct loop (see :attr:`interface`).
    hpipm
        HPIPM's settings.
    """

    def __init__(
        self,
        funcs: StageFunctions,
        horizon: int,
        bounds_u: tuple[np.ndarray, np.ndarray],
        max_iter: int = 1,
        tol: float = 1e-6,
        max_violation: float = 1e-3,
        interface: str = "direct",
        hpipm: HpipmSettings = HPIPM_SETTINGS,
    ) -> None:
        if interface not in QP_INTERFACES:
            raise ValueError(f"interface must be one of {', '.join(QP_INTERFACES)}, not {interface!r}")
        self.layout = funcs.layout
        self.horizon = int(horizon)
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.max_violation = float(max_violation)
        backend: QpBackend | None = None
        if interface == "direct" and funcs.direct_qp and funcs.path is not None:
            try:
                backend = DirectQp(funcs.path, funcs.layout, self.horizon, bounds_u, hpipm)
            except (OSError, RuntimeError) as exc:
                warnings.warn(f"{exc}; the planner uses CasADi's HPIPM interface, which is slower",
                              DirectQpWarning, stacklevel=2)
        if backend is not None:
            self.interface = "direct"
        else:
            backend = CasadiQp(funcs, self.horizon, bounds_u, hpipm)
            self.interface = "casadi"
        self.backend: QpBackend = backend
        """The QP loop in use (:class:`~vpbo.planner.hpipm.DirectQp` or :class:`~vpbo.planner.qp_casadi.CasadiQp`)."""

    def solve(
        self, x0: np.ndarray, X: np.ndarray, U: np.ndarray, P: np.ndarray, q: np.ndarray
    ) -> SolveResult:
        """Solve from the guess ``(X, U)``; see the module docstring for shapes."""
        t0 = time.perf_counter()
        out = self.backend.solve(x0, X, U, P, q, self.max_iter, self.tol)
        X, U, cost, viol, iters = out.X, out.U, out.cost, out.violation, out.qps
        finite = bool(np.all(np.isfinite(X)) and np.all(np.isfinite(U)) and np.isfinite(cost))
        success = finite and viol < self.max_violation
        if success:
            status = "ok"
        elif not finite:
            status = "non-finite solution"
        else:
            status = f"constraint violation {viol:.2e}"
        return SolveResult(X, U, cost, success, status, iters, time.perf_counter() - t0, out.times)


class IpoptSolver:
    """The same OCP solved by plain IPOPT on the SX NLP (no code generation).

    Parameters
    ----------
    formulation, friction_aware, horizon
        Problem structure.
    bounds_u
        ``(lower (nu,), upper (nu,))`` input bounds.
    tol
        IPOPT tolerance.
    model
        The prediction model (:data:`~vpbo.planner.ocp.MODELS`).
    regularization
        Where the regularisation acts (:data:`~vpbo.planner.ocp.REGULARIZATIONS`).
    """

    def __init__(
        self,
        formulation: str,
        friction_aware: bool,
        horizon: int,
        bounds_u: tuple[np.ndarray, np.ndarray],
        tol: float = 1e-8,
        model: str = "kinematic",
        regularization: str = "step",
    ) -> None:
        nlp, lay = build_nlp(formulation, friction_aware, horizon, model, regularization)
        self.layout = lay
        self.horizon = N = horizon
        self._g_bounds = ca.Function("g_bounds", [nlp["p"]], [nlp["lbg"], nlp["ubg"]])
        self._solver = ca.nlpsol(
            "vpbo_ipopt", "ipopt", {"x": nlp["x"], "p": nlp["p"], "f": nlp["f"], "g": nlp["g"]},
            {"print_time": False, "ipopt": {"print_level": 0, "tol": tol, "max_iter": 500,
                                             "sb": "yes"}},
        )
        nx, nu = lay.nx, lay.nu
        self.nv = N * (nx + nu) + nx
        self._x_sel, self._u_sel = stage_order(nx, nu, N)
        self._lbu, self._ubu = (np.asarray(b, dtype=float) for b in bounds_u)

    def solve(
        self, x0: np.ndarray, X: np.ndarray, U: np.ndarray, P: np.ndarray, q: np.ndarray
    ) -> SolveResult:
        """Solve the NLP from the guess ``(X, U)``."""
        t0 = time.perf_counter()
        lay, N = self.layout, self.horizon
        nx, nu = lay.nx, lay.nu
        p = np.concatenate([x0, P.ravel(order="F"), q])
        lbg, ubg = (np.asarray(v).ravel() for v in self._g_bounds(p))
        w0 = np.empty(self.nv)
        w0[self._x_sel] = X.ravel(order="F")
        w0[self._u_sel] = U.ravel(order="F")
        w0[:nx] = x0
        lbx = np.full(self.nv, -np.inf)
        ubx = np.full(self.nv, np.inf)
        lbx[:nx] = ubx[:nx] = x0
        lbx[self._u_sel] = np.tile(self._lbu, N)
        ubx[self._u_sel] = np.tile(self._ubu, N)
        sol = self._solver(x0=w0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = self._solver.stats()
        w = np.asarray(sol["x"]).ravel()
        Xn = w[self._x_sel].reshape(nx, N + 1, order="F")
        Un = w[self._u_sel].reshape(nu, N, order="F")
        success = bool(stats.get("success", False)) and bool(np.all(np.isfinite(w)))
        return SolveResult(Xn, Un, float(sol["f"]), success, str(stats.get("return_status", "?")),
                           int(stats.get("iter_count", 0)), time.perf_counter() - t0)
