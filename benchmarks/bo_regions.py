"""Several trust regions with their own local GPs, started in the best distinct regions of the
initial design, in the manner of TuRBO-m (Eriksson et al. 2019): the building blocks of the
``trust_regions*`` strategies of ``bo_variants.py`` (benchmark-only, measured and not kept;
``docs/optimizer.md``).

Every quantity is a function of the told and pending points alone (no state is kept between
asks), so that an optimizer rebuilt from its observations proposes what the uninterrupted one
would:

* the regions' centres are the best ``count`` representatives of the initial design
  (:func:`~vpbo.bo.proposal.design_regions`, length scales of the global fit capped at 1);
* every told or pending point belongs to the region of the nearest centre (its cell);
* a region's box is centred on the best told point of its cell; its side halves after
  ``fail_tol`` proposals in a row without improving the region's best and doubles after
  ``succ_tol`` improvements in a row (replayed over the cell's points in the order told), and
  the region closes once the side is below ``side_min``;
* a region's local GP is fitted to its cell's told points only; its proposal maximises expected
  improvement over the region's own best value inside the box and the cell, with the cell's
  pending points at the local posterior mean (kriging believer).

Which region takes an ask, and when else a region closes, is the strategy's
(``bo_variants.TrustRegionsOptimizer``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.stats import qmc

from vpbo.bo.acquisition import log_expected_improvement
from vpbo.bo.config import OptimizerConfig
from vpbo.bo.gp import Posterior, Surrogate, fit_surrogate
from vpbo.bo.proposal import _scaled_sq_dist, _steps, design_regions, lbfgs_from_best, pending_posterior
from vpbo.bo.space import Space

__all__ = ["Region", "RegionSettings", "box", "box_side", "cells", "local_model", "local_proposal", "regions"]

LCB_BETA = 2.0
"""Standard deviations below the local mean of the lower confidence bound that closes a region."""


@dataclass(frozen=True)
class RegionSettings:
    """Settings of the trust regions.

    Attributes
    ----------
    count
        Regions, started in the best ``count`` distinct design regions.
    budget
        Model-based proposals (after the design) the regions may serve; later ones are global.
    side_init, side_min, side_max
        The box's initial side, the side below which the region closes, and its largest side.
    succ_tol, fail_tol
        Improvements, and proposals without one, in a row that double or halve the side.
    n_min
        Proposals a region has before its lower confidence bound may close it.
    """

    count: int = 2
    budget: int = 10**9
    side_init: float = 0.8
    side_min: float = 0.1
    side_max: float = 1.6
    succ_tol: int = 3
    fail_tol: int = 3
    n_min: int = 5


@dataclass(frozen=True)
class Region:
    """One trust region, as derived from the told points.

    Attributes
    ----------
    centre
        Index (into the told points) of the design representative that defines the cell.
    members
        Indices of the told points in the cell, in the order told, shape ``(k,)``.
    best
        Index of the cell's best told point (the box's centre).
    side
        Side of the box before the length-scale scaling (unit-cube units).
    n_proposals
        Told points of the cell after the initial design.
    gain
        How much the cell's best value improved in its last ``window`` told points (``inf``
        while it has had fewer than ``window`` proposals).
    """

    centre: int
    members: np.ndarray
    best: int
    side: float
    n_proposals: int
    gain: float


def cells(P: np.ndarray, centres: np.ndarray, length_scales: np.ndarray) -> np.ndarray:
    """Index of the nearest centre (length-scale units) for every point of ``P`` (k, d): shape ``(k,)``."""
    if P.shape[0] == 0:
        return np.empty(0, dtype=int)
    return np.asarray(np.argmin(_scaled_sq_dist(P, centres, length_scales), axis=1), dtype=int)


def box_side(y: np.ndarray, start: float, *, init: float, side_min: float, side_max: float, succ_tol: int,
             fail_tol: int) -> float:
    """Side of a region's box after the proposals with values ``y`` (in the order told).

    Parameters
    ----------
    y
        Values of the region's proposals, shape ``(k,)``.
    start
        The region's best value before them (its design points' best).
    init, side_min, side_max
        Initial side, and the bounds it is kept in (``side_min / 2`` marks a closed region).
    succ_tol, fail_tol
        Improvements, and proposals without one, in a row that double or halve the side.

    Returns
    -------
    The side; below ``side_min`` once it has shrunk past it (the region is then closed).
    An improvement is a value below the best so far by more than ``1e-3`` of its magnitude.
    """
    side, best, succ, fail = init, start, 0, 0
    for v in y:
        if v < best - 1e-3 * abs(best):
            succ, fail = succ + 1, 0
        else:
            succ, fail = 0, fail + 1
        best = min(best, float(v))
        if succ >= succ_tol:
            side, succ = min(2.0 * side, side_max), 0
        elif fail >= fail_tol:
            side, fail = side / 2.0, 0
            if side < side_min:
                return side
    return side


def regions(U: np.ndarray, y: np.ndarray, n_design: int, length_scales: np.ndarray, settings: RegionSettings,
            window: int = 5) -> list[Region]:
    """The trust regions of the told points.

    Parameters
    ----------
    U
        Told points on the unit cube, shape ``(n, d)``, the initial design first.
    y
        Their fitted values, shape ``(n,)``.
    n_design
        Number of design points among them.
    length_scales
        Length scales of the cells' distance (the global fit's, capped at 1), shape ``(d,)``.
    settings
        How many regions, and their boxes' rule.

    Returns
    -------
    The regions, best design representative first (fewer than ``trust_regions`` when the design
    has fewer distinct regions).
    """
    nd = min(n_design, U.shape[0])
    reps = design_regions(U[:nd], y[:nd], length_scales)[: settings.count]
    owner = cells(U, U[reps], length_scales)
    out = []
    for r, c in enumerate(reps):
        members = np.flatnonzero(owner == r)
        design = members[members < nd]
        later = members[members >= nd]
        start = float(y[design].min()) if design.size else float(y[c])
        side = box_side(y[later], start, init=settings.side_init, side_min=settings.side_min,
                        side_max=settings.side_max, succ_tol=settings.succ_tol, fail_tol=settings.fail_tol)
        best = int(members[np.argmin(y[members])])
        before = members[: members.size - window] if later.size >= window else members[:0]
        gain = float(y[before].min() - y[best]) if before.size else math.inf
        out.append(Region(int(c), members, best, side, int(later.size), gain))
    return out


def box(centre: np.ndarray, side: float, length_scales: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """TuRBO's box: ``centre +- side / 2`` times the length scales over their geometric mean,
    clipped to the unit cube; ``(low, high)``, each shape ``(d,)``."""
    w = length_scales / math.exp(float(np.mean(np.log(length_scales))))
    half = 0.5 * side * w
    return np.clip(centre - half, 0.0, 1.0), np.clip(centre + half, 0.0, 1.0)


def local_model(U: np.ndarray, y: np.ndarray, members: np.ndarray, config: OptimizerConfig,
                seed: int) -> Surrogate | None:
    """The region's GP: fitted to its cell's told points ``U[members]``, ``y[members]`` only."""
    return fit_surrogate(U[members], y[members], config, seed)


def local_proposal(
    space: Space, model: Surrogate, pending_unit: np.ndarray, *, centre: np.ndarray, side: float,
    in_cell: Callable[[np.ndarray], np.ndarray], config: OptimizerConfig, rng: np.random.Generator,
    target: float | None = None,
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Candidates of one region's local search, scored by its local GP.

    Parameters
    ----------
    space
        The search space.
    model
        The region's local GP (:func:`local_model`).
    pending_unit
        The cell's pending points, shape ``(p, d)``, at the local posterior mean while scoring.
    centre, side
        The region's best point (d,) and its box side.
    in_cell
        Whether points (k, d) lie in the region's cell: (k,) bool.
    config
        ``n_candidates``, ``n_refine``, ``pending_strategy`` and ``liar``.
    rng
        Random generator.
    target
        The expected-improvement target (standardised) instead of the model's best fitted or
        stand-in value (a model fitted to more than the cell).

    Returns
    -------
    ``(points (k, d), log EI (k,), lcb, best)``: the candidates in the box and the cell with
    their log expected improvement over the region's best (or best stand-in) value, the lowest
    ``mean - 2 sd`` among them and that best value, both in the objective's units.
    """
    post, best = pending_posterior(model, pending_unit, config.pending_strategy, config.liar)
    best = best if target is None else target
    lo, hi = box(centre, side, np.minimum(post.length_scales, 1e2))
    n, d = config.n_candidates, space.ndim
    engine = qmc.Sobol(d, scramble=True, seed=rng)
    glob = lo + (hi - lo) * engine.random_base2(max(0, math.ceil(math.log2(n))))[:n]
    local = np.clip(centre[None, :] + _steps(model, n, rng), lo, hi)
    cand = space.snap_unit(np.vstack([glob, local]))
    cand = cand[in_cell(cand)]
    if cand.shape[0] == 0:
        cand = centre[None, :]
    mu, var = post.mean_var(cand)
    scores = log_expected_improvement(mu, np.sqrt(var), best, 0.0)
    refined = _refine_in_box(space, post, cand, scores, best, lo, hi, config.n_refine)
    refined = refined[in_cell(refined)] if refined.shape[0] else refined
    if refined.shape[0]:
        cand = np.vstack([cand, refined])
        mu, var = post.mean_var(cand)
        scores = log_expected_improvement(mu, np.sqrt(var), best, 0.0)
    lcb = float(np.min(mu - LCB_BETA * np.sqrt(var)))
    return cand, scores, model.y_mean + model.y_std * lcb, model.y_mean + model.y_std * best


def _refine_in_box(space: Space, post: Posterior, cand: np.ndarray, scores: np.ndarray, best: float,
                   lo: np.ndarray, hi: np.ndarray, k: int) -> np.ndarray:
    """L-BFGS-B on log EI inside the box from the ``k`` best distinct candidates, snapped to the grid."""
    U = lbfgs_from_best(post, cand=cand, scores=scores, best=best, xi=0.0, k=k, lo=lo, hi=hi)
    return space.snap_unit(U) if len(U) else np.empty((0, space.ndim))
