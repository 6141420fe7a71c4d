"""How the optimizer picks its next point: the pending points' stand-in values, candidates,
expected-improvement scores and their L-BFGS-B refinement.

Every function works on the unit cube and on the standardised values of a fitted
:class:`~vpbo.bo.gp.Surrogate`; :class:`~vpbo.bo.optimizer.BayesianOptimizer` calls them in
:meth:`~vpbo.bo.optimizer.BayesianOptimizer.ask`, with random generators derived from its
seed, so that they hold no state of their own.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize
from scipy.stats import qmc

from vpbo.bo.acquisition import log_expected_improvement, log_expected_improvement_grad
from vpbo.bo.gp import Posterior, Surrogate
from vpbo.bo.space import Space

__all__ = ["candidates", "pending_posterior", "refine", "score"]

_LIARS = {"min": np.min, "mean": np.mean, "max": np.max}


def pending_posterior(
    model: Surrogate, pending_unit: np.ndarray, strategy: str, liar: str
) -> tuple[Posterior, float]:
    """The posterior with the pending points at stand-in values, and the incumbent.

    Parameters
    ----------
    model
        The surrogate fitted to the told evaluations.
    pending_unit
        Pending points on the unit cube, shape ``(p, d)`` (``p`` may be 0).
    strategy
        ``"kriging_believer"``: each pending point at the posterior mean there
        (jointly, which equals conditioning one after the other); ``"constant_liar"``:
        all at the ``liar`` statistic of the fitted values.
    liar
        ``"min"``, ``"mean"`` or ``"max"``.

    Returns
    -------
    ``(posterior, best)``: the posterior conditioned on the pending points (same
    hyperparameters), and the expected-improvement target, the lowest fitted or
    stand-in value (standardised).
    """
    best = float(model.y_fit.min())
    if pending_unit.shape[0] == 0:
        return model.posterior, best
    if strategy == "kriging_believer":
        lies = model.posterior.mean_var(pending_unit)[0]
    else:
        lies = np.full(pending_unit.shape[0], float(_LIARS[liar](model.y_fit)))
    post = model.posterior.condition(pending_unit, lies, model.y_fit)
    return post, min(best, float(lies.min()))


def candidates(space: Space, model: Surrogate, n_told: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """Candidates to score: ``n`` scrambled Sobol points plus ``n`` Gaussian steps around the best.

    Parameters
    ----------
    space
        The search space (``d`` dimensions).
    model
        The fitted surrogate; its first ``n_told`` inputs are the told points.
    n_told
        Number of told points.
    n
        Candidates of each kind.
    rng
        Random generator.

    Returns
    -------
    Unit-cube points on the integer grids, shape ``(2 n, d)``. The local steps
    start from one of the five best told points (weights 1/2, 1/4, ...), have a
    log-uniform scale between 0.01 and 0.5 of the (capped) length scales, and move
    a random subset of the coordinates.
    """
    d = space.ndim
    engine = qmc.Sobol(d, scramble=True, seed=rng)
    m = max(0, math.ceil(math.log2(n)))
    glob = engine.random_base2(m)[:n]
    X = model.posterior.X[:n_told]
    order = np.argsort(model.y_fit, kind="stable")
    n_centres = min(5, len(order))
    weights = 0.5 ** np.arange(n_centres)
    weights /= weights.sum()
    centres = X[order[rng.choice(n_centres, size=n, p=weights)]]
    ls = np.minimum(model.posterior.length_scales, 1.0)
    scale = np.exp(rng.uniform(math.log(0.01), math.log(0.5), size=(n, 1)))
    step = rng.standard_normal((n, d)) * scale * ls[None, :]
    if d > 1:
        mask = rng.random((n, d)) < np.clip(rng.random((n, 1)), 1.0 / d, 1.0)
        none = ~mask.any(axis=1)
        mask[none, rng.integers(d, size=int(none.sum()))] = True
        step = step * mask
    local = np.clip(centres + step, 0.0, 1.0)
    return space.snap_unit(np.vstack([glob, local]))


def score(post: Posterior, U: np.ndarray, best: float, xi: float) -> np.ndarray:
    """Log expected improvement at unit-cube points ``U`` (m, d): shape ``(m,)``."""
    mu, var = post.mean_var(U)
    return log_expected_improvement(mu, np.sqrt(var), best, xi)


def refine(
    space: Space, post: Posterior, *, cand: np.ndarray, scores: np.ndarray, best: float, xi: float, k: int
) -> np.ndarray:
    """L-BFGS-B on log EI from the ``k`` best distinct candidates.

    Parameters
    ----------
    space
        The search space.
    post
        The posterior scored.
    cand, scores
        Candidates (m, d) and their log EI (m,).
    best, xi
        Expected-improvement target and jitter (standardised).
    k
        Number of refinements.

    Returns
    -------
    The refined points, shape ``(r, d)``; with integer dimensions, each rounded onto
    the grid and, for every integer dimension, its floor and ceiling neighbours.
    """
    if k == 0:
        return np.empty((0, space.ndim))
    starts: list[np.ndarray] = []
    for i in np.argsort(-scores, kind="stable"):
        u = cand[i]
        if all(np.max(np.abs(u - s)) > 1e-3 for s in starts):
            starts.append(u)
        if len(starts) == k:
            break

    def negative(u: np.ndarray) -> tuple[float, np.ndarray]:
        mu, var, dmu, dvar = post.mean_var_grad(u)
        val, grad = log_expected_improvement_grad(mu, var, dmu, dvar, best, xi)
        return -val, -grad

    bounds = [(0.0, 1.0)] * space.ndim
    out = []
    for s in starts:
        res = minimize(negative, s, jac=True, method="L-BFGS-B", bounds=bounds, options={"maxiter": 200})
        out.append(np.clip(np.asarray(res.x, dtype=float), 0.0, 1.0))
    U = np.array(out)
    int_dims = [j for j, dim in enumerate(space.dims) if dim.integer]
    if not int_dims:
        return U
    grid = [space.snap_unit(U)]
    for j in int_dims:
        dim = space.dims[j]
        n_steps = (dim.high - dim.low) / dim.step
        for rounding in (np.floor, np.ceil):
            V = U.copy()
            V[:, j] = rounding(V[:, j] * n_steps) / n_steps
            grid.append(space.snap_unit(V))
    return np.vstack(grid)
