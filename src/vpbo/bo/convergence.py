"""When a run converged: the last improvement of the best-so-far value."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["convergence_iteration"]


def convergence_iteration(y: Sequence[float] | np.ndarray) -> int:
    """The last (1-based) iteration at which the best-so-far value improved.

    Parameters
    ----------
    y
        Objective values in evaluation order, shape ``(n,)``; non-finite
        values never count as improvements.

    Returns
    -------
    The iteration of the last strict improvement of the running minimum
    (``1`` if the first value was never beaten), or ``0`` when no value is
    finite.
    """
    best = math.inf
    last = 0
    for i, v in enumerate(np.asarray(y, dtype=float).ravel(), start=1):
        if math.isfinite(v) and v < best:
            best = float(v)
            last = i
    return last

