"""How the optimizer picks its next point: the pending points' stand-in values, candidates,
expected-improvement scores and their L-BFGS-B refinement.

Every function works on the unit cube and on the standardised values of a fitted
:class:`~vpbo.bo.gp.Surrogate`; :class:`~vpbo.bo.optimizer.BayesianOptimizer` calls them in
:meth:`~vpbo.bo.optimizer.BayesianOptimizer.ask`, with random generators derived from its
seed, so that they hold no state of their own.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.optimize import minimize
from scipy.stats import qmc

from vpbo.bo.acquisition import log_expected_improvement, log_expected_improvement_grad
from vpbo.bo.gp import Posterior, Surrogate
from vpbo.bo.space import Space

__all__ = [
    "candidates", "design_regions", "in_region", "pending_posterior", "probe", "probe_candidates", "probe_slot",
    "refine", "score",
]

_LIARS: dict[str, Callable[[np.ndarray], float]] = {
    "min": lambda y: float(np.min(y)), "mean": lambda y: float(np.mean(y)), "max": lambda y: float(np.max(y))}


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
    local = np.clip(centres + _steps(model, n, rng), 0.0, 1.0)
    return space.snap_unit(np.vstack([glob, local]))


def _steps(model: Surrogate, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` Gaussian steps (n, d): log-uniform scale between 0.01 and 0.5 of the length
    scales (capped at 1), on a random subset of the coordinates."""
    d = model.posterior.X.shape[1]
    ls = np.minimum(model.posterior.length_scales, 1.0)
    scale = np.exp(rng.uniform(math.log(0.01), math.log(0.5), size=(n, 1)))
    step = rng.standard_normal((n, d)) * scale * ls[None, :]
    if d > 1:
        mask = rng.random((n, d)) < np.clip(rng.random((n, 1)), 1.0 / d, 1.0)
        none = ~mask.any(axis=1)
        mask[none, rng.integers(d, size=int(none.sum()))] = True
        step = step * mask
    return np.asarray(step, dtype=float)


def probe_slot(n_model: int, budget: int, regions: int) -> int:
    """Which search the ``n_model``-th model-based proposal (0-based) serves.

    Parameters
    ----------
    n_model
        Index of the proposal after the initial design.
    budget
        Number of model-based proposals shared between the searches (``probe_budget``).
    regions
        Number of probed regions (``probe_regions``).

    Returns
    -------
    ``0`` for the global expected-improvement search, ``r`` in ``1 .. regions`` for the
    local search in the region of the ``r``-th runner-up design point. The first
    ``budget`` proposals take the slots in turn (0, 1, ..., regions, 0, 1, ...); all
    later ones are global.
    """
    if regions == 0 or n_model < 0 or n_model >= budget:
        return 0
    return n_model % (regions + 1)


def _scaled_sq_dist(A: np.ndarray, B: np.ndarray, length_scales: np.ndarray) -> np.ndarray:
    D = (A[:, None, :] - B[None, :, :]) / length_scales[None, None, :]
    return np.asarray((D * D).sum(axis=-1), dtype=float)


def design_regions(U: np.ndarray, y: np.ndarray, length_scales: np.ndarray) -> np.ndarray:
    """Representatives of the distinct regions of a design, best first.

    A greedy clustering: the design points in order of value, each becoming a
    representative unless it lies within one length scale (Euclidean distance of
    ``U / length_scales`` below 1) of an earlier representative.

    Parameters
    ----------
    U
        Design points on the unit cube, shape ``(n, d)``.
    y
        Their values (lower is better), shape ``(n,)``.
    length_scales
        Length scales of the distance, shape ``(d,)``.

    Returns
    -------
    Indices into ``U`` of the representatives, best first.
    """
    reps: list[int] = []
    for i in np.argsort(y, kind="stable"):
        if not reps or _scaled_sq_dist(U[i:i + 1], U[reps], length_scales).min() >= 1.0:
            reps.append(int(i))
    return np.array(reps, dtype=int)


def probe_candidates(
    space: Space, model: Surrogate, *, n_told: int, n_design: int, region: int, regions: int, n: int,
    rng: np.random.Generator,
) -> tuple[np.ndarray, float] | None:
    """Candidates of a local search in one region of the design, and its target.

    The regions are the cells (nearest representative, in length-scale units) of the
    best ``regions + 1`` :func:`design_regions` of the first ``n_design`` told points,
    with the fitted length scales capped at 1. The search in region ``region`` (0 is that of the best
    design point) perturbs its best told points as :func:`candidates` perturbs the
    overall best, keeps the candidates that stay in the cell, and has the region's
    best fitted value as its expected-improvement target.

    Parameters
    ----------
    space, model
        The search space and the fitted surrogate.
    n_told, n_design
        Number of told points and of design points among them (the first ones).
    region
        Index of the region, best design region first.
    regions
        Number of runner-up regions (``probe_regions``).
    n
        Number of perturbations.
    rng
        Random generator.

    Returns
    -------
    ``(candidates (m, d), target)`` (standardised), or ``None`` when the design has
    fewer distinct regions or no candidate stays in the cell.
    """
    ls = np.minimum(model.posterior.length_scales, 1.0)
    X = model.posterior.X[:n_told]
    y = model.y_fit
    n_design = min(n_design, n_told)
    reps = design_regions(X[:n_design], y[:n_design], ls)[: regions + 1]
    if region >= len(reps):
        return None
    R = X[reps]
    members = np.flatnonzero(np.argmin(_scaled_sq_dist(X, R, ls), axis=1) == region)
    order = members[np.argsort(y[members], kind="stable")]
    n_centres = min(5, len(order))
    weights = 0.5 ** np.arange(n_centres)
    weights /= weights.sum()
    centres = X[order[rng.choice(n_centres, size=n, p=weights)]]
    U = space.snap_unit(np.clip(centres + _steps(model, n, rng), 0.0, 1.0))
    U = U[np.argmin(_scaled_sq_dist(U, R, ls), axis=1) == region]
    if U.shape[0] == 0:
        return None
    return U, float(y[order[0]])


def in_region(
    model: Surrogate, U: np.ndarray, *, n_told: int, n_design: int, region: int, regions: int
) -> np.ndarray:
    """Whether points ``U`` (m, d) lie in region ``region`` of :func:`probe_candidates`: shape ``(m,)``."""
    ls = np.minimum(model.posterior.length_scales, 1.0)
    X = model.posterior.X[:n_told]
    n_design = min(n_design, n_told)
    R = X[:n_design][design_regions(X[:n_design], model.y_fit[:n_design], ls)[: regions + 1]]
    return np.asarray(np.argmin(_scaled_sq_dist(U, R, ls), axis=1) == region)


def probe(
    space: Space, model: Surrogate, post: Posterior, *, n_told: int, n_design: int, region: int, regions: int,
    xi: float, n: int, k: int, rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """A local search's proposals in one design region, scored.

    :func:`probe_candidates` scored by log expected improvement over the region's
    best value and refined (:func:`refine`, from the ``k`` best); refined points that
    leave the region are dropped.

    Parameters
    ----------
    space, model, post
        The search space, the fitted surrogate and the posterior scored (with the
        pending points).
    n_told, n_design, region, regions, n, rng
        As for :func:`probe_candidates`.
    xi
        Expected-improvement jitter (standardised).
    k
        Number of refinements.

    Returns
    -------
    ``(points (m, d), log EI (m,))``, empty when the region does not exist.
    """
    found = probe_candidates(space, model, n_told=n_told, n_design=n_design, region=region, regions=regions, n=n,
                             rng=rng)
    if found is None:
        return np.empty((0, space.ndim)), np.empty(0)
    cand, target = found
    scores = score(post, cand, target, xi)
    refined = refine(space, post, cand=cand, scores=scores, best=target, xi=xi, k=k)
    refined = refined[in_region(model, refined, n_told=n_told, n_design=n_design, region=region, regions=regions)]
    if refined.shape[0]:
        cand = np.vstack([cand, refined])
        scores = np.concatenate([scores, score(post, refined, target, xi)])
    return cand, scores


def score(post: Posterior, U: np.ndarray, best: float, xi: float) -> np.ndarray:
    """Log expected improvement at unit-cube points ``U`` (m, d): shape ``(m,)``."""
    mu, var = post.mean_var(U)
    return log_expected_improvement(mu, np.sqrt(var), best, xi)


def lbfgs_from_best(
    post: Posterior, *, cand: np.ndarray, scores: np.ndarray, best: float, xi: float, k: int,
    lo: np.ndarray | None = None, hi: np.ndarray | None = None,
) -> np.ndarray:
    """L-BFGS-B on log EI from the ``k`` best distinct candidates, within the box ``[lo, hi]`` (default the unit cube).

    Candidates (m, d) are distinct when they differ by more than 1e-3 in some coordinate; returns the optima,
    clipped to the box, shape ``(r, d)`` with ``r <= k``, not snapped to any grid.
    """
    d = cand.shape[1]
    low = np.zeros(d) if lo is None else lo
    high = np.ones(d) if hi is None else hi
    starts: list[np.ndarray] = []
    for i in np.argsort(-scores, kind="stable"):
        if len(starts) == k:
            break
        u = cand[i]
        if all(np.max(np.abs(u - s)) > 1e-3 for s in starts):
            starts.append(u)

    def negative(u: np.ndarray) -> tuple[float, np.ndarray]:
        mu, var, dmu, dvar = post.mean_var_grad(u)
        val, grad = log_expected_improvement_grad(mu, var, dmu, dvar, best, xi)
        return -val, -grad

    bounds = list(zip(low, high, strict=True))
    out = []
    for s in starts:
        res = minimize(negative, s, jac=True, method="L-BFGS-B", bounds=bounds, options={"maxiter": 200})
        out.append(np.clip(np.asarray(res.x, dtype=float), low, high))
    return np.array(out) if out else np.empty((0, d))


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
    U = lbfgs_from_best(post, cand=cand, scores=scores, best=best, xi=xi, k=k)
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
