"""Angles, and offsets along a closed curve: wrapping into one period."""

from __future__ import annotations

import math
from typing import cast, overload

import numpy as np
from numpy.typing import ArrayLike


@overload
def wrap_angle(a: float) -> float: ...


@overload
def wrap_angle(a: np.ndarray) -> np.ndarray: ...


def wrap_angle(a: float | ArrayLike) -> float | np.ndarray:
    """Angle wrapped into ``(-pi, pi]``.

    Parameters
    ----------
    a
        Angle [rad]: a Python or NumPy scalar, or an array of any shape.

    Returns
    -------
    float or numpy.ndarray
        ``pi - mod(pi - a, 2 pi)`` [rad], in ``(-pi, pi]``: a ``float`` for
        a scalar input, else an array of the shape of ``a``. Odd multiples
        of ``pi`` map to ``+pi``.
    """
    if isinstance(a, int | float):
        return math.pi - (math.pi - float(a)) % (2.0 * math.pi)
    return cast("float | np.ndarray", math.pi - np.mod(math.pi - np.asarray(a, dtype=float), 2.0 * math.pi))


def wrap_offset(ds: float, period: float) -> float:
    """An offset along a closed curve wrapped into ``[-period / 2, period / 2)``.

    Parameters
    ----------
    ds
        Difference of two arc lengths [m], any lap apart.
    period
        The curve's length [m], > 0.

    Returns
    -------
    float
        ``(ds + period / 2) mod period - period / 2`` [m]: the shorter way round, negative
        behind.
    """
    return (ds + 0.5 * period) % period - 0.5 * period
