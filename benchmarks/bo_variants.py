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
* Output warping: the GP is fitted to a transform of the (failure-handled) values, and expected
  improvement is computed in the transformed space against the transformed incumbent, so that
  the best value lies fewer prior standard deviations from the bulk. ``yeo_johnson``: the
  standardised values through Yeo-Johnson with lambda by maximum likelihood (HEBO's recipe);
  ``box_cox``: Box-Cox of the standardised values shifted to start at 1; ``copula``: the
  Gaussian copula ``Phi^-1((rank - 0.5) / n)``; ``copula_every3``: the copula only in the fits
  with a multiple of three told values, the plain model otherwise; ``copula_until30``: the copula
  while fewer than 30 values are told, then the plain model (refinement);
  ``yeo_johnson_input_warp``: ``yeo_johnson`` plus HEBO's input warping, a Kumaraswamy CDF per
  continuous coordinate fitted by maximum marginal likelihood, the model and the proposal on
  the warped cube.
* ``trust_regions*``: two (or three) trust regions in the best distinct design regions, each
  searched with its own local GP (:mod:`bo_regions`, in the manner of TuRBO-m), taking the asks in
  turn until all but one are closed, then the global search; they differ in the rule that closes a
  region (:class:`TrustRegionsOptimizer`): ``trust_regions`` by the local lower confidence bound,
  ``trust_regions_gap`` (after 10 proposals) and ``trust_regions_patient`` (after 20) by the gap to
  the best region against the region's recent improvement, ``trust_regions_lead2`` with two asks in
  three for the incumbent's region, ``trust_regions_local_end`` with the last region's local search
  in every second proposal after the others close, ``trust_regions_until24`` and
  ``trust_regions_global_leader`` by a budget of proposals, ``trust_regions3_gap`` with three
  regions, and the ``*_global`` ones searching the regions with the global GP.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import cast

import bo_regions
import numpy as np
from scipy import stats
from scipy.optimize import minimize

from vpbo.bo import BayesianOptimizer, Space, Trial, proposal
from vpbo.bo.gp import JITTER, MaternLikelihood, Posterior, Surrogate, fit_surrogate
from vpbo.bo.optimizer import _STREAM_ACQ, _STREAM_FIT, _rng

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


def _standardised(y: np.ndarray) -> np.ndarray:
    sd = float(y.std())
    return np.asarray((y - y.mean()) / (sd if sd > 0.0 else 1.0), dtype=float)


def yeo_johnson(y: np.ndarray) -> np.ndarray:
    """Yeo-Johnson transform of the standardised ``y`` (n,), lambda by maximum likelihood."""
    z = _standardised(y)
    if np.ptp(z) == 0.0:
        return z
    return np.asarray(stats.yeojohnson(z)[0], dtype=float)


def box_cox(y: np.ndarray) -> np.ndarray:
    """Box-Cox transform of ``y`` (n,) shifted to start at 1 (in standardised units)."""
    z = _standardised(y)
    if np.ptp(z) == 0.0:
        return z
    return np.asarray(stats.boxcox(z - z.min() + 1.0)[0], dtype=float)


def copula(y: np.ndarray) -> np.ndarray:
    """Gaussian copula: ``Phi^-1((rank - 0.5) / n)``, ties at their average rank."""
    r = stats.rankdata(y, method="average")
    return np.asarray(stats.norm.ppf((r - 0.5) / y.size), dtype=float)


class WarpedOptimizer(BayesianOptimizer):
    """The GP fitted to a transform of the values (output warping); EI in the transformed space."""

    WARP: Callable[[np.ndarray], np.ndarray] = staticmethod(yeo_johnson)

    def _warp_now(self, y: np.ndarray) -> bool:
        return True

    def _fit_values(self) -> np.ndarray | None:
        y = super()._fit_values()
        if y is None or y.size < 3 or not self._warp_now(y):
            return y
        return type(self).WARP(y)


class PartWarpedOptimizer(WarpedOptimizer):
    """The transform only while fewer than ``UNTIL`` values are told, and then only for every
    ``EVERY``-th fit (by the number of told values); the plain model otherwise."""

    EVERY, UNTIL = 1, 10**9

    def _warp_now(self, y: np.ndarray) -> bool:
        return y.size < self.UNTIL and y.size % self.EVERY == 0


class CopulaEvery3Optimizer(PartWarpedOptimizer):
    WARP, EVERY = staticmethod(copula), 3


class CopulaUntil30Optimizer(PartWarpedOptimizer):
    WARP, UNTIL = staticmethod(copula), 30


class BoxCoxOptimizer(WarpedOptimizer):
    WARP = staticmethod(box_cox)


class CopulaOptimizer(WarpedOptimizer):
    WARP = staticmethod(copula)


def kumaraswamy(U: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Kumaraswamy CDF per coordinate, ``1 - (1 - u^a)^b``, of ``U`` (n, d); ``a, b`` (d,)."""
    return np.asarray(1.0 - (1.0 - np.clip(U, 0.0, 1.0) ** a) ** b, dtype=float)


def kumaraswamy_inverse(W: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Inverse of :func:`kumaraswamy`: ``(1 - (1 - w)^(1/b))^(1/a)``."""
    return np.asarray((1.0 - (1.0 - np.clip(W, 0.0, 1.0)) ** (1.0 / b)) ** (1.0 / a), dtype=float)


class _WarpedSpace:
    """A space whose unit cube is the Kumaraswamy-warped cube of ``base`` (integer dimensions unwarped)."""

    def __init__(self, base: Space, a: np.ndarray, b: np.ndarray) -> None:
        self.base, self.a, self.b = base, a, b
        self.dims, self.names, self.ndim = base.dims, base.names, base.ndim

    def to_unit(self, X: np.ndarray) -> np.ndarray:
        return kumaraswamy(self.base.to_unit(X), self.a, self.b)

    def from_unit(self, W: np.ndarray) -> np.ndarray:
        return self.base.from_unit(kumaraswamy_inverse(W, self.a, self.b))

    def snap_unit(self, W: np.ndarray) -> np.ndarray:
        return kumaraswamy(self.base.snap_unit(kumaraswamy_inverse(W, self.a, self.b)), self.a, self.b)

    def params(self, x: np.ndarray) -> dict[str, int | float]:
        return self.base.params(x)

    def validate(self, x: np.ndarray) -> np.ndarray:
        return self.base.validate(x)


class InputWarpedOptimizer(WarpedOptimizer):
    """Yeo-Johnson output warping plus HEBO-style input warping: a Kumaraswamy CDF per continuous
    coordinate, its ``log a, log b`` (bounded to +-1.5, Gaussian prior sd 0.75) maximising the
    marginal likelihood of the GP fitted to the unwarped inputs; the model and the proposal then
    live on the warped cube."""

    BOUND, PRIOR_SD = 1.5, 0.75

    def _warp(self) -> tuple[np.ndarray, np.ndarray] | None:
        y = self._fit_values()
        if y is None or y.size < 3:
            return None
        n, d = y.size, self.space.ndim
        U = self.space.to_unit(self.X)
        seed = int(_rng(self.config.seed, _STREAM_FIT, n).integers(2**31 - 1))
        model = fit_surrogate(U, y, self.config, seed)
        if model is None:
            return None
        post = model.posterior
        theta = np.log(np.r_[post.amplitude, post.length_scales, max(post.noise, self.config.noise_bounds[0])])
        ys = (y - y.mean()) / y.std()
        free = np.array([not dim.integer for dim in self.space.dims])
        k = int(free.sum())

        def ab(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            a, b = np.ones(d), np.ones(d)
            a[free], b[free] = np.exp(p[:k]), np.exp(p[k:])
            return a, b

        def nll(p: np.ndarray) -> float:
            lik = MaternLikelihood(kumaraswamy(U, *ab(p)), ys, JITTER, self.config.length_scale_prior)
            return float(lik(theta)[0]) + 0.5 * float(p @ p) / self.PRIOR_SD**2

        res = minimize(nll, np.zeros(2 * k), method="L-BFGS-B", bounds=[(-self.BOUND, self.BOUND)] * (2 * k))
        return ab(np.asarray(res.x, dtype=float))

    def ask(self, n: int = 1) -> list[Trial]:
        if len(self._X) + len(self._pending) < len(self._initial) + self.config.n_initial:
            return super().ask(n)
        warp = self._warp()
        if warp is None:
            return super().ask(n)
        base = self.space
        self.space = cast(Space, _WarpedSpace(base, *warp))
        self._model_cache = None
        try:
            return super().ask(n)
        finally:
            self.space = base
            self._model_cache = None


class TrustRegionsOptimizer(BayesianOptimizer):
    """Several trust regions with their own local GPs from the design on (:mod:`bo_regions`);
    the global expected-improvement search once fewer than ``MIN_OPEN`` (2) regions are open. With
    ``MIN_OPEN = 1``, a single open region that holds the incumbent takes every ``FINAL_EVERY``-th
    proposal (by proposal index) and the global search the others.

    A region closes when its box shrinks below ``side_min``; with ``CLOSE_LCB``, also once it has
    had ``n_min`` proposals and its local lower confidence bound lies above another region's
    best; with ``CLOSE_GAP``, once it has had ``n_min`` proposals and trails another region's
    best by more than it improved in its last ``WINDOW`` told points. The open region with the
    fewest proposals (told or pending) takes the ask, the region holding the incumbent counting
    its proposals divided by ``LEADER_SHARE``; with ``LEADER_GLOBAL`` that region's turns go to
    the global search. Past ``SETTINGS.budget`` model-based proposals every proposal is global.
    With ``GLOBAL_MODEL`` the regions are searched with the global GP instead of their own.
    """

    SETTINGS = bo_regions.RegionSettings()
    CLOSE_LCB, CLOSE_GAP, LEADER_GLOBAL, WINDOW, LEADER_SHARE, MIN_OPEN, FINAL_EVERY = True, False, False, 5, 1.0, 2, 1
    GLOBAL_MODEL = False

    def _propose(self, model: Surrogate, batch: list[np.ndarray], index: int, taken: np.ndarray) -> np.ndarray:
        x = self._region_proposal(model, batch, index, taken)
        return x if x is not None else super()._propose(model, batch, index, taken)

    def _region_proposal(self, model: Surrogate, batch: list[np.ndarray], index: int,
                         taken: np.ndarray) -> np.ndarray | None:
        S = self.SETTINGS
        n_told = len(self._y)
        n_design = len(self._initial) + self.config.n_initial
        y = self._fit_values()
        if y is None or n_told < n_design or not 0 <= index - n_design < S.budget:
            return None
        ls = np.minimum(model.posterior.length_scales, 1.0)
        U = model.posterior.X[:n_told]
        regs = bo_regions.regions(U, y, n_design, ls, S, self.WINDOW)
        if len(regs) < 2:
            return None
        centres = U[[r.centre for r in regs]]
        pend = list(self._pending.values()) + batch
        Up = self.space.to_unit(np.array(pend)) if pend else np.empty((0, self.space.ndim))
        owner = bo_regions.cells(Up, centres, ls)
        found = []
        for k, r in enumerate(regs):
            if r.side < S.side_min:
                continue
            others = min(float(y[q.best]) for q in regs if q is not r)
            if self.CLOSE_GAP and r.n_proposals >= S.n_min and float(y[r.best]) - others > r.gain:
                continue
            target = None
            if self.GLOBAL_MODEL:
                local, target = model, float(model.y_fit[r.best])
            else:
                seed = int(_rng(self.config.seed, _STREAM_FIT, n_told, k + 1).integers(2**31 - 1))
                local = bo_regions.local_model(U, y, r.members, self.config, seed)
            if local is None:
                continue

            def in_cell(P: np.ndarray, k: int = k) -> np.ndarray:
                return np.asarray(bo_regions.cells(P, centres, ls) == k)

            cand, scores, lcb, _ = bo_regions.local_proposal(
                self.space, local, Up if self.GLOBAL_MODEL else Up[owner == k], centre=U[r.best], side=r.side,
                in_cell=in_cell, config=self.config, rng=_rng(self.config.seed, _STREAM_ACQ, index, k + 1),
                target=target)
            if self.CLOSE_LCB and r.n_proposals >= S.n_min and lcb > others:
                continue
            leads = float(y[r.best]) <= float(y.min())
            share = self.LEADER_SHARE if leads else 1.0
            found.append(((r.n_proposals + int(np.sum(owner == k))) / share, float(y[r.best]), k, leads, cand, scores))
        if len(found) < self.MIN_OPEN:
            return None
        if len(found) == 1 and (not found[0][3] or index % self.FINAL_EVERY):
            return None
        _, _, k, leads, cand, scores = min(found, key=lambda f: (f[0], f[1], f[2]))
        if self.LEADER_GLOBAL and leads:
            return None
        return _first_free(self, cand, np.argsort(-scores, kind="stable"), taken)


class GapTrustRegionsOptimizer(TrustRegionsOptimizer):
    """Regions closed by their gap to the best region, not by the confidence bound."""

    SETTINGS = bo_regions.RegionSettings(n_min=10)
    CLOSE_LCB, CLOSE_GAP = False, True


class LeadTrustRegionsOptimizer(GapTrustRegionsOptimizer):
    """:class:`GapTrustRegionsOptimizer` with two proposals in three for the region holding the incumbent."""

    SETTINGS = bo_regions.RegionSettings(n_min=8)
    LEADER_SHARE = 2.0


class LocalEndTrustRegionsOptimizer(GapTrustRegionsOptimizer):
    """:class:`GapTrustRegionsOptimizer` that, once one region is left open and it holds the
    incumbent, gives it every second proposal (its local search refines) and the rest to the global
    search."""

    MIN_OPEN, FINAL_EVERY = 1, 2


class PatientTrustRegionsOptimizer(LocalEndTrustRegionsOptimizer):
    """:class:`LocalEndTrustRegionsOptimizer` whose regions close by their gap only after 20 proposals."""

    SETTINGS = bo_regions.RegionSettings(n_min=20)


class GlobalModelPatientTrustRegionsOptimizer(PatientTrustRegionsOptimizer):
    """:class:`PatientTrustRegionsOptimizer` whose regions are searched with the global GP (all told
    and pending points), expected improvement over the region's own best."""

    GLOBAL_MODEL = True


class GlobalModelLocalEndTrustRegionsOptimizer(LocalEndTrustRegionsOptimizer):
    """:class:`LocalEndTrustRegionsOptimizer` whose regions are searched with the global GP."""

    GLOBAL_MODEL = True


class ThreeGapTrustRegionsOptimizer(GapTrustRegionsOptimizer):
    """:class:`GapTrustRegionsOptimizer` with three regions."""

    SETTINGS = bo_regions.RegionSettings(count=3, n_min=10)


class Until24TrustRegionsOptimizer(TrustRegionsOptimizer):
    """Two regions, closed only by their boxes, for the first 24 model-based proposals; then global."""

    SETTINGS = bo_regions.RegionSettings(budget=24)
    CLOSE_LCB = False


class GlobalLeaderTrustRegionsOptimizer(Until24TrustRegionsOptimizer):
    """:class:`Until24TrustRegionsOptimizer` over 30 proposals, the incumbent's region served by the
    global search."""

    SETTINGS = bo_regions.RegionSettings(budget=30)
    LEADER_GLOBAL = True


VARIANTS: dict[str, type[BayesianOptimizer]] = {
    "default": BayesianOptimizer,
    "lcb": LcbOptimizer,
    "lcb_srinivas": LcbSrinivasOptimizer,
    "restart": RestartOptimizer,
    "restart_early": EarlyRestartOptimizer,
    "yeo_johnson": WarpedOptimizer,
    "box_cox": BoxCoxOptimizer,
    "copula": CopulaOptimizer,
    "yeo_johnson_input_warp": InputWarpedOptimizer,
    "copula_every3": CopulaEvery3Optimizer,
    "copula_until30": CopulaUntil30Optimizer,
    "trust_regions": TrustRegionsOptimizer,
    "trust_regions_gap": GapTrustRegionsOptimizer,
    "trust_regions_lead2": LeadTrustRegionsOptimizer,
    "trust_regions3_gap": ThreeGapTrustRegionsOptimizer,
    "trust_regions_until24": Until24TrustRegionsOptimizer,
    "trust_regions_global_leader": GlobalLeaderTrustRegionsOptimizer,
    "trust_regions_local_end": LocalEndTrustRegionsOptimizer,
    "trust_regions_patient": PatientTrustRegionsOptimizer,
    "trust_regions_patient_global": GlobalModelPatientTrustRegionsOptimizer,
    "trust_regions_local_end_global": GlobalModelLocalEndTrustRegionsOptimizer,
}
"""Strategies by the name ``--variant`` takes."""
