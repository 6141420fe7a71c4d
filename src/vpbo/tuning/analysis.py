"""What a tuning run's evaluations say about its parameters: importance from the GP's length scales.

The optimizer models ``J`` with a Gaussian process whose Matérn 5/2 kernel
has one length scale per parameter (automatic relevance determination,
:mod:`vpbo.bo.gp`). A parameter along which ``J`` changes quickly gets a
short length scale, one that does not matter a long one. The importance of
parameter ``i`` is ``(1 / ℓ_i) / Σ_j (1 / ℓ_j)``, with the length scales of
a GP fitted to all evaluations on the unit cube of the observed ranges, the
failed evaluations at the worst successful ``J`` (the optimizer's
``"clip"`` failure handling). The importances sum to 1; a parameter that
never varied has importance 0. The fit is one maximisation of the marginal
likelihood from the optimizer's starting point (no restarts) on at most
:data:`MAX_FIT` evaluations (a seeded random subset of a longer run), so a
report of a 200-evaluation run takes a few seconds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vpbo.bo import OptimizerConfig
from vpbo.bo.gp import clip_failures, fit_surrogate
from vpbo.tuning.log import EvaluationRecord

__all__ = ["MAX_FIT", "Importance", "parameter_importance", "run_arrays"]

MAX_FIT = 300
"""Largest number of evaluations :func:`parameter_importance` fits [-]."""

_FIT = OptimizerConfig(n_restarts_optimizer=0)


@dataclass(frozen=True)
class Importance:
    """Parameter importance of a run.

    Attributes
    ----------
    names
        Parameter names, in the order of the space.
    importance
        Shape ``(d,)``: the share of each parameter [-], summing to 1 (all
        zero when nothing could be fitted).
    length_scales
        Shape ``(d,)``: the fitted length scales on the unit cube of the
        observed ranges [-] (``inf`` for a parameter that never varied).
    n
        Evaluations fitted [-].
    """

    names: tuple[str, ...]
    importance: np.ndarray
    length_scales: np.ndarray
    n: int

    def ranked(self) -> list[tuple[str, float]]:
        """``(name, importance)`` from the most to the least important."""
        order = np.argsort(-self.importance, kind="stable")
        return [(self.names[i], float(self.importance[i])) for i in order]


def run_arrays(history: Sequence[EvaluationRecord]) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]:
    """The search-space points, values and failure flags of a run's evaluations.

    Returns
    -------
    names : tuple of str
        Parameter names (of the first record's ``x``).
    X : numpy.ndarray
        Shape ``(n, d)``: each evaluation's point in the search space.
    J : numpy.ndarray
        Shape ``(n,)`` [s].
    failed : numpy.ndarray
        Shape ``(n,)``, bool.
    """
    names = tuple(history[0].x) if history else ()
    X = np.array([[float(r.x[n]) for n in names] for r in history], dtype=float).reshape(len(history), len(names))
    J = np.array([r.J for r in history], dtype=float)
    failed = np.array([r.failed for r in history], dtype=bool)
    return names, X, J, failed


def parameter_importance(
    names: Sequence[str], X: np.ndarray, J: np.ndarray, failed: np.ndarray, seed: int = 0,
    config: OptimizerConfig = _FIT,
) -> Importance:
    """Importance of each parameter from the length scales of a GP fitted to the evaluations.

    Parameters
    ----------
    names
        Parameter names, length ``d``.
    X
        Shape ``(n, d)``: the evaluated points.
    J
        Shape ``(n,)``: their values [s].
    failed
        Shape ``(n,)``: failure flags; failed values are replaced by the worst
        successful value before fitting (when there are two successes or more).
    seed
        Seed of the hyperparameter restarts and of the subset of a run longer
        than :data:`MAX_FIT`.
    config
        Kernel bounds, restarts and length-scale prior of the fit (the
        optimizer's defaults, without restarts).

    Returns
    -------
    Importance
        All zero when fewer than three evaluations, or values that are all
        equal, leave nothing to fit.
    """
    X = np.asarray(X, dtype=float)
    y = np.asarray(J, dtype=float)
    bad = np.asarray(failed, dtype=bool)
    if X.shape[0] > MAX_FIT:
        keep = np.sort(np.random.default_rng(seed).choice(X.shape[0], MAX_FIT, replace=False))
        X, y, bad = X[keep], y[keep], bad[keep]
    d = len(names)
    zero = Importance(tuple(names), np.zeros(d), np.full(d, np.inf), int(X.shape[0]))
    y = clip_failures(y, bad)
    lo, hi = (X.min(axis=0), X.max(axis=0)) if X.size else (np.zeros(d), np.zeros(d))
    varied = hi - lo > 1e-12 * np.maximum(1.0, np.abs(hi))
    if X.shape[0] < 3 or not varied.any():
        return zero
    U = (X[:, varied] - lo[varied]) / (hi[varied] - lo[varied])
    model = fit_surrogate(U, y, config, seed)
    if model is None:
        return zero
    scales = np.full(d, np.inf)
    scales[varied] = model.posterior.length_scales
    inv = np.where(np.isfinite(scales), 1.0 / scales, 0.0)
    return Importance(tuple(names), inv / inv.sum(), scales, int(X.shape[0]))
