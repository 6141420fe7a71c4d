"""Expected improvement for minimisation, in the numerically stable log form.

One implementation: ``log EI = log(std) + log h(z)`` with ``h(z) = phi(z) + z Phi(z)``
and ``z = (best - xi - mean) / std``. :func:`log_expected_improvement` evaluates it on
arrays (scoring candidates); :func:`log_expected_improvement_grad` evaluates it with its
gradient at one point from the posterior's mean, variance and their gradients (the
L-BFGS-B refinement). Both use the same :func:`_log_h`.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import erfcx, log_ndtr

__all__ = ["log_expected_improvement", "log_expected_improvement_grad"]

_LOG_2PI_HALF = 0.5 * math.log(2.0 * math.pi)
_LOG_PI_2_HALF = 0.5 * math.log(math.pi / 2.0)


def _log1mexp(a: np.ndarray) -> np.ndarray:
    """``log(1 - exp(a))`` for ``a < 0``, accurate over the whole range."""
    a = np.minimum(a, -1e-300)
    return np.asarray(np.where(a > -math.log(2.0), np.log(-np.expm1(a)), np.log1p(-np.exp(a))), dtype=float)


def _log_h(z: np.ndarray) -> np.ndarray:
    """``log(phi(z) + z * Phi(z))``, stable for all ``z``."""
    z = np.asarray(z, dtype=float)
    out = np.empty_like(z)
    hi = z > -1.0
    if np.any(hi):
        zh = z[hi]
        out[hi] = np.log(np.exp(-0.5 * zh * zh - _LOG_2PI_HALF) + zh * np.exp(log_ndtr(zh)))
    far = z < -1e8
    mid = ~hi & ~far
    if np.any(mid):
        zm = z[mid]
        t = np.log(erfcx(-zm / math.sqrt(2.0)) * np.abs(zm)) + _LOG_PI_2_HALF
        out[mid] = -0.5 * zm * zm - _LOG_2PI_HALF + _log1mexp(t)
    if np.any(far):
        zf = z[far]
        out[far] = -0.5 * zf * zf - _LOG_2PI_HALF - 2.0 * np.log(np.abs(zf))
    return out


def _dlog_h(z: np.ndarray, log_h: np.ndarray) -> np.ndarray:
    """Derivative of ``log h(z)``: ``Phi(z) / h(z)``."""
    return np.asarray(np.exp(log_ndtr(z) - log_h), dtype=float)


def log_expected_improvement(
    mean: np.ndarray, std: np.ndarray, best: float, xi: float = 0.0
) -> np.ndarray:
    """Logarithm of the expected improvement for minimisation.

    ``EI = E[max(best - xi - f, 0)]`` for ``f ~ N(mean, std^2)``, computed as
    ``log(std) + log(phi(z) + z Phi(z))`` with ``z = (best - xi - mean) / std``,
    accurate (no underflow to ``-inf``) for very negative ``z``.

    Parameters
    ----------
    mean, std
        Posterior mean and standard deviation, broadcastable shapes.
    best
        Incumbent value.
    xi
        Improvement jitter (same unit as ``mean``).

    Returns
    -------
    ``log EI``, the broadcast shape of ``mean`` and ``std``.
    """
    mean = np.asarray(mean, dtype=float)
    std = np.maximum(np.asarray(std, dtype=float), 1e-300)
    z = (best - xi - mean) / std
    return np.asarray(np.log(std) + _log_h(z), dtype=float)


def log_expected_improvement_grad(
    mean: float, var: float, dmean: np.ndarray, dvar: np.ndarray, best: float, xi: float = 0.0
) -> tuple[float, np.ndarray]:
    """Log expected improvement at one point, and its gradient.

    The value is that of :func:`log_expected_improvement` with ``std = sqrt(var)``
    (its ``log(std)`` taken by :func:`math.log`, which may differ from NumPy's in
    the last bit).

    Parameters
    ----------
    mean, var
        Posterior mean and variance (``var > 0``) at the point.
    dmean, dvar
        Their gradients with respect to the point, shape ``(d,)``.
    best
        Incumbent value.
    xi
        Improvement jitter (same unit as ``mean``).

    Returns
    -------
    ``(log EI, gradient)``, the gradient of shape ``(d,)``.
    """
    sd = math.sqrt(var)
    z = (best - xi - mean) / sd
    lh = float(_log_h(np.array([z]))[0])
    dlh = float(_dlog_h(np.array([z]), np.array([lh]))[0])
    dsd = 0.5 * dvar / sd
    dz = -dmean / sd - z * dsd / sd
    val = math.log(sd) + lh
    grad = dsd / sd + dlh * dz
    return val, grad
