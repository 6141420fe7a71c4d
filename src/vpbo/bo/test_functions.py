"""Standard global-optimization test functions with known minima, for checking the optimizer.

Used by the optimizer's tests and by ``benchmarks/bench_optimizer.py`` (regret on
Hartmann-6); the constants are those of Dixon & Szegő's test set.
"""

from __future__ import annotations

import math

import numpy as np

BRANIN_MIN = 0.397887
"""Global minimum of :func:`branin` on [-5, 10] x [0, 15] [-]."""

HARTMANN6_MIN = -3.32237
"""Global minimum of :func:`hartmann6` on [0, 1]^6 [-]."""

_H6_A = np.array(
    [
        [10.0, 3.0, 17.0, 3.5, 1.7, 8.0],
        [0.05, 10.0, 17.0, 0.1, 8.0, 14.0],
        [3.0, 3.5, 1.7, 10.0, 17.0, 8.0],
        [17.0, 8.0, 0.05, 10.0, 0.1, 14.0],
    ]
)
_H6_P = 1e-4 * np.array(
    [
        [1312, 1696, 5569, 124, 8283, 5886],
        [2329, 4135, 8307, 3736, 1004, 9991],
        [2348, 1451, 3522, 2883, 3047, 6650],
        [4047, 8828, 8732, 5743, 1091, 381],
    ]
)
_H6_ALPHA = np.array([1.0, 1.2, 3.0, 3.2])


def branin(x: np.ndarray) -> float:
    """Branin-Hoo function of ``x`` (2,); minimum :data:`BRANIN_MIN` at three points, e.g. (pi, 2.275)."""
    x1, x2 = float(x[0]), float(x[1])
    b = 5.1 / (4.0 * math.pi**2)
    c = 5.0 / math.pi
    t = 1.0 / (8.0 * math.pi)
    return (x2 - b * x1**2 + c * x1 - 6.0) ** 2 + 10.0 * (1.0 - t) * math.cos(x1) + 10.0


def hartmann6(x: np.ndarray) -> float:
    """Hartmann-6 function of ``x`` (6,) on [0, 1]^6; minimum :data:`HARTMANN6_MIN`."""
    x = np.asarray(x, dtype=float)
    return -float(_H6_ALPHA @ np.exp(-(_H6_A * (x - _H6_P) ** 2).sum(axis=1)))
