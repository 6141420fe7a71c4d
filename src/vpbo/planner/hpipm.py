"""The direct HPIPM QP loop of ``ocp_qp.c``, called through :mod:`ctypes`.

The compiled planner library (see :mod:`vpbo.planner.codegen`) holds, next to
the stage functions, a C loop that evaluates them over the horizon, loads
the OCP-structured QP into HPIPM's own data structures and solves it, with
the guess as HPIPM's primal warm start. One RTI tick is therefore one call
into C, without CasADi's sparse-matrix QP interface in between.

HPIPM settings are those of :data:`HPIPM_SETTINGS`, the same as the
CasADi-interface path in :class:`vpbo.planner.solver.QpSolver`.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from vpbo.planner.ocp import StageLayout

HPIPM_MODES: tuple[str, ...] = ("speed_abs", "speed", "balance", "robust")
"""HPIPM's modes, in the order of its ``enum hpipm_mode``."""


@dataclass(frozen=True)
class HpipmSettings:
    """HPIPM's interior-point settings.

    Attributes
    ----------
    mode
        One of :data:`HPIPM_MODES`.
    iter_max
        Interior-point iterations per QP.
    tol_stat, tol_eq, tol_ineq, tol_comp
        Tolerances on the stationarity, equality, inequality and
        complementarity residuals [-]. In ``"speed_abs"`` mode HPIPM stops
        on the (mean) complementarity alone and ignores the other three;
        the other modes use all four.
    """

    mode: str = "speed_abs"
    iter_max: int = 30
    tol_stat: float = 1e-5
    tol_eq: float = 1e-6
    tol_ineq: float = 1e-6
    tol_comp: float = 1e-5


HPIPM_SETTINGS = HpipmSettings()
"""The settings both QP paths use."""


@dataclass(frozen=True)
class QpLoopResult:
    """Outcome of a QP backend's ``solve`` (:class:`DirectQp`, :class:`~vpbo.planner.qp_casadi.CasadiQp`).

    Attributes
    ----------
    X, U
        Solution of the last QP, shapes (nx, N+1) and (nu, N).
    cost
        Model cost of the last QP at its solution [-].
    step
        Max-norm of the last QP's step.
    violation
        Largest violation of the last QP's constraints.
    qps
        QPs solved.
    status
        HPIPM's status of the last QP (0 success, 1 iteration limit,
        2 minimum step, 3 NaN, 4 inconsistent equalities; -1 not reported).
    ipm_iterations
        Interior-point iterations over all QPs (-1 where the backend does not report them).
    times
        Wall time [s] of the compiled parts over all QPs: the stage functions with their
        Jacobians, the QP set-up (offsets, bounds, loading into HPIPM), HPIPM's solve, and
        reading and measuring the solution; NaN where the backend does not time them.
    """

    X: np.ndarray
    U: np.ndarray
    cost: float
    step: float
    violation: float
    qps: int
    status: int
    ipm_iterations: int
    times: tuple[float, float, float, float] = (math.nan, math.nan, math.nan, math.nan)


class QpBackend(Protocol):
    """A QP loop for one horizon: :class:`DirectQp` (compiled C) or :class:`~vpbo.planner.qp_casadi.CasadiQp`."""

    def solve(
        self, x0: np.ndarray, X: np.ndarray, U: np.ndarray, P: np.ndarray, q: np.ndarray,
        max_iter: int = 1, tol: float = 0.0,
    ) -> QpLoopResult:
        """Up to ``max_iter`` Gauss-Newton QPs from the guess ``(X, U)``."""
        ...


def stage_order(nx: int, nu: int, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the states (nx*(N+1),) and inputs (nu*N,) in ``w = [x_0, u_0, ..., x_N]``."""
    k_x = np.arange(horizon + 1)[:, None] * (nx + nu)
    k_u = np.arange(horizon)[:, None] * (nx + nu) + nx
    return (k_x + np.arange(nx)).ravel(), (k_u + np.arange(nu)).ravel()


_PTR = ctypes.c_void_p  # arrays are passed as addresses of contiguous float64 buffers


class DirectQp:
    """The direct QP loop of a compiled planner library, for one horizon.

    One object owns one HPIPM workspace and its input buffers: use it from
    one thread at a time (the C call releases the GIL), and build one per
    process rather than pickling it.

    Parameters
    ----------
    library
        Path of the compiled library (``StageFunctions.path`` with
        ``direct_qp`` true).
    layout
        Sizes of the stage functions compiled into it.
    horizon
        Number of stages N.
    bounds_u
        ``(lower (nu,), upper (nu,))`` input bounds (infinite entries allowed).
    settings
        HPIPM's settings.
    """

    def __init__(
        self,
        library: Path,
        layout: StageLayout,
        horizon: int,
        bounds_u: tuple[np.ndarray, np.ndarray],
        settings: HpipmSettings = HPIPM_SETTINGS,
    ) -> None:
        lib = ctypes.CDLL(str(library))
        self._new = lib.vpbo_qp_new
        self._new.restype = ctypes.c_void_p
        self._new.argtypes = [ctypes.c_int, _PTR, _PTR, ctypes.c_int, ctypes.c_int,
                              ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_double]
        self._free = lib.vpbo_qp_free
        self._free.restype = None
        self._free.argtypes = [ctypes.c_void_p]
        self._solve = lib.vpbo_qp_solve
        self._solve.restype = ctypes.c_int
        self._solve.argtypes = [ctypes.c_void_p, _PTR, _PTR, _PTR, _PTR,
                                _PTR, ctypes.c_int, ctypes.c_double, _PTR]
        self.layout = layout
        self.horizon = N = int(horizon)
        lbu, ubu = (np.ascontiguousarray(b, dtype=float) for b in bounds_u)
        if lbu.shape != (layout.nu,) or ubu.shape != (layout.nu,):
            raise ValueError(f"input bounds must have shape ({layout.nu},)")
        handle = self._new(N, lbu.ctypes.data, ubu.ctypes.data, HPIPM_MODES.index(settings.mode),
                           settings.iter_max, settings.tol_stat, settings.tol_eq, settings.tol_ineq,
                           settings.tol_comp)
        if not handle:
            raise RuntimeError(
                f"{library}: the direct HPIPM QP loop could not be set up (the HPIPM loaded at run time "
                "does not match the headers it was compiled against, or memory is short)"
            )
        self._handle = handle
        # Row-major (stage, entry) buffers are the C side's column-major (entry, stage).
        self._x0 = np.empty(layout.nx)
        self._X = np.empty((N + 1, layout.nx))
        self._U = np.empty((N, layout.nu))
        self._P = np.empty((N + 1, layout.np_stage))
        self._q = np.empty(layout.nq)
        self._info = np.empty(10)
        self._ptrs = tuple(a.ctypes.data for a in (self._x0, self._X, self._U, self._P, self._q))
        self._info_ptr = self._info.ctypes.data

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
        self._x0[:] = x0
        self._X[:] = X.T
        self._U[:] = U.T
        self._P[:] = P.T
        self._q[:] = q
        self._solve(self._handle, *self._ptrs, int(max_iter), float(tol), self._info_ptr)
        info = self._info
        return QpLoopResult(self._X.T.copy(), self._U.T.copy(), float(info[0]), float(info[1]),
                            float(info[2]), int(info[3]), int(info[4]), int(info[5]),
                            (float(info[6]), float(info[7]), float(info[8]), float(info[9])))

    def __del__(self) -> None:
        handle = getattr(self, "_handle", None)
        if handle:
            self._free(handle)
            self._handle = None
