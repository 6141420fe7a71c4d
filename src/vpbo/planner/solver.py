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

import time
import warnings
from dataclasses import dataclass

import casadi as ca
import numpy as np

from vpbo.planner.codegen import DirectQpWarning, StageFunctions
from vpbo.planner.hpipm import HPIPM_SETTINGS, DirectQp, HpipmSettings
from vpbo.planner.ocp import build_nlp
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
    """

    X: np.ndarray
    U: np.ndarray
    cost: float
    success: bool
    status: str
    iterations: int
    solve_time: float


def _stage_order(nx: int, nu: int, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the states (nx*(N+1),) and inputs (nu*N,) in ``w = [x_0, u_0, ..., x_N]``."""
    k_x = np.arange(horizon + 1)[:, None] * (nx + nu)
    k_u = np.arange(horizon)[:, None] * (nx + nu) + nx
    return (k_x + np.arange(nx)).ravel(), (k_u + np.arange(nu)).ravel()


def _id_matrix_to_sparsity(ids: np.ndarray) -> tuple[ca.Sparsity, np.ndarray]:
    dm = ca.sparsify(ca.DM(ids))
    order = np.asarray(dm.nonzeros(), dtype=np.int64) - 1
    return dm.sparsity(), order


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
        lay = funcs.layout
        self.layout = lay
        self.horizon = N = int(horizon)
        self.max_iter = int(max_iter)
        self.tol = float(tol)
        self.max_violation = float(max_violation)
        self._x_sel, self._u_sel = _stage_order(lay.nx, lay.nu, N)
        self._direct: DirectQp | None = None
        if interface == "direct" and funcs.direct_qp and funcs.path is not None:
            try:
                self._direct = DirectQp(funcs.path, lay, N, bounds_u, hpipm)
            except (OSError, RuntimeError) as exc:
                warnings.warn(f"{exc}; the planner uses CasADi's HPIPM interface, which is slower",
                              DirectQpWarning, stacklevel=2)
        if self._direct is not None:
            self.interface = "direct"
        else:
            self._build_casadi(funcs, bounds_u, hpipm)
            self.interface = "casadi"

    def _build_casadi(
        self, funcs: StageFunctions, bounds_u: tuple[np.ndarray, np.ndarray], hp: HpipmSettings
    ) -> None:
        """Build the QP assembly function, CasADi's HPIPM solver and the evaluation function."""
        lay, N = self.layout, self.horizon
        nx, nu, ng = lay.nx, lay.nu, lay.ng
        off = lay.offsets()
        off_t = lay.offsets(terminal=True)
        n_out = lay.n_out
        nv = N * (nx + nu) + nx
        na = N * (nx + ng)
        base_t = n_out * N
        neg1_id = base_t + lay.n_out_terminal
        zero_id = neg1_id + 1

        def xi(k: int) -> int:
            return k * (nx + nu)

        def ui(k: int) -> int:
            return k * (nx + nu) + nx

        def stage_vec(name: str, k: int) -> np.ndarray:
            start, r, c = off[name]
            return k * n_out + start + np.arange(r * c)

        def block_ids(name: str, k: int) -> np.ndarray:
            _, r, c = off[name]
            return stage_vec(name, k).reshape(r, c, order="F") + 1

        # Global H and A with entries = 1 + index into the source vector.
        H = np.zeros((nv, nv))
        A = np.zeros((na, nv))
        grad_idx = np.empty(nv, dtype=np.int64)
        res_idx = np.empty(na, dtype=np.int64)
        lo_idx = np.full(na, zero_id, dtype=np.int64)
        hi_idx = np.full(na, zero_id, dtype=np.int64)
        sel_rows: list[int] = []
        sel_cols: list[int] = []
        for k in range(N):
            Q, S, R = block_ids("Q", k), block_ids("S", k), block_ids("R", k)
            H[xi(k):xi(k) + nx, xi(k):xi(k) + nx] = Q
            H[ui(k):ui(k) + nu, xi(k):xi(k) + nx] = S
            H[xi(k):xi(k) + nx, ui(k):ui(k) + nu] = S.T
            H[ui(k):ui(k) + nu, ui(k):ui(k) + nu] = R
            r0 = k * (nx + ng)
            A[r0:r0 + nx, xi(k):xi(k) + nx] = block_ids("A", k)
            A[r0:r0 + nx, ui(k):ui(k) + nu] = block_ids("B", k)
            A[r0:r0 + nx, xi(k + 1):xi(k + 1) + nx] = np.eye(nx) * (neg1_id + 1)
            A[r0 + nx:r0 + nx + ng, xi(k):xi(k) + nx] = block_ids("C", k)
            A[r0 + nx:r0 + nx + ng, ui(k):ui(k) + nu] = block_ids("D", k)
            grad_idx[xi(k):xi(k) + nx] = stage_vec("gx", k)
            grad_idx[ui(k):ui(k) + nu] = stage_vec("gu", k)
            res_idx[r0:r0 + nx] = stage_vec("f", k)
            res_idx[r0 + nx:r0 + nx + ng] = stage_vec("h", k)
            lo_idx[r0 + nx:r0 + nx + ng] = stage_vec("lh", k)
            hi_idx[r0 + nx:r0 + nx + ng] = stage_vec("uh", k)
            sel_rows += list(range(r0, r0 + nx))
            sel_cols += list(range(xi(k + 1), xi(k + 1) + nx))
        start, r, _ = off_t["Q"]
        H[xi(N):, xi(N):] = (base_t + start + np.arange(r * r)).reshape(r, r, order="F") + 1
        grad_idx[xi(N):] = base_t + off_t["gx"][0] + np.arange(nx)
        l_idx = [k * n_out + off["l"][0] for k in range(N)] + [base_t + off_t["l"][0]]
        h_sp, h_idx = _id_matrix_to_sparsity(H)
        a_sp, a_idx = _id_matrix_to_sparsity(A)
        E = ca.DM(ca.Sparsity.triplet(na, nv, sel_rows, sel_cols), 1.0)

        opts = {
            "N": N, "nx": [nx] * (N + 1), "nu": [nu] * N + [0], "ng": [ng] * N + [0],
            "error_on_fail": False, "inf": 1e8,
            "hpipm": {"mode": hp.mode, "iter_max": hp.iter_max, "res_g_max": hp.tol_stat,
                      "res_b_max": hp.tol_eq, "res_d_max": hp.tol_ineq, "res_m_max": hp.tol_comp,
                      "warm_start": 1},
        }
        self._qp = ca.conic("vpbo_qp", "hpipm", {"h": h_sp, "a": a_sp}, opts)

        lbu, ubu = (np.asarray(b, dtype=float) for b in bounds_u)
        lbx_c = np.full(nv, -np.inf)
        ubx_c = np.full(nv, np.inf)
        lbx_c[self._u_sel] = np.tile(lbu, N)
        ubx_c[self._u_sel] = np.tile(ubu, N)

        x0s = ca.MX.sym("x0", nx)
        Xs = ca.MX.sym("X", nx, N + 1)
        Us = ca.MX.sym("U", nu, N)
        Ps = ca.MX.sym("P", lay.np_stage, N + 1)
        qs = ca.MX.sym("q", lay.nq)
        out = funcs.stage.map(N, "serial")(Xs[:, :N], Us, Ps[:, :N], qs)
        term = funcs.terminal(Xs[:, N], Ps[:, N], qs)
        src = ca.vertcat(ca.vec(out), term, -1.0, 0.0)
        Hm = ca.MX(h_sp, src[h_idx.tolist()])
        Am = ca.MX(a_sp, src[a_idx.tolist()])
        w_bar = ca.vertcat(x0s, ca.vec(ca.vertcat(Xs[:, :N], Us))[nx:], Xs[:, N])
        grad = src[grad_idx.tolist()]
        g = grad - ca.mtimes(Hm, w_bar)
        lin = ca.mtimes(Am, w_bar) - (src[res_idx.tolist()] - ca.mtimes(E, w_bar))
        lba = lin + src[lo_idx.tolist()]
        uba = lin + src[hi_idx.tolist()]
        lbx = ca.vertcat(x0s, lbx_c[nx:])
        ubx = ca.vertcat(x0s, ubx_c[nx:])
        # HPIPM cannot be embedded in an MX function (it crashes there), so a
        # QP is three calls: assembly, HPIPM, evaluation; data stays in DMs.
        self._prepare = ca.Function(
            "vpbo_qp_prepare", [x0s, Xs, Us, Ps, qs],
            [Hm, g, Am, lba, uba, lbx, ubx, w_bar, ca.sum1(src[l_idx]), grad],
        )
        w = ca.MX.sym("w", nv)
        wb = ca.MX.sym("w_bar", nv)
        Hp = ca.MX.sym("H", h_sp)
        Ap = ca.MX.sym("A", a_sp)
        gr = ca.MX.sym("grad", nv)
        l0 = ca.MX.sym("l0")
        lo_b, hi_b = ca.MX.sym("lba", na), ca.MX.sym("uba", na)
        lo_x, hi_x = ca.MX.sym("lbx", nv), ca.MX.sym("ubx", nv)
        dw = w - wb
        aw = ca.mtimes(Ap, w)
        viol = ca.mmax(ca.vertcat(lo_b - aw, aw - hi_b, ca.fmin(lo_x, 1e8) - w,
                                  w - ca.fmax(hi_x, -1e8), 0.0))
        self._evaluate = ca.Function(
            "vpbo_qp_evaluate", [w, wb, Hp, Ap, gr, l0, lo_b, hi_b, lo_x, hi_x],
            [l0 + ca.dot(gr, dw) + 0.5 * ca.bilin(Hp, dw, dw), ca.norm_inf(dw), viol],
        )
        names = list(self._qp.name_in())
        self._qp_slots = [names.index(n) for n in ("h", "g", "a", "lba", "uba", "lbx", "ubx", "x0")]
        self._qp_nargs = len(names)
        self._qp_x = self._qp.index_out("x")

    def _qp_step(
        self, x0: np.ndarray, X: np.ndarray, U: np.ndarray, P: np.ndarray, q: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float, float, float]:
        nx, nu, N = self.layout.nx, self.layout.nu, self.horizon
        H, g, A, lba, uba, lbx, ubx, w_bar, l0, grad = self._prepare(x0, X, U, P, q)
        args = [ca.DM()] * self._qp_nargs
        for slot, value in zip(self._qp_slots, (H, g, A, lba, uba, lbx, ubx, w_bar)):
            args[slot] = value
        w = self._qp.call(args)[self._qp_x]
        cost, step, viol = self._evaluate(w, w_bar, H, A, grad, l0, lba, uba, lbx, ubx)
        w = np.asarray(w).ravel()
        Xn = w[self._x_sel].reshape(nx, N + 1, order="F")
        Un = w[self._u_sel].reshape(nu, N, order="F")
        return Xn, Un, float(cost), float(step), float(viol)

    def solve(
        self, x0: np.ndarray, X: np.ndarray, U: np.ndarray, P: np.ndarray, q: np.ndarray
    ) -> SolveResult:
        """Solve from the guess ``(X, U)``; see the module docstring for shapes."""
        t0 = time.perf_counter()
        if self._direct is not None:  # copies the guess into its own buffers, x_0 = x0 there
            out = self._direct.solve(x0, X, U, P, q, self.max_iter, self.tol)
            X, U, cost, viol, iters = out.X, out.U, out.cost, out.violation, out.qps
        else:
            X = np.array(X, dtype=float)
            U = np.array(U, dtype=float)
            X[:, 0] = x0
            iters = 0
            cost = float("nan")
            viol = float("nan")
            for _ in range(self.max_iter):
                X, U, cost, step, viol = self._qp_step(x0, X, U, P, q)
                iters += 1
                if not np.isfinite(step) or step < self.tol:
                    break
        finite = bool(np.all(np.isfinite(X)) and np.all(np.isfinite(U)) and np.isfinite(cost))
        success = finite and viol < self.max_violation
        if success:
            status = "ok"
        elif not finite:
            status = "non-finite solution"
        else:
            status = f"constraint violation {viol:.2e}"
        return SolveResult(X, U, cost, success, status, iters, time.perf_counter() - t0)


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
    """

    def __init__(
        self,
        formulation: str,
        friction_aware: bool,
        horizon: int,
        bounds_u: tuple[np.ndarray, np.ndarray],
        tol: float = 1e-8,
    ) -> None:
        nlp, lay = build_nlp(formulation, friction_aware, horizon)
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
        self._x_sel, self._u_sel = _stage_order(nx, nu, N)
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
