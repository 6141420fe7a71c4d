"""Proposal strategies measured against the optimizer's default and not kept (``docs/optimizer.md``).

Benchmark-only subclasses of :class:`~vpbo.bo.optimizer.BayesianOptimizer` that replace its
model-based proposal, so that ``benchmarks/bench_optimizer.py --variant NAME`` measures them
with the same code as the default. Every random choice comes from ``config.seed`` and the
proposal's index, as in the optimizer. A variant's bookkeeping lives on the instance: the
benchmark runs are uninterrupted, and no variant is offered by the library.

* ``lcb``: every third model-based proposal minimises the lower confidence bound
  ``mean - sqrt(beta_t) std`` (GP-UCB) instead of maximising expected improvement, with
  ``beta_t = 0.2 d log(2 t)`` (Kandasamy et al. 2015's practical schedule; ``t`` the proposal
  count) or, as ``lcb_srinivas``, Srinivas et al. 2010's ``2 log(d t^2 pi^2 / (6 delta))``,
  ``delta = 0.1``.
* ``restart``: a second, trust-region search started once the best value has improved by
  less than 1 % of the range of the values in the last five evaluations. Its centre is the
  point of highest posterior probability of lying below the incumbent, among 20 000 random
  points more than one (uncapped) length scale from the incumbent and from the previous centre;
  every second proposal maximises expected improvement over the region's own best value inside
  a box of side 0.4 (scaled by the length scales over their geometric mean) around the
  region's best point. After five proposals in a row without a 0.1 % improvement of the
  region's best, or when its best comes within one length scale of the incumbent, the region
  restarts elsewhere; when it holds the incumbent, the global search takes over.
  ``restart_early``: the same region search from the 12th observation on, without waiting for a
  stall, in every third proposal.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from vpbo.bo import BayesianOptimizer, proposal
from vpbo.bo.gp import Posterior, Surrogate
from vpbo.bo.optimizer import _STREAM_ACQ, _rng

__all__ = ["VARIANTS"]


def _posterior(opt: BayesianOptimizer, model: Surrogate, batch: list[np.ndarray]) -> tuple[Posterior, float]:
    pend = list(opt._pending.values()) + batch
    Up = opt.space.to_unit(np.array(pend)) if pend else np.empty((0, opt.space.ndim))
    return proposal.pending_posterior(model, Up, opt.config.pending_strategy, opt.config.liar)


def _first_free(opt: BayesianOptimizer, cand: np.ndarray, order: np.ndarray, taken: np.ndarray) -> np.ndarray | None:
    for i in order:
        if not opt._is_taken(cand[i], taken):
            return opt.space.from_unit(cand[i])
    return None


class LcbOptimizer(BayesianOptimizer):
    """Every ``EVERY``-th model-based proposal minimises the lower confidence bound."""

    EVERY = 3
    SCHEDULE = "kandasamy"

    def _beta(self, t: int) -> float:
        d = self.space.ndim
        if self.SCHEDULE == "srinivas":
            return 2.0 * math.log(d * t * t * math.pi**2 / (6.0 * 0.1))
        return 0.2 * d * math.log(2.0 * t)

    def _propose(self, model: Surrogate, batch: list[np.ndarray], index: int, taken: np.ndarray) -> np.ndarray:
        n_model = index - len(self._initial) - self.config.n_initial
        if n_model % self.EVERY != self.EVERY - 1:
            return super()._propose(model, batch, index, taken)
        post, _ = _posterior(self, model, batch)
        rng = _rng(self.config.seed, _STREAM_ACQ, index)
        cand = proposal.candidates(self.space, model, len(self._y), self.config.n_candidates, rng)
        b = math.sqrt(self._beta(index + 1))

        def lcb(U: np.ndarray) -> np.ndarray:
            mu, var = post.mean_var(U)
            return np.asarray(mu - b * np.sqrt(var))

        def fun(u: np.ndarray) -> tuple[float, np.ndarray]:
            mu, var, dmu, dvar = post.mean_var_grad(u)
            sd = math.sqrt(var)
            return mu - b * sd, dmu - b * 0.5 * dvar / sd

        starts = cand[np.argsort(lcb(cand), kind="stable")[: self.config.n_refine]]
        bounds = [(0.0, 1.0)] * self.space.ndim
        refined = [np.clip(minimize(fun, s, jac=True, method="L-BFGS-B", bounds=bounds).x, 0.0, 1.0) for s in starts]
        allc = np.vstack([cand, self.space.snap_unit(np.array(refined))]) if refined else cand
        x = _first_free(self, allc, np.argsort(lcb(allc), kind="stable"), taken)
        return x if x is not None else super()._propose(model, batch, index, taken)


class LcbSrinivasOptimizer(LcbOptimizer):
    """:class:`LcbOptimizer` with Srinivas et al.'s beta schedule."""

    SCHEDULE = "srinivas"


@dataclass
class _Region:
    centre: np.ndarray
    proposals: list[int] = field(default_factory=list)  # positions in the told sequence


def _stalled(y: np.ndarray, window: int, tol: float) -> bool:
    n = y.size
    if n < 12 + window:
        return False
    return bool(y[: n - window].min() - y.min() <= tol * (y.max() - y.min()))


class RestartOptimizer(BayesianOptimizer):
    """Expected improvement plus a restarted trust-region search once the incumbent stalls."""

    WINDOW, STALL_TOL, SIDE, FAILS, EVERY, CENTRES = 5, 1e-2, 0.4, 5, 2, 20_000
    CENTRE = "probability"

    def _propose(self, model: Surrogate, batch: list[np.ndarray], index: int, taken: np.ndarray) -> np.ndarray:
        region: _Region | None = self.__dict__.get("_region")
        yf = model.y_fit
        n = yf.size
        if (region is None and not _stalled(yf, self.WINDOW, self.STALL_TOL)) or index % self.EVERY:
            return super()._propose(model, batch, index, taken)
        post, best = _posterior(self, model, batch)
        rng = _rng(self.config.seed, _STREAM_ACQ, index)
        U = post.X[:n]
        ls = post.length_scales
        inc = U[int(np.argmin(yf))]

        def far(P: np.ndarray, c: np.ndarray) -> np.ndarray:
            return np.asarray(np.sqrt((((P - c) / ls) ** 2).sum(axis=-1)) > 1.0)

        r_best: float | None = None
        if region is not None:
            fails, tol = 0, 1e-3 * (yf.max() - yf.min())
            for i in (i for i in region.proposals if i < n):
                if r_best is None or yf[i] < r_best - tol:
                    r_best, fails, region.centre = float(yf[i]), 0, U[i]
                else:
                    fails += 1
            if r_best is not None and r_best <= yf.min():
                self.__dict__["_region"] = None  # the region holds the incumbent: the global search's now
                return super()._propose(model, batch, index, taken)
            if fails >= self.FAILS or (r_best is not None and not far(region.centre, inc)):
                region = self._restart(post, best, inc, region.centre, rng, far)
                r_best = None
        else:
            region = self._restart(post, best, inc, None, rng, far)
        c = region.centre
        lsc = np.minimum(ls, 1.0)
        half = 0.5 * self.SIDE * lsc / math.exp(float(np.mean(np.log(lsc))))
        lo, hi = np.clip(c - half, 0.0, 1.0), np.clip(c + half, 0.0, 1.0)
        cand = self.space.snap_unit(lo + (hi - lo) * rng.random((2 * self.config.n_candidates, self.space.ndim)))
        target = r_best if r_best is not None else float(post.mean_var(c[None, :])[0][0])
        scores = proposal.score(post, cand, target, 0.0)
        refined = proposal.refine(self.space, post, cand=cand, scores=scores, best=target, xi=0.0,
                                  k=self.config.n_refine)
        refined = refined[np.all((refined >= lo - 1e-12) & (refined <= hi + 1e-12), axis=1)]
        allc = np.vstack([cand, refined])
        x = _first_free(self, allc, np.argsort(-proposal.score(post, allc, target, 0.0), kind="stable"), taken)
        if x is None:
            return super()._propose(model, batch, index, taken)
        region.proposals.append(n + len(self._pending) + len(batch))  # its place once told (oldest first)
        return x

    def _restart(self, post: Posterior, best: float, inc: np.ndarray, old: np.ndarray | None,
                 rng: np.random.Generator,
                 far: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> _Region:
        C = np.random.default_rng(int(rng.integers(2**31 - 1))).random((self.CENTRES, self.space.ndim))
        keep = far(C, inc)
        if old is not None:
            keep &= far(C, old)
        C = C[keep] if keep.any() else C
        mu, var = post.mean_var(C)
        crit = var if self.CENTRE == "variance" else (best - mu) / np.sqrt(var)
        region = _Region(centre=C[int(np.argmax(crit))])
        self.__dict__["_region"] = region
        return region


class EarlyRestartOptimizer(RestartOptimizer):
    """:class:`RestartOptimizer` whose region search starts at the 12th observation and takes
    every third proposal."""

    STALL_TOL, WINDOW, EVERY = math.inf, 0, 3


VARIANTS: dict[str, type[BayesianOptimizer]] = {
    "default": BayesianOptimizer,
    "lcb": LcbOptimizer,
    "lcb_srinivas": LcbSrinivasOptimizer,
    "restart": RestartOptimizer,
    "restart_early": EarlyRestartOptimizer,
}
"""Strategies by the name ``--variant`` takes."""
