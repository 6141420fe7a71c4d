"""The QP loop through CasADi's HPIPM ``conic`` interface.

The QP of one Gauss-Newton step is assembled by a CasADi MX function from the
stage functions mapped over the horizon, with precomputed index maps, and
solved through CasADi's HPIPM interface; a second function evaluates the
model cost, the step and the constraint violation. It solves the same QP as
the compiled loop of :class:`vpbo.planner.hpipm.DirectQp` and is the backend
when CasADi ships no HPIPM headers, when that loop does not build, or when
``PlannerSpec().replace(qp_interface="casadi")`` asks for it.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from vpbo.planner import hpipm_build
from vpbo.planner.codegen import StageFunctions
from vpbo.planner.hpipm import HPIPM_SETTINGS, HpipmSettings, QpLoopResult, stage_order


def _id_matrix_to_sparsity(ids: np.ndarray) -> tuple[ca.Sparsity, np.ndarray]:
    dm = ca.sparsify(ca.DM(ids))
    order = np.asarray(dm.nonzeros(), dtype=np.int64) - 1
    return dm.sparsity(), order


class CasadiQp:
    """The QP loop of one horizon through CasADi's HPIPM interface (see the module docstring).

    Parameters
    ----------
    funcs
        Stage functions (compiled or not).
    horizon
        Number of stages N.
    bounds_u
        ``(lower (nu,), upper (nu,))`` input bounds.
    settings
        HPIPM's settings.
    """

    def __init__(
        self,
        funcs: StageFunctions,
        horizon: int,
        bounds_u: tuple[np.ndarray, np.ndarray],
        settings: HpipmSettings = HPIPM_SETTINGS,
    ) -> None:
        hp = settings
        self.layout = lay = funcs.layout
        self.horizon = N = int(horizon)
        self._x_sel, self._u_sel = stage_order(lay.nx, lay.nu, N)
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
            ids: np.ndarray = stage_vec(name, k).reshape(r, c, order="F") + 1
            return ids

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

        opts: dict[str, Any] = {
            "N": N, "nx": [nx] * (N + 1), "nu": [nu] * N + [0], "ng": [ng] * N + [0],
            "error_on_fail": False, "inf": 1e8,
            "hpipm": {"mode": hp.mode, "iter_max": hp.iter_max, "res_g_max": hp.tol_stat,
                      "res_b_max": hp.tol_eq, "res_d_max": hp.tol_ineq, "res_m_max": hp.tol_comp,
                      "warm_start": 1},
        }
        hpipm_build.ensure_loadable(hpipm_build.casadi_dir())  # CasADi's plugin would bind to one already mapped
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
        w_dm = self._qp.call(args)[self._qp_x]
        cost, step, viol = self._evaluate(w_dm, w_bar, H, A, grad, l0, lba, uba, lbx, ubx)
        w = np.asarray(w_dm).ravel()
        Xn = w[self._x_sel].reshape(nx, N + 1, order="F")
        Un = w[self._u_sel].reshape(nu, N, order="F")
        return Xn, Un, float(cost), float(step), float(viol)

    def solve(
        self, x0: np.ndarray, X: np.ndarray, U: np.ndarray, P: np.ndarray, q: np.ndarray,
        max_iter: int = 1, tol: float = 0.0,
    ) -> QpLoopResult:
        """Up to ``max_iter`` QPs from the guess.

        Parameters
        ----------
        x0
            Initial state (nx,).
        X, U
            Guess, shapes (nx, N+1) and (nu, N).
        P
            Per-stage parameters (np, N+1).
        q
            Global parameters (nq,).
        max_iter
            QPs at most (1 is one real-time iteration).
        tol
            Stop when the step's max-norm falls below it.
        """
        X = np.array(X, dtype=float)
        U = np.array(U, dtype=float)
        X[:, 0] = x0
        iters = 0
        cost = step = viol = float("nan")
        for _ in range(max_iter):
            X, U, cost, step, viol = self._qp_step(x0, X, U, P, q)
            iters += 1
            if not np.isfinite(step) or step < tol:
                break
        return QpLoopResult(X, U, cost, step, viol, iters, -1, -1)
