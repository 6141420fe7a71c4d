"""Gaussian-process Bayesian optimization with an ask/tell interface.

The optimizer minimises a black-box function over a box of named parameters
(:class:`Space`). It is used by the tuning loop, but works alone::

    space = Space((Dimension("x1", -5.0, 10.0), Dimension("x2", 0.0, 15.0)))
    opt = BayesianOptimizer(space, OptimizerConfig(seed=1))
    for _ in range(60):
        (x,) = opt.ask()
        opt.tell(x, f(x))
    x_best, y_best = opt.best

Model
-----
Inputs are mapped to the unit cube (log dimensions on a log scale, integer
dimensions onto their grid), outputs are standardised to zero mean and unit
variance. The surrogate (:mod:`vpbo.bo.gp`) is a scikit-learn ``GaussianProcessRegressor``
with the kernel ``ConstantKernel * Matern(nu=2.5, one length scale per dimension)
+ WhiteKernel``; its hyperparameters are refitted at every new observation
by maximising the marginal likelihood times a weak Gamma prior on the length
scales (``length_scale_prior``; ``None`` gives plain maximum likelihood),
from the kernel's initial values and ``n_restarts_optimizer`` seeded random
restarts. The likelihood and its gradient are evaluated by a vectorised
routine (the quantity scikit-learn computes, several times faster for ARD
kernels at 200 points), handed to scikit-learn as its ``optimizer``.
Predictions use the closed-form posterior of the fitted model.

Acquisition
-----------
Expected improvement (EI) of the latent function, maximised in the numerically
stable log form (:mod:`vpbo.bo.acquisition`): scored on scrambled Sobol candidates plus Gaussian
perturbations around the best observations, then refined by L-BFGS-B (with
the analytic gradient) from the best ``n_refine`` candidates. Integer
dimensions are searched on their grid: refined points are rounded and their
grid neighbours re-scored. A point already evaluated or pending is never
proposed again; the next best distinct candidate is taken instead.

Failures and batches
--------------------
A failed evaluation is recorded with the value it was told (for the racing
objective, ``J_fail``). For the fit, ``failure_handling="clip"`` replaces
failed values by the worst successful value, so that a large failure
constant does not dominate the standardisation and distort the model of the
region that matters; ``"raw"`` fits the recorded values. Points asked but not
yet told are pending: while proposing the rest of a batch, each pending point
enters the fit with a constant-liar value (``liar``: the minimum, mean or
maximum of the fitted values) or, for ``pending_strategy="kriging_believer"``,
with the GP posterior mean, both with the hyperparameters fitted to the told
data only.

Determinism
-----------
All randomness is derived from ``config.seed`` and the counts of observations
and pending points, never from hidden state, so
:meth:`BayesianOptimizer.from_observations` rebuilds an optimizer whose next
ask equals that of the uninterrupted one. The expected-improvement target is
the best fitted value (or the best lie of a pending point, if lower).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.optimize import minimize
from scipy.stats import qmc
from threadpoolctl import threadpool_limits

from vpbo.bo.acquisition import log_expected_improvement, log_expected_improvement_grad
from vpbo.bo.config import OptimizerConfig
from vpbo.bo.gp import Posterior, Surrogate, fit_surrogate
from vpbo.bo.space import Space
from vpbo.errors import ConfigError, ParamsError, show

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["BayesianOptimizer"]

_DUPLICATE_TOL = 1e-6


def _rng(seed: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=tuple(key)))


_STREAM_DESIGN = 0
_STREAM_FIT = 1
_STREAM_ACQ = 2


class BayesianOptimizer:
    """GP-EI Bayesian optimizer with an ask/tell interface (minimisation).

    Parameters
    ----------
    space
        The search space (``d`` dimensions).
    config
        Settings; see :class:`OptimizerConfig`.

    Notes
    -----
    ``ask`` proposes first the ``config.initial_points``, then ``n_initial``
    points of a scrambled Sobol design, then maximisers of expected
    improvement. Asked points stay pending until told (or until
    :meth:`forget_pending`).
    """

    def __init__(self, space: Space, config: OptimizerConfig | None = None) -> None:
        self.space = space
        self.config = config if config is not None else OptimizerConfig()
        self._initial = [self.space.validate(p) for p in self.config.initial_points]
        self._X: list[np.ndarray] = []
        self._y: list[float] = []
        self._failed: list[bool] = []
        self._pending: list[np.ndarray] = []
        self._model_cache: tuple[int, Surrogate | None] | None = None

    # -- records ----------------------------------------------------------

    @property
    def X(self) -> np.ndarray:
        """Told parameter vectors, shape ``(n, d)``."""
        if not self._X:
            return np.empty((0, self.space.ndim))
        return np.array(self._X)

    @property
    def y(self) -> np.ndarray:
        """Told values, shape ``(n,)`` (failed ones as told, e.g. ``J_fail``)."""
        return np.array(self._y, dtype=float)

    @property
    def failed(self) -> np.ndarray:
        """Failure flags of the told evaluations, shape ``(n,)`` bool."""
        return np.array(self._failed, dtype=bool)

    @property
    def pending(self) -> np.ndarray:
        """Asked but not yet told parameter vectors, shape ``(p, d)``."""
        if not self._pending:
            return np.empty((0, self.space.ndim))
        return np.array(self._pending)

    @property
    def n_observations(self) -> int:
        """Number of told evaluations."""
        return len(self._y)

    @property
    def best(self) -> tuple[np.ndarray, float]:
        """``(x, y)`` of the best successful evaluation (or of the best overall
        when none succeeded); ``x`` has shape ``(d,)``.

        Raises
        ------
        ValueError
            Nothing has been told yet.
        """
        if not self._y:
            raise ValueError("no observations yet")
        y = self.y
        ok = ~self.failed
        pool = np.flatnonzero(ok) if ok.any() else np.arange(len(y))
        i = int(pool[np.argmin(y[pool])])
        return self._X[i].copy(), float(y[i])

    # -- ask / tell ---------------------------------------------------------

    def tell(self, x: np.ndarray | Sequence[float], y: float, failed: bool = False) -> None:
        """Record an evaluation.

        Parameters
        ----------
        x
            Parameter vector, shape ``(d,)``; removed from the pending points
            if it is one of them.
        y
            Objective value (finite; for a failure, the failure value).
        failed
            Whether the evaluation failed.

        Raises
        ------
        ParamsError
            ``x`` is not a valid point of the space.
        ValueError
            ``y`` is not a finite number.
        """
        xv = self.space.validate(x)
        yv = float(y)
        if not math.isfinite(yv):
            raise ValueError(f"objective value must be finite, got {show(y)}")
        self._X.append(xv)
        self._y.append(yv)
        self._failed.append(bool(failed))
        if self._pending:
            u = self.space.to_unit(xv[None, :])
            P = self.space.to_unit(np.array(self._pending))
            hit = np.flatnonzero(np.max(np.abs(P - u), axis=1) <= _DUPLICATE_TOL)
            if hit.size:
                del self._pending[int(hit[0])]
        self._model_cache = None

    def forget_pending(self) -> None:
        """Drop all pending points (e.g. evaluations that were abandoned)."""
        self._pending.clear()

    def add_pending(self, x: np.ndarray | Sequence[float]) -> None:
        """Mark a point as pending: proposed (by an earlier optimizer on the same observations), not yet told.

        Parameters
        ----------
        x
            Parameter vector, shape ``(d,)``.

        Raises
        ------
        ParamsError
            ``x`` is not a valid point of the space.
        """
        self._pending.append(self.space.validate(x))

    def __repr__(self) -> str:
        d = self.space.ndim
        text = (f"BayesianOptimizer({d} dimension{'' if d == 1 else 's'} ({', '.join(self.space.names)}), "
                f"{self.n_observations} observations, {len(self._pending)} pending")
        if self._y:
            _, y_best = self.best
            text += f", best y {y_best:.6g}"
        return text + ")"

    def plot(self, ax: Axes | None = None, *, title: str | None = None) -> Axes:
        """Draw the told values in order and the best successful value so far.

        Parameters
        ----------
        ax
            Axes to draw onto; a new pyplot figure when ``None``.
        title
            Axes title.

        Returns
        -------
        matplotlib.axes.Axes
            Observation number (1-based) against the told value
            (:func:`vpbo.viz.tuning.plot_convergence`).
        """
        from vpbo.viz.figure import axes_for
        from vpbo.viz.tuning import plot_convergence

        return plot_convergence(self.y, self.failed, axes_for(ax, (7.0, 4.2), pyplot=True), title, ylabel="y")

    def ask(self, n: int = 1) -> list[np.ndarray]:
        """Propose ``n`` new points; they stay pending until told.

        Parameters
        ----------
        n
            Batch size.

        Returns
        -------
        ``n`` distinct parameter vectors, each of shape ``(d,)``, none equal
        to an evaluated or pending point.
        """
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"ask needs n >= 1, got {show(n)}")
        batch: list[np.ndarray] = []
        model: Surrogate | None = None
        model_ready = False
        with self._blas_limit():
            for _ in range(n):
                index = len(self._X) + len(self._pending) + len(batch)
                taken = self._taken_unit(batch)
                x = self._design_point(index, taken)
                if x is None:
                    if not model_ready:
                        model = self._model()
                        model_ready = True
                    if model is None:
                        x = self._space_filling_point(index, taken)
                    else:
                        x = self._propose(model, batch, index, taken)
                batch.append(x)
        self._pending.extend(batch)
        return [b.copy() for b in batch]

    def predict(self, X: np.ndarray | Sequence[Any]) -> tuple[np.ndarray, np.ndarray]:
        """Posterior of the objective given the told evaluations.

        Parameters
        ----------
        X
            Parameter vectors, shape ``(m, d)``.

        Returns
        -------
        ``(mean, std)``, each of shape ``(m,)``, in the objective's unit; the
        standard deviation is that of the latent function (no noise). The
        model is fitted to the values as transformed by ``failure_handling``.

        Raises
        ------
        ValueError
            Fewer than two distinct fitted values have been told.
        """
        A = np.atleast_2d(np.asarray(X, dtype=float))
        with self._blas_limit():
            model = self._model()
            if model is None:
                raise ValueError("the model needs at least two distinct observed values")
            mu, var = model.posterior.mean_var(self.space.to_unit(A))
        return model.y_mean + model.y_std * mu, model.y_std * np.sqrt(var)

    # -- persistence --------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """JSON-ready record of the space, settings, observations and pending
        points; :meth:`from_state_dict` restores it."""
        return {
            "space": self.space.to_dict(),
            "config": self.config.to_dict(),
            "X": [[float(v) for v in x] for x in self._X],
            "y": [float(v) for v in self._y],
            "failed": [bool(v) for v in self._failed],
            "pending": [[float(v) for v in x] for x in self._pending],
        }

    @classmethod
    def from_state_dict(cls, state: Mapping[str, Any]) -> BayesianOptimizer:
        """Rebuild an optimizer from :meth:`state_dict` output."""
        try:
            space = Space.from_dict(state["space"], "state: space")
            config = OptimizerConfig.from_dict(state["config"], "state: config")
            X, y, failed = state["X"], state["y"], state["failed"]
            pending = state.get("pending", [])
        except KeyError as exc:
            raise ConfigError(f"optimizer state: missing key {show(exc.args[0])}") from None
        opt = cls.from_observations(space, config, X, y, failed)
        for p in pending:
            opt._pending.append(space.validate(p))
        return opt

    @classmethod
    def from_observations(
        cls,
        space: Space,
        config: OptimizerConfig,
        X: np.ndarray | Sequence[Sequence[float]],
        y: np.ndarray | Sequence[float],
        failed: np.ndarray | Sequence[bool] | None = None,
    ) -> BayesianOptimizer:
        """An optimizer that has been told ``X``, ``y`` (in order), with no
        pending points; its next ask equals that of the uninterrupted run.

        Parameters
        ----------
        X
            Parameter vectors, shape ``(n, d)``.
        y
            Values, shape ``(n,)``.
        failed
            Failure flags, shape ``(n,)``; all ``False`` when omitted.
        """
        opt = cls(space, config)
        Xa = list(X)
        ya = list(y)
        fa = [False] * len(ya) if failed is None else [bool(f) for f in failed]
        if not (len(Xa) == len(ya) == len(fa)):
            raise ValueError(
                f"X, y and failed must have the same length, got {len(Xa)}, {len(ya)}, {len(fa)}"
            )
        for xi_, yi, fi in zip(Xa, ya, fa, strict=True):
            opt.tell(xi_, yi, fi)
        return opt

    # -- internals ----------------------------------------------------------

    def _blas_limit(self) -> contextlib.AbstractContextManager[Any]:
        if self.config.blas_threads > 0:
            return threadpool_limits(limits=self.config.blas_threads, user_api="blas")
        return contextlib.nullcontext()

    def _taken_unit(self, batch: list[np.ndarray]) -> np.ndarray:
        pts = self._X + self._pending + batch
        if not pts:
            return np.empty((0, self.space.ndim))
        return self.space.to_unit(np.array(pts))

    @staticmethod
    def _is_taken(u: np.ndarray, taken: np.ndarray) -> bool:
        if taken.shape[0] == 0:
            return False
        return bool(np.any(np.max(np.abs(taken - u[None, :]), axis=1) <= _DUPLICATE_TOL))

    def _sobol_unit(self, count: int) -> np.ndarray:
        m = max(0, math.ceil(math.log2(max(count, 1))))
        seed = _rng(self.config.seed, _STREAM_DESIGN)
        engine = qmc.Sobol(self.space.ndim, scramble=True, seed=seed)
        return engine.random_base2(m)[:count]

    def _design_point(self, index: int, taken: np.ndarray) -> np.ndarray | None:
        """The ``index``-th point of the initial design, or ``None`` past it."""
        n_init = len(self._initial)
        if index < n_init:
            return self._initial[index].copy()
        k = index - n_init
        if k >= self.config.n_initial:
            return None
        U = self._sobol_unit(self.config.n_initial)
        x = self.space.from_unit(U[k])
        u = self.space.to_unit(x)
        if self._is_taken(u, taken):
            return self._space_filling_point(index, taken)
        return x

    def _space_filling_point(self, index: int, taken: np.ndarray) -> np.ndarray:
        """A quasi-random point distinct from ``taken`` (model-free fallback)."""
        start = self.config.n_initial + index
        count = start + 64
        U = self.space.snap_unit(self._sobol_unit(count))
        for u in U[start:]:
            if not self._is_taken(u, taken):
                return self.space.from_unit(u)
        rng = _rng(self.config.seed, _STREAM_ACQ, index)
        for _ in range(1000):
            u = self.space.snap_unit(rng.random((1, self.space.ndim)))[0]
            if not self._is_taken(u, taken):
                return self.space.from_unit(u)
        raise ParamsError("the search space has no untried point left")

    def _fit_values(self) -> np.ndarray:
        y = self.y
        failed = self.failed
        if self.config.failure_handling == "clip" and failed.any():
            ok = ~failed
            if ok.sum() >= 2:
                y = y.copy()
                y[failed] = y[ok].max()
        return y

    def _model(self) -> Surrogate | None:
        n = len(self._y)
        if self._model_cache is not None and self._model_cache[0] == n:
            return self._model_cache[1]
        model = self._fit()
        self._model_cache = (n, model)
        return model

    def _fit(self) -> Surrogate | None:
        n = len(self._y)
        if n < 2:
            return None
        y = self._fit_values()
        seed = int(_rng(self.config.seed, _STREAM_FIT, n).integers(2**31 - 1))
        return fit_surrogate(self.space.to_unit(self.X), y, self.config, seed)

    def _liar_posterior(
        self, model: Surrogate, batch: list[np.ndarray]
    ) -> tuple[Posterior, float]:
        """Posterior with the pending points at their lies, and the incumbent."""
        best = float(model.y_fit.min())
        pend = self._pending + batch
        if not pend:
            return model.posterior, best
        Up = self.space.to_unit(np.array(pend))
        if self.config.pending_strategy == "kriging_believer":
            lies = model.posterior.mean_var(Up)[0]
        else:
            fn = {"min": np.min, "mean": np.mean, "max": np.max}[self.config.liar]
            lies = np.full(len(pend), float(fn(model.y_fit)))
        post = model.posterior.condition(Up, lies, model.y_fit)
        return post, min(best, float(lies.min()))

    def _propose(
        self, model: Surrogate, batch: list[np.ndarray], index: int, taken: np.ndarray
    ) -> np.ndarray:
        post, best = self._liar_posterior(model, batch)
        xi = self.config.xi / model.y_std
        rng = _rng(self.config.seed, _STREAM_ACQ, index)
        cand = self._candidates(model, rng)
        scores = self._score(post, cand, best, xi)
        pool = [cand]
        pool_scores = [scores]
        refined = self._refine(post, cand, scores, best, xi)
        if refined.shape[0]:
            pool.append(refined)
            pool_scores.append(self._score(post, refined, best, xi))
        allc = np.vstack(pool)
        alls = np.concatenate(pool_scores)
        for i in np.argsort(-alls, kind="stable"):
            u = allc[i]
            if not self._is_taken(u, taken):
                return self.space.from_unit(u)
        return self._space_filling_point(index, taken)

    def _candidates(self, model: Surrogate, rng: np.random.Generator) -> np.ndarray:
        d = self.space.ndim
        n = self.config.n_candidates
        engine = qmc.Sobol(d, scramble=True, seed=rng)
        m = max(0, math.ceil(math.log2(n)))
        glob = engine.random_base2(m)[:n]
        X = model.posterior.X[: len(self._y)]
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
        return self.space.snap_unit(np.vstack([glob, local]))

    @staticmethod
    def _score(post: Posterior, U: np.ndarray, best: float, xi: float) -> np.ndarray:
        mu, var = post.mean_var(U)
        return log_expected_improvement(mu, np.sqrt(var), best, xi)

    def _refine(
        self, post: Posterior, cand: np.ndarray, scores: np.ndarray, best: float, xi: float
    ) -> np.ndarray:
        k = self.config.n_refine
        if k == 0:
            return np.empty((0, self.space.ndim))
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

        bounds = [(0.0, 1.0)] * self.space.ndim
        out = []
        for s in starts:
            res = minimize(
                negative, s, jac=True, method="L-BFGS-B", bounds=bounds,
                options={"maxiter": 200},
            )
            u = np.clip(np.asarray(res.x, dtype=float), 0.0, 1.0)
            out.append(u)
        U = np.array(out)
        int_dims = [j for j, dim in enumerate(self.space.dims) if dim.integer]
        if not int_dims:
            return U
        grid = [self.space.snap_unit(U)]
        for j in int_dims:
            dim = self.space.dims[j]
            n_steps = (dim.high - dim.low) / dim.step
            for rounding in (np.floor, np.ceil):
                V = U.copy()
                V[:, j] = rounding(V[:, j] * n_steps) / n_steps
                grid.append(self.space.snap_unit(V))
        return np.vstack(grid)
