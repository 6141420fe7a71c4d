"""Gaussian-process Bayesian optimization with an ask/tell interface.

The optimizer minimises a black-box function over a box of named parameters
(:class:`Space`). It is used by the tuning loop, but works alone
(``docs/optimizer.md``). Minimising a quadratic bowl with its minimum at (2, 3):

>>> from vpbo.bo import BayesianOptimizer, Dimension, OptimizerConfig, Space
>>> space = Space((Dimension("x1", -5.0, 10.0), Dimension("x2", 0.0, 15.0)))
>>> opt = BayesianOptimizer(space, OptimizerConfig(seed=1))
>>> for _ in range(25):
...     (trial,) = opt.ask()
...     opt.tell(trial, (trial.x[0] - 2.0) ** 2 + (trial.x[1] - 3.0) ** 2)
>>> x_best, y_best = opt.best
>>> bool(y_best < 0.1)
True

Model
-----
Inputs are mapped to the unit cube (log dimensions on a log scale, integer
dimensions onto their grid), outputs are standardised to unit variance and
centred on the GP's constant mean (``constant_mean``: by default its
generalised-least-squares estimate). The surrogate (:mod:`vpbo.bo.gp`) is a
scikit-learn ``GaussianProcessRegressor`` with the kernel ``ConstantKernel *
Matern(nu=2.5, one length scale per dimension) + WhiteKernel``; its
hyperparameters are refitted at every new observation by maximising the
marginal likelihood times a weak Gamma prior on the length scales
(``length_scale_prior``; ``None`` gives plain maximum likelihood), from the
kernel's initial values and ``n_restarts_optimizer`` seeded random restarts.
The likelihood and its gradient are evaluated by a vectorised routine (the
quantity scikit-learn computes, several times faster for ARD kernels at 200
points), handed to scikit-learn as its ``optimizer``. Predictions use the
closed-form posterior of the fitted model.

Acquisition
-----------
Expected improvement (EI) of the latent function, maximised in the numerically
stable log form (:mod:`vpbo.bo.acquisition`): scored on scrambled Sobol
candidates plus Gaussian perturbations around the best observations, then
refined by L-BFGS-B (with the analytic gradient) from the best ``n_refine``
candidates (:mod:`vpbo.bo.proposal`). The first ``probe_budget`` proposals
after the design alternate with local searches in the regions of the
runner-up design points, each over its region's best value, when no
evaluation is pending (``docs/optimizer.md``). Integer dimensions are searched on their
grid: refined points are rounded and their grid neighbours re-scored. A point
already evaluated or pending is never proposed again; the next best distinct
candidate is taken instead.

Failures and pending points
---------------------------
A failed evaluation is told with ``failed=True``, with or without a value (for
the racing objective, ``J_fail``). For the fit, ``failure_handling="clip"``
replaces failed values by the worst successful value, so that a large failure
constant does not dominate the standardisation and distort the model of the
region that matters; ``"raw"`` fits the recorded values. A failure told
without a value is fitted at the worst successful value in either mode.
Points asked but not yet told are pending, identified by the id of the
:class:`~vpbo.bo.trial.Trial` that ``ask`` returned: while proposing, each
pending point enters the fit at the GP posterior mean
(``pending_strategy="kriging_believer"``) or at a constant-liar value
(``liar``: the minimum, mean or maximum of the fitted values), with the
hyperparameters fitted to the told data only.

Determinism
-----------
All randomness is derived from ``config.seed`` and the counts of observations
and pending points, never from hidden state, so
:meth:`BayesianOptimizer.from_observations` rebuilds an optimizer whose next
ask equals that of the uninterrupted one. The expected-improvement target is
the best fitted value (or the best stand-in value of a pending point, if lower).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from scipy.stats import qmc
from threadpoolctl import ThreadpoolController

from vpbo._config import Integer, Range, check_value
from vpbo.bo import proposal
from vpbo.bo.config import OptimizerConfig
from vpbo.bo.gp import Surrogate, clip_failures, fit_surrogate
from vpbo.bo.space import Space
from vpbo.bo.trial import Trial
from vpbo.errors import ConfigError, ParamsError, show

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["BayesianOptimizer", "Trial"]

_DUPLICATE_TOL = 1e-6


def _rng(seed: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=tuple(key)))


_STREAM_DESIGN = 0
_STREAM_FIT = 1
_STREAM_ACQ = 2


def _is_id(value: Any) -> bool:
    return Integer().holds(value)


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
    improvement. Asked points stay pending until told by their trial (or
    until :meth:`forget_pending`).
    """

    def __init__(self, space: Space, config: OptimizerConfig | None = None) -> None:
        self.space = space
        self.config = config if config is not None else OptimizerConfig()
        self._initial = [self.space.validate(p) for p in self.config.initial_points]
        self._X: list[np.ndarray] = []
        self._y: list[float] = []
        self._failed: list[bool] = []
        self._pending: dict[int, np.ndarray] = {}
        self._next_id = 0
        self._model_cache: tuple[int, Surrogate | None] | None = None
        self._threadpools = ThreadpoolController() if self.config.blas_threads > 0 else None

    # -- records ----------------------------------------------------------

    @property
    def X(self) -> np.ndarray:
        """Told parameter vectors, shape ``(n, d)``."""
        if not self._X:
            return np.empty((0, self.space.ndim))
        return np.array(self._X)

    @property
    def y(self) -> np.ndarray:
        """Told values, shape ``(n,)`` (failed ones as told, ``nan`` when told without a value)."""
        return np.array(self._y, dtype=float)

    @property
    def failed(self) -> np.ndarray:
        """Failure flags of the told evaluations, shape ``(n,)`` bool."""
        return np.array(self._failed, dtype=bool)

    @property
    def pending(self) -> np.ndarray:
        """Asked but not yet told parameter vectors, shape ``(p, d)``, in proposal order."""
        if not self._pending:
            return np.empty((0, self.space.ndim))
        return np.array(list(self._pending.values()))

    @property
    def pending_trials(self) -> tuple[Trial, ...]:
        """The pending trials, in proposal order."""
        return tuple(self._trial(i, x) for i, x in self._pending.items())

    @property
    def n_observations(self) -> int:
        """Number of told evaluations."""
        return len(self._y)

    @property
    def best(self) -> tuple[np.ndarray, float]:
        """``(x, y)`` of the best successful evaluation (or of the best failed
        one with a value, when none succeeded); ``x`` has shape ``(d,)``.

        Raises
        ------
        ValueError
            Nothing with a value has been told yet.
        """
        y = self.y
        ok = ~self.failed
        if ok.any():
            pool = np.flatnonzero(ok)
        else:
            pool = np.flatnonzero(np.isfinite(y))
        if pool.size == 0:
            raise ValueError("no observations with a value yet")
        i = int(pool[np.argmin(y[pool])])
        return self._X[i].copy(), float(y[i])

    @property
    def best_params(self) -> dict[str, int | float]:
        """:attr:`best`'s point by name (integer dimensions as ``int``)."""
        return self.space.params(self.best[0])

    # -- ask / tell ---------------------------------------------------------

    def tell(
        self,
        trial: Trial | int | np.ndarray | Sequence[float],
        y: float | None = None,
        failed: bool = False,
    ) -> None:
        """Record an evaluation.

        Parameters
        ----------
        trial
            The :class:`Trial` that :meth:`ask` (or :meth:`add_pending`) returned,
            or its id: the trial stops being pending. A parameter vector, shape
            ``(d,)``, records an evaluation of a point the optimizer did not
            propose (pending trials are left alone).
        y
            Objective value (finite). May be omitted for a failure.
        failed
            Whether the evaluation failed.

        Raises
        ------
        ValueError
            The trial is not pending (told already, forgotten or never asked), a
            successful evaluation has no value, or ``y`` is not finite.
        ParamsError
            A parameter vector that is not a valid point of the space.
        """
        tid: int | None = None
        if isinstance(trial, Trial):
            tid = int(trial.id)
        elif _is_id(trial):
            tid = int(cast(int, trial))
        if tid is not None:
            if tid not in self._pending:
                raise ValueError(f"trial {tid} is not pending (told already, forgotten or never asked)")
            xv = self._pending[tid]
            if isinstance(trial, Trial) and not np.array_equal(trial.x, xv):
                raise ValueError(f"trial {tid} is not this optimizer's: its point differs from the pending one")
        else:
            xv = self.space.validate(cast("np.ndarray | Sequence[float]", trial))
        if y is None:
            if not failed:
                raise ValueError("a successful evaluation needs its value y (a failure may omit it: failed=True)")
            yv = math.nan
        else:
            check_value(y, Range(), "objective value", error=ValueError)
            yv = float(y)
        self._X.append(xv.copy())
        self._y.append(yv)
        self._failed.append(bool(failed))
        if tid is not None:
            del self._pending[tid]
        self._model_cache = None

    def forget_pending(self, trial: Trial | int | None = None) -> None:
        """Drop a pending trial (an evaluation abandoned), or all of them.

        Parameters
        ----------
        trial
            The trial or its id; ``None`` drops every pending trial.

        Raises
        ------
        ValueError
            The trial is not pending.
        """
        if trial is None:
            self._pending.clear()
            return
        tid = int(trial.id) if isinstance(trial, Trial) else int(trial)
        if tid not in self._pending:
            raise ValueError(f"trial {tid} is not pending")
        del self._pending[tid]

    def add_pending(self, x: np.ndarray | Sequence[float]) -> Trial:
        """Mark a point as pending: proposed (by an earlier optimizer on the same observations), not yet told.

        Parameters
        ----------
        x
            Parameter vector, shape ``(d,)``.

        Returns
        -------
        Trial
            The pending trial, to be told like one from :meth:`ask`.

        Raises
        ------
        ParamsError
            ``x`` is not a valid point of the space.
        """
        return self._register(self.space.validate(x))

    def __repr__(self) -> str:
        d = self.space.ndim
        text = (f"BayesianOptimizer({d} dimension{'' if d == 1 else 's'} ({', '.join(self.space.names)}), "
                f"{self.n_observations} observations, {len(self._pending)} pending")
        with contextlib.suppress(ValueError):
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

    def ask(self, n: int = 1) -> list[Trial]:
        """Propose ``n`` new points; they stay pending until told.

        Parameters
        ----------
        n
            Batch size.

        Returns
        -------
        list of Trial
            ``n`` trials with distinct points, none equal to an evaluated or
            pending point.
        """
        check_value(n, Integer(1), "ask n", error=ValueError)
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
        return [self._register(x) for x in batch]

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
        """JSON-ready record of the space, settings, observations and pending trials; :meth:`from_state_dict`
        restores it (a failure told without a value has ``y`` ``null``)."""
        return {
            "space": self.space.to_dict(),
            "config": self.config.to_dict(),
            "X": [[float(v) for v in x] for x in self._X],
            "y": [float(v) if math.isfinite(v) else None for v in self._y],
            "failed": [bool(v) for v in self._failed],
            "pending": [{"id": i, "x": [float(v) for v in x]} for i, x in self._pending.items()],
            "next_id": self._next_id,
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
            if isinstance(p, Mapping):
                tid = p.get("id")
                if not _is_id(tid) or tid in opt._pending:
                    raise ConfigError(f"optimizer state: pending trial id {show(tid)} is not a new integer")
                given = int(cast(int, tid))
                opt._pending[given] = space.validate(cast("np.ndarray | Sequence[float]", p.get("x")))
                opt._next_id = max(opt._next_id, given + 1)
            else:
                opt.add_pending(p)
        next_id = state.get("next_id", opt._next_id)
        if not _is_id(next_id):
            raise ConfigError(f"optimizer state: next_id must be an integer, got {show(next_id)}")
        opt._next_id = max(opt._next_id, int(next_id))
        return opt

    @classmethod
    def from_observations(
        cls,
        space: Space,
        config: OptimizerConfig,
        X: np.ndarray | Sequence[Sequence[float]],
        y: np.ndarray | Sequence[float | None],
        failed: np.ndarray | Sequence[bool] | None = None,
    ) -> BayesianOptimizer:
        """An optimizer that has been told ``X``, ``y`` (in order), with no
        pending points; its next ask equals that of the uninterrupted run.

        Parameters
        ----------
        X
            Parameter vectors, shape ``(n, d)``.
        y
            Values, shape ``(n,)``; ``None`` or ``nan`` for a failure told without one.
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
            missing = yi is None or (isinstance(yi, float) and math.isnan(yi))
            opt.tell(xi_, None if missing else yi, fi)
        return opt

    # -- internals ----------------------------------------------------------

    def _trial(self, tid: int, x: np.ndarray) -> Trial:
        return Trial(tid, x, self.space.params(x))

    def _register(self, x: np.ndarray) -> Trial:
        tid = self._next_id
        self._next_id += 1
        self._pending[tid] = x
        return self._trial(tid, x)

    def _blas_limit(self) -> contextlib.AbstractContextManager[Any]:
        if self._threadpools is not None:  # the libraries inspected once: ms per ask with CasADi loaded
            limiter: contextlib.AbstractContextManager[Any] = self._threadpools.limit(
                limits=self.config.blas_threads, user_api="blas")
            return limiter
        return contextlib.nullcontext()

    def _taken_unit(self, batch: list[np.ndarray]) -> np.ndarray:
        pts = self._X + list(self._pending.values()) + batch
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
        return np.asarray(engine.random_base2(m)[:count], dtype=float)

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

    def _fit_values(self) -> np.ndarray | None:
        """The values the GP is fitted to, or ``None`` when none has a value."""
        failed = self.failed
        ok = ~failed
        y = clip_failures(self.y, failed) if self.config.failure_handling == "clip" else self.y.copy()
        missing = ~np.isfinite(y)
        if missing.any():
            ok_values = y[ok & ~missing]
            pool = ok_values if ok_values.size else y[~missing]
            if pool.size == 0:
                return None
            y[missing] = pool.max()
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
        if y is None:
            return None
        seed = int(_rng(self.config.seed, _STREAM_FIT, n).integers(2**31 - 1))
        return fit_surrogate(self.space.to_unit(self.X), y, self.config, seed)

    def _propose(
        self, model: Surrogate, batch: list[np.ndarray], index: int, taken: np.ndarray
    ) -> np.ndarray:
        pend = list(self._pending.values()) + batch
        Up = self.space.to_unit(np.array(pend)) if pend else np.empty((0, self.space.ndim))
        post, best = proposal.pending_posterior(model, Up, self.config.pending_strategy, self.config.liar)
        xi = self.config.xi / model.y_std
        rng = _rng(self.config.seed, _STREAM_ACQ, index)
        n_design = len(self._initial) + self.config.n_initial
        slot = proposal.probe_slot(index - n_design, self.config.probe_budget, self.config.probe_regions)
        if slot and not pend:  # a probe needs the result of the one before it
            cfg = self.config
            cand, scores = proposal.probe(self.space, model, post, n_told=len(self._y), n_design=n_design,
                                          region=slot, regions=cfg.probe_regions, xi=xi, n=2 * cfg.n_candidates,
                                          k=cfg.n_refine, rng=rng)
            for i in np.argsort(-scores, kind="stable"):
                if not self._is_taken(cand[i], taken):
                    return self.space.from_unit(cand[i])
        cand = proposal.candidates(self.space, model, len(self._y), self.config.n_candidates, rng)
        scores = proposal.score(post, cand, best, xi)
        pool = [cand]
        pool_scores = [scores]
        refined = proposal.refine(self.space, post, cand=cand, scores=scores, best=best, xi=xi,
                                  k=self.config.n_refine)
        if refined.shape[0]:
            pool.append(refined)
            pool_scores.append(proposal.score(post, refined, best, xi))
        allc = np.vstack(pool)
        alls = np.concatenate(pool_scores)
        for i in np.argsort(-alls, kind="stable"):
            u = allc[i]
            if not self._is_taken(u, taken):
                return self.space.from_unit(u)
        return self._space_filling_point(index, taken)
