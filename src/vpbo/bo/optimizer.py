"""Gaussian-process Bayesian optimization with an ask/tell interface.

The optimizer minimises a black-box function over a box of named parameters
(:class:`Space`). It is used by the tuning loop, but works alone::

    opt = BayesianOptimizer(Space.paper_default(), OptimizerConfig(seed=1))
    for _ in range(60):
        (x,) = opt.ask()
        opt.tell(x, f(x))
    x_best, y_best = opt.best

Model
-----
Inputs are mapped to the unit cube (log dimensions on a log scale, integer
dimensions onto their grid), outputs are standardised to zero mean and unit
variance. The surrogate is a scikit-learn ``GaussianProcessRegressor`` with
the kernel ``ConstantKernel * Matern(nu=2.5, one length scale per dimension)
+ WhiteKernel``; its hyperparameters are refitted at every new observation
by maximising the marginal likelihood times a weak Gamma prior on the length
scales (``length_scale_prior``; ``None`` gives plain maximum likelihood),
from the kernel's initial values and ``n_restarts_optimizer`` seeded random
restarts. The likelihood and its gradient are evaluated by a vectorised
routine of this module (the quantity scikit-learn computes, about eight
times faster for ARD kernels at 200 points), handed to scikit-learn as its
``optimizer``. Predictions use the closed-form posterior of the fitted model.

Acquisition
-----------
Expected improvement (EI) of the latent function, maximised in the numerically
stable log form: scored on scrambled Sobol candidates plus Gaussian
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
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.linalg import cho_solve, cholesky, solve_triangular
from scipy.linalg.lapack import dpotrf, dpotri, dpotrs
from scipy.optimize import minimize
from scipy.special import erfcx, log_ndtr
from scipy.stats import qmc
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel
from threadpoolctl import threadpool_limits

from vpbo._config import from_mapping
from vpbo.errors import ConfigError, ParamsError

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = [
    "BayesianOptimizer",
    "Dimension",
    "OptimizerConfig",
    "Space",
    "convergence_iteration",
    "log_expected_improvement",
]

PAPER_THETA_NAMES: tuple[str, ...] = (
    "N_p", "q_v", "gamma", "q_con", "q_lag", "q_dv", "q_ddelta", "q_dvp", "xi",
)
"""Names of the nine planner parameters theta, in the paper's order."""

PAPER_THETA_LOWER: tuple[float, ...] = (0.1, 1.0, 1.0, 1.0, 1.0, 0.1, 1.0, 1.0, 0.01)
"""Lower bounds of theta from the paper's Experimental section."""

PAPER_THETA_UPPER: tuple[float, ...] = (1.0, 50.0, 10.0, 10.0, 10.0, 20.0, 50.0, 20.0, 0.4)
"""Upper bounds of theta from the paper's Experimental section."""

_SQRT5 = math.sqrt(5.0)
_LOG_2PI_HALF = 0.5 * math.log(2.0 * math.pi)
_LOG_PI_2_HALF = 0.5 * math.log(math.pi / 2.0)
_DUPLICATE_TOL = 1e-6
_VAR_FLOOR = 1e-12


# ---------------------------------------------------------------------------
# Search space
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Dimension:
    """One named, bounded parameter.

    Attributes
    ----------
    name
        Parameter name (unique within a :class:`Space`).
    low, high
        Bounds, ``low < high``, in the parameter's own unit.
    integer
        Integer parameter searched on the grid ``low, low + step, ..., high``.
    log
        Search on a logarithmic scale (requires ``low > 0``; not combinable
        with ``integer``).
    step
        Grid spacing of an integer dimension (``high - low`` must be a
        multiple of it); must stay 1 for continuous dimensions.
    """

    name: str
    low: float
    high: float
    integer: bool = False
    log: bool = False
    step: int = 1

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"dimension name must be a non-empty string, got {self.name!r}")
        for attr in ("low", "high"):
            value = getattr(self, attr)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"dimension {self.name}: {attr} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ConfigError(f"dimension {self.name}: {attr} must be finite, got {value!r}")
        if not self.low < self.high:
            raise ConfigError(
                f"dimension {self.name}: low ({self.low}) must be below high ({self.high})"
            )
        if self.log and self.low <= 0.0:
            raise ConfigError(f"dimension {self.name}: a log dimension needs low > 0")
        if self.integer:
            if self.log:
                raise ConfigError(f"dimension {self.name}: integer dimensions cannot be log")
            if float(self.low) != round(self.low) or float(self.high) != round(self.high):
                raise ConfigError(f"dimension {self.name}: integer bounds must be integers")
            if isinstance(self.step, bool) or not isinstance(self.step, int) or self.step < 1:
                raise ConfigError(f"dimension {self.name}: step must be an integer >= 1")
            if round(self.high - self.low) % self.step != 0:
                raise ConfigError(
                    f"dimension {self.name}: high - low ({self.high - self.low:g}) is not a "
                    f"multiple of step ({self.step})"
                )
        elif self.step != 1:
            raise ConfigError(f"dimension {self.name}: step applies to integer dimensions only")

    @property
    def grid(self) -> np.ndarray | None:
        """Grid values of an integer dimension, shape ``(k,)``; ``None`` otherwise."""
        if not self.integer:
            return None
        return np.arange(round(self.low), round(self.high) + 1, self.step, dtype=float)


@dataclass(frozen=True)
class Space:
    """A box of named parameters, mapped to and from the unit cube.

    Attributes
    ----------
    dims
        The dimensions, in the order of the parameter vector.
    """

    dims: tuple[Dimension, ...]

    def __post_init__(self) -> None:
        dims = tuple(self.dims)
        if not dims:
            raise ConfigError("a search space needs at least one dimension")
        for d in dims:
            if not isinstance(d, Dimension):
                raise ConfigError(f"space dimensions must be Dimension objects, got {d!r}")
        names = [d.name for d in dims]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ConfigError(f"duplicate dimension name {dup[0]!r}")
        object.__setattr__(self, "dims", dims)

    def __len__(self) -> int:
        return len(self.dims)

    @property
    def ndim(self) -> int:
        """Number of dimensions ``d``."""
        return len(self.dims)

    @property
    def names(self) -> tuple[str, ...]:
        """Dimension names, length ``d``."""
        return tuple(d.name for d in self.dims)

    @property
    def bounds(self) -> np.ndarray:
        """Bounds ``[[low, high], ...]``, shape ``(d, 2)``."""
        return np.array([[d.low, d.high] for d in self.dims], dtype=float)

    def _as_2d(self, X: np.ndarray | Sequence[Any], what: str) -> tuple[np.ndarray, bool]:
        A = np.asarray(X, dtype=float)
        one = A.ndim == 1
        A = np.atleast_2d(A)
        if A.ndim != 2 or A.shape[1] != self.ndim:
            raise ParamsError(
                f"{what}: expected shape (n, {self.ndim}), got {np.shape(X)}"
            )
        return A, one

    def to_unit(self, X: np.ndarray | Sequence[Any]) -> np.ndarray:
        """Map parameter vectors to the unit cube.

        Parameters
        ----------
        X
            Parameter vectors, shape ``(n, d)`` (or ``(d,)``), in the
            dimensions' own units.

        Returns
        -------
        Unit-cube coordinates, same shape as ``X``. Log dimensions map
        ``log(x)`` linearly, the others ``x``.
        """
        A, one = self._as_2d(X, "to_unit")
        U = np.empty_like(A)
        for j, d in enumerate(self.dims):
            if d.log:
                U[:, j] = (np.log(A[:, j]) - math.log(d.low)) / (math.log(d.high) - math.log(d.low))
            else:
                U[:, j] = (A[:, j] - d.low) / (d.high - d.low)
        return U[0] if one else U

    def from_unit(self, U: np.ndarray | Sequence[Any]) -> np.ndarray:
        """Map unit-cube coordinates to parameter vectors.

        Parameters
        ----------
        U
            Coordinates, shape ``(n, d)`` (or ``(d,)``); values are clipped to
            ``[0, 1]``.

        Returns
        -------
        Parameter vectors, same shape as ``U``, inside the bounds; integer
        dimensions are rounded onto their grid.
        """
        A, one = self._as_2d(U, "from_unit")
        A = np.clip(A, 0.0, 1.0)
        X = np.empty_like(A)
        for j, d in enumerate(self.dims):
            if d.log:
                X[:, j] = np.exp(math.log(d.low) + A[:, j] * (math.log(d.high) - math.log(d.low)))
            elif d.integer:
                k = np.round(A[:, j] * (d.high - d.low) / d.step)
                X[:, j] = d.low + k * d.step
            else:
                X[:, j] = d.low + A[:, j] * (d.high - d.low)
            X[:, j] = np.clip(X[:, j], d.low, d.high)
        return X[0] if one else X

    def snap_unit(self, U: np.ndarray) -> np.ndarray:
        """Round unit coordinates so that integer dimensions sit on their grid.

        Parameters
        ----------
        U
            Coordinates, shape ``(n, d)``.

        Returns
        -------
        Coordinates, shape ``(n, d)``, clipped to ``[0, 1]``; continuous
        dimensions are unchanged.
        """
        A = np.clip(np.asarray(U, dtype=float), 0.0, 1.0)
        idx = [j for j, d in enumerate(self.dims) if d.integer]
        if idx:
            A = A.copy()
            for j in idx:
                d = self.dims[j]
                n_steps = (d.high - d.low) / d.step
                A[:, j] = np.round(A[:, j] * n_steps) / n_steps
        return A

    def validate(self, x: np.ndarray | Sequence[Any]) -> np.ndarray:
        """Check one parameter vector.

        Parameters
        ----------
        x
            Parameter vector, shape ``(d,)``.

        Returns
        -------
        The vector as a float array, shape ``(d,)``.

        Raises
        ------
        ParamsError
            Wrong length, a non-finite value, a value out of bounds, or an
            integer dimension off its grid; the message names the dimension.
        """
        try:
            a = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            raise ParamsError(f"parameter vector is not numeric: {x!r}") from None
        if a.ndim != 1 or a.shape[0] != self.ndim:
            raise ParamsError(
                f"parameter vector must have {self.ndim} values ({', '.join(self.names)}), "
                f"got shape {a.shape}"
            )
        for j, d in enumerate(self.dims):
            v = float(a[j])
            if not math.isfinite(v):
                raise ParamsError(f"parameter {d.name}: must be finite, got {v}")
            tol = 1e-9 * max(1.0, abs(d.high - d.low))
            if v < d.low - tol or v > d.high + tol:
                raise ParamsError(f"parameter {d.name} = {v:g} is outside [{d.low:g}, {d.high:g}]")
            if d.integer:
                k = (v - d.low) / d.step
                if abs(k - round(k)) > 1e-9:
                    raise ParamsError(
                        f"parameter {d.name} = {v:g} is not on its grid "
                        f"({d.low:g}, {d.low + d.step:g}, ..., {d.high:g})"
                    )
        return a.copy()

    def contains(self, x: np.ndarray | Sequence[Any]) -> bool:
        """Whether ``x`` (shape ``(d,)``) passes :meth:`validate`."""
        try:
            self.validate(x)
        except ParamsError:
            return False
        return True

    @classmethod
    def paper_default(cls) -> Space:
        """The paper's nine-dimensional theta with its bounds.

        The first dimension ``N_p`` is the continuous horizon multiplier in
        ``[0.1, 1]`` (the planner uses ``floor(N_p * D_ref)`` stages).
        """
        return cls(
            tuple(
                Dimension(n, lo, hi)
                for n, lo, hi in zip(
                    PAPER_THETA_NAMES, PAPER_THETA_LOWER, PAPER_THETA_UPPER, strict=True
                )
            )
        )

    def with_horizon(self, n_min: int, n_max: int, step: int = 1) -> Space:
        """Replace dimension 0 by an integer horizon ``N_p`` in stages.

        Parameters
        ----------
        n_min, n_max
            Smallest and largest horizon [stages].
        step
            Grid spacing [stages]; ``n_max - n_min`` must be a multiple.
        """
        dim = Dimension("N_p", float(n_min), float(n_max), integer=True, step=int(step))
        return Space((dim,) + self.dims[1:])

    def with_dimension(self, dim: Dimension) -> Space:
        """Replace the dimension of the same name by ``dim``."""
        if dim.name not in self.names:
            raise ConfigError(f"no dimension named {dim.name!r} (have {', '.join(self.names)})")
        return Space(tuple(dim if d.name == dim.name else d for d in self.dims))

    def to_mapping(self) -> dict[str, Any]:
        """Plain mapping accepted by :meth:`from_mapping` (JSON/YAML-ready)."""
        return {"dims": [asdict(d) for d in self.dims]}

    @classmethod
    def from_mapping(cls, data: Any, source: str = "space") -> Space:
        """Build a space from ``{"dims": [{"name", "low", "high", ...}, ...]}``.

        Unknown keys, missing fields and invalid bounds raise
        :class:`~vpbo.errors.ConfigError` naming ``source``.
        """
        if not isinstance(data, Mapping):
            raise ConfigError(f"{source}: expected a mapping with key 'dims'")
        unknown = sorted(set(map(str, data)) - {"dims"})
        if unknown:
            raise ConfigError(f"{source}: unknown key {unknown[0]!r} (allowed: dims)")
        raw = data.get("dims")
        if not isinstance(raw, list | tuple) or not raw:
            raise ConfigError(f"{source}: dims must be a non-empty list")
        return cls(dimensions_from_list(raw, source))


# ---------------------------------------------------------------------------
# Settings
# ---------------------------------------------------------------------------

_FAILURE_HANDLING = ("clip", "raw")
_PENDING = ("constant_liar", "kriging_believer")
_LIARS = ("min", "mean", "max")


def dimensions_from_list(raw: Sequence[Any], source: str = "space") -> tuple[Dimension, ...]:
    """Strictly parse a list of dimension mappings (``name``, ``low``, ``high``, ...)."""
    dims = []
    for i, item in enumerate(raw):
        where = f"{source}: dims[{i}]"
        if not isinstance(item, Mapping):
            raise ConfigError(f"{where}: expected a mapping")
        for key in ("name", "low", "high"):
            if key not in item:
                raise ConfigError(f"{where}: missing key {key!r}")
        dims.append(from_mapping(Dimension, item, where))
    return tuple(dims)


@dataclass(frozen=True)
class OptimizerConfig:
    """Settings of :class:`BayesianOptimizer`.

    Attributes
    ----------
    n_initial
        Size of the scrambled Sobol initial design (after ``initial_points``).
    seed
        Seed of every random choice (design, GP restarts, candidates).
    n_candidates
        Quasi-random candidates scored per proposal; as many again are drawn
        around the best observations.
    n_restarts_optimizer
        Random restarts of the GP hyperparameter fit.
    n_refine
        L-BFGS-B refinements of the acquisition, from the best candidates.
    failure_handling
        ``"clip"`` fits failed evaluations at the worst successful value,
        ``"raw"`` at the value told.
    pending_strategy
        ``"constant_liar"`` or ``"kriging_believer"`` for pending points.
    liar
        Constant-liar value: ``"min"``, ``"mean"`` or ``"max"`` of the fitted
        values.
    xi
        Expected-improvement jitter in units of the objective: the
        improvement is counted from ``best - xi``.
    initial_points
        Known parameter vectors evaluated first, each of length ``d``.
    length_scale_bounds
        Bounds of the Matern length scales on the unit cube.
    noise_bounds
        Bounds of the white-noise variance relative to the standardised
        output variance.
    amplitude_bounds
        Bounds of the constant kernel (signal variance, standardised).
    blas_threads
        BLAS threads used while fitting and proposing (``0`` leaves the
        process setting alone). The matrices are small, and one thread
        avoids the large slow-downs of threaded BLAS on a busy machine; the
        thread count also changes round-off, so keep it fixed for runs that
        must reproduce each other.
    length_scale_prior
        ``(shape, rate)`` of a Gamma prior on every length scale (unit-cube
        coordinates; mode ``(shape - 1) / rate``), making the fit a MAP
        estimate; ``None`` for plain maximum likelihood. The default
        ``(3, 6)`` (mode 1/3) stops early fits from declaring a dimension
        irrelevant (length scale at its upper bound), after which expected
        improvement would park that coordinate on a bound.

    Notes
    -----
    With ``failure_handling="clip"`` and fewer than two successful
    evaluations, the fit uses the values as told. While fewer than two
    distinct fitted values exist, proposals continue the Sobol sequence.
    """

    n_initial: int = 10
    seed: int = 0
    n_candidates: int = 2000
    n_restarts_optimizer: int = 3
    n_refine: int = 5
    failure_handling: str = "clip"
    pending_strategy: str = "constant_liar"
    liar: str = "min"
    xi: float = 0.0
    initial_points: tuple[tuple[float, ...], ...] = ()
    length_scale_bounds: tuple[float, float] = (1e-2, 1e2)
    noise_bounds: tuple[float, float] = (1e-6, 1e-1)
    amplitude_bounds: tuple[float, float] = (1e-2, 1e2)
    blas_threads: int = 1
    length_scale_prior: tuple[float, float] | None = (3.0, 6.0)

    def __post_init__(self) -> None:
        for name, minimum in (
            ("n_initial", 0), ("n_candidates", 1), ("n_restarts_optimizer", 0), ("n_refine", 0),
            ("blas_threads", 0),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
                raise ConfigError(
                    f"optimizer {name} must be an integer >= {minimum}, got {value!r}"
                )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"optimizer seed must be a non-negative integer, got {self.seed!r}")
        if self.failure_handling not in _FAILURE_HANDLING:
            raise ConfigError(
                f"optimizer failure_handling must be one of {', '.join(_FAILURE_HANDLING)}, "
                f"got {self.failure_handling!r}"
            )
        if self.pending_strategy not in _PENDING:
            raise ConfigError(
                f"optimizer pending_strategy must be one of {', '.join(_PENDING)}, "
                f"got {self.pending_strategy!r}"
            )
        if self.liar not in _LIARS:
            raise ConfigError(
                f"optimizer liar must be one of {', '.join(_LIARS)}, got {self.liar!r}"
            )
        if not math.isfinite(self.xi) or self.xi < 0.0:
            raise ConfigError(f"optimizer xi must be finite and >= 0, got {self.xi!r}")
        pts = tuple(tuple(float(v) for v in p) for p in self.initial_points)
        for p in pts:
            if not all(math.isfinite(v) for v in p):
                raise ConfigError(f"optimizer initial_points: non-finite value in {p}")
        object.__setattr__(self, "initial_points", pts)
        for name in ("length_scale_bounds", "noise_bounds", "amplitude_bounds"):
            lo, hi = (float(v) for v in getattr(self, name))
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
                raise ConfigError(f"optimizer {name} must satisfy 0 < low < high, got {(lo, hi)}")
            object.__setattr__(self, name, (lo, hi))
        if self.length_scale_prior is not None:
            shape, rate = (float(v) for v in self.length_scale_prior)
            if not (math.isfinite(shape) and math.isfinite(rate) and shape >= 1.0 and rate > 0.0):
                raise ConfigError(
                    "optimizer length_scale_prior must be (shape >= 1, rate > 0), "
                    f"got {self.length_scale_prior!r}"
                )
            object.__setattr__(self, "length_scale_prior", (shape, rate))

    def to_mapping(self) -> dict[str, Any]:
        """Plain mapping accepted by :meth:`from_mapping` (JSON/YAML-ready)."""
        data = asdict(self)
        data["initial_points"] = [list(p) for p in self.initial_points]
        data["length_scale_bounds"] = list(self.length_scale_bounds)
        data["noise_bounds"] = list(self.noise_bounds)
        data["amplitude_bounds"] = list(self.amplitude_bounds)
        prior = self.length_scale_prior
        data["length_scale_prior"] = None if prior is None else list(prior)
        return data

    @classmethod
    def from_mapping(cls, data: Any, source: str = "optimizer") -> OptimizerConfig:
        """Strictly build settings from a mapping (unknown keys are an error)."""
        return from_mapping(cls, data, source)


# ---------------------------------------------------------------------------
# Expected improvement
# ---------------------------------------------------------------------------


def _log1mexp(a: np.ndarray) -> np.ndarray:
    """``log(1 - exp(a))`` for ``a < 0``, accurate over the whole range."""
    a = np.minimum(a, -1e-300)
    return np.where(a > -math.log(2.0), np.log(-np.expm1(a)), np.log1p(-np.exp(a)))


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
    return np.log(std) + _log_h(z)


def _dlog_h(z: np.ndarray, log_h: np.ndarray) -> np.ndarray:
    """Derivative of ``log h(z)``: ``Phi(z) / h(z)``."""
    return np.exp(log_ndtr(z) - log_h)


# ---------------------------------------------------------------------------
# Gaussian process: likelihood and posterior
# ---------------------------------------------------------------------------


def _matern52(r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Matern-5/2 correlation ``m(r)`` and ``g(r) = -(dm/dr) / r``."""
    e = np.exp(-_SQRT5 * r)
    m = (1.0 + _SQRT5 * r + (5.0 / 3.0) * r * r) * e
    g = (5.0 / 3.0) * (1.0 + _SQRT5 * r) * e
    return m, g


class _MaternLikelihood:
    """Negative log marginal likelihood of the ARD Matern-5/2 + white GP.

    The parametrisation is scikit-learn's: ``theta = log([c, l_1..l_d, w])``
    for ``c * Matern(l) + WhiteKernel(w)`` with ``jitter`` added to the
    diagonal, so without a prior the value equals
    ``-GaussianProcessRegressor.log_marginal_likelihood(theta)``. With
    ``length_scale_prior = (k, beta)`` the negative log density of a
    Gamma(k, beta) prior on each length scale is added (MAP estimation).
    """

    def __init__(
        self,
        X: np.ndarray,
        y: np.ndarray,
        jitter: float,
        length_scale_prior: tuple[float, float] | None = None,
    ) -> None:
        self.n, self.d = X.shape
        self.y = y
        self.jitter = jitter
        self.prior = length_scale_prior
        self.rows, self.cols = np.tril_indices(self.n, -1)
        diff = X[self.rows] - X[self.cols]
        self.D2 = np.ascontiguousarray((diff * diff).T)  # (d, n(n-1)/2)
        self.diag = np.arange(self.n)
        self.K = np.zeros((self.n, self.n), order="F")

    def __call__(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        n, d = self.n, self.d
        c = math.exp(theta[0])
        inv_l2 = np.exp(-2.0 * theta[1 : 1 + d])
        w = math.exp(theta[1 + d])
        a = inv_l2 @ self.D2
        np.maximum(a, 0.0, out=a)
        np.sqrt(a, out=a)
        a *= _SQRT5
        e = np.exp(-a)
        p = 1.0 + a
        m = a * a
        m *= 1.0 / 3.0
        m += p
        m *= e
        K = self.K
        K[self.rows, self.cols] = m
        K[self.diag, self.diag] = 1.0 + (w + self.jitter) / c
        chol, info = dpotrf(K, lower=1, clean=0, overwrite_a=0)
        if info != 0:
            return 1e25, np.zeros_like(theta)
        # chol factors K / c; rescale to the factor of c * K.
        alpha, _ = dpotrs(chol, self.y, lower=1)
        alpha /= c
        log_det_half = float(np.log(np.diag(chol)).sum()) + 0.5 * n * theta[0]
        lml = -0.5 * float(self.y @ alpha) - log_det_half - n * _LOG_2PI_HALF
        inv, info = dpotri(chol, lower=1, overwrite_c=1)
        if info != 0:
            return 1e25, np.zeros_like(theta)
        inv /= c
        w_pairs = alpha[self.rows] * alpha[self.cols] - inv[self.rows, self.cols]
        w_diag = alpha * alpha - np.diag(inv)
        grad = np.empty_like(theta)
        grad[0] = c * (float(w_pairs @ m) + 0.5 * float(w_diag.sum()))
        p *= e
        p *= w_pairs
        grad[1 : 1 + d] = (c * 5.0 / 3.0) * (self.D2 @ p) * inv_l2
        grad[1 + d] = 0.5 * w * float(w_diag.sum())
        if self.prior is not None:
            shape, rate = self.prior
            t = theta[1 : 1 + d]
            lml += float(((shape - 1.0) * t - rate * np.exp(t)).sum())
            grad[1 : 1 + d] += (shape - 1.0) - rate * np.exp(t)
        return -lml, -grad


@dataclass(frozen=True)
class _HyperFit:
    """Callable handed to scikit-learn as its ``optimizer``."""

    objective: _MaternLikelihood
    maxiter: int = 200
    ftol: float = 1e-7

    def __call__(
        self, obj_func: Any, initial_theta: np.ndarray, bounds: np.ndarray
    ) -> tuple[np.ndarray, float]:
        res = minimize(
            self.objective,
            np.asarray(initial_theta, dtype=float),
            jac=True,
            method="L-BFGS-B",
            bounds=bounds,
            options={"maxiter": self.maxiter, "ftol": self.ftol},
        )
        return np.asarray(res.x, dtype=float), float(res.fun)


@dataclass(frozen=True)
class _Posterior:
    """GP posterior of the standardised latent function on the unit cube."""

    X: np.ndarray  # (n, d)
    amplitude: float
    length_scales: np.ndarray  # (d,)
    noise: float
    jitter: float
    L: np.ndarray  # (n, n)
    alpha: np.ndarray  # (n,)

    @classmethod
    def build(
        cls,
        X: np.ndarray,
        y: np.ndarray,
        amplitude: float,
        length_scales: np.ndarray,
        noise: float,
        jitter: float,
    ) -> _Posterior:
        K = amplitude * _matern52(_scaled_dist(X, X, length_scales))[0]
        K[np.diag_indices_from(K)] += noise + jitter
        extra = 0.0
        for _ in range(6):
            try:
                L = cholesky(K, lower=True, check_finite=False)
                break
            except np.linalg.LinAlgError:
                step = max(extra * 10.0, 1e-8 * amplitude)
                K[np.diag_indices_from(K)] += step - extra
                extra = step
        else:
            raise np.linalg.LinAlgError("GP covariance is not positive definite")
        alpha = cho_solve((L, True), y, check_finite=False)
        return cls(X, amplitude, length_scales, noise + extra, jitter, L, alpha)

    def condition(self, Xnew: np.ndarray, ynew: np.ndarray, y_old: np.ndarray) -> _Posterior:
        """Posterior with extra observations, same hyperparameters."""
        return _Posterior.build(
            np.vstack([self.X, Xnew]),
            np.concatenate([y_old, ynew]),
            self.amplitude,
            self.length_scales,
            self.noise,
            self.jitter,
        )

    def mean_var(self, Xq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Latent mean and variance at ``Xq`` (m, d): two arrays (m,)."""
        Ks = self.amplitude * _matern52(_scaled_dist(Xq, self.X, self.length_scales))[0]
        mu = Ks @ self.alpha
        V = solve_triangular(self.L, Ks.T, lower=True, check_finite=False)
        var = self.amplitude - np.einsum("ij,ij->j", V, V)
        return mu, np.maximum(var, _VAR_FLOOR * self.amplitude)

    def mean_var_grad(self, x: np.ndarray) -> tuple[float, float, np.ndarray, np.ndarray]:
        """Mean, variance and their gradients (d,) at one point ``x`` (d,)."""
        inv_l2 = 1.0 / (self.length_scales**2)
        diff = x[None, :] - self.X  # (n, d)
        r = np.sqrt(np.maximum((diff * diff) @ inv_l2, 0.0))
        m, g = _matern52(r)
        k = self.amplitude * m
        dk = -(self.amplitude * g)[:, None] * diff * inv_l2[None, :]  # (n, d)
        mu = float(k @ self.alpha)
        dmu = dk.T @ self.alpha
        v = solve_triangular(self.L, k, lower=True, check_finite=False)
        var = self.amplitude - float(v @ v)
        if var <= _VAR_FLOOR * self.amplitude:
            return mu, _VAR_FLOOR * self.amplitude, dmu, np.zeros_like(x)
        u = solve_triangular(self.L.T, v, lower=False, check_finite=False)
        dvar = -2.0 * (dk.T @ u)
        return mu, var, dmu, dvar


def _scaled_dist(A: np.ndarray, B: np.ndarray, length_scales: np.ndarray) -> np.ndarray:
    """Euclidean distances between rows of ``A/l`` (m, d) and ``B/l`` (n, d): (m, n)."""
    As = A / length_scales
    Bs = B / length_scales
    r2 = (As * As).sum(1)[:, None] + (Bs * Bs).sum(1)[None, :] - 2.0 * As @ Bs.T
    return np.sqrt(np.maximum(r2, 0.0))


@dataclass(frozen=True)
class _Model:
    """A fitted surrogate: posterior plus the output standardisation."""

    posterior: _Posterior
    y_fit: np.ndarray  # (n,) standardised fitted values
    y_mean: float
    y_std: float
    gpr: GaussianProcessRegressor


# ---------------------------------------------------------------------------
# The optimizer
# ---------------------------------------------------------------------------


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
        self._model_cache: tuple[int, _Model | None] | None = None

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
            raise ValueError(f"objective value must be finite, got {y!r}")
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
        from vpbo._format import axes_for
        from vpbo.viz.tuning import plot_convergence

        return plot_convergence(self.y, self.failed, axes_for(ax, (7.0, 4.2)), title, ylabel="y")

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
            raise ValueError(f"ask needs n >= 1, got {n!r}")
        batch: list[np.ndarray] = []
        model: _Model | None = None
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
            "space": self.space.to_mapping(),
            "config": self.config.to_mapping(),
            "X": [[float(v) for v in x] for x in self._X],
            "y": [float(v) for v in self._y],
            "failed": [bool(v) for v in self._failed],
            "pending": [[float(v) for v in x] for x in self._pending],
        }

    @classmethod
    def from_state_dict(cls, state: Mapping[str, Any]) -> BayesianOptimizer:
        """Rebuild an optimizer from :meth:`state_dict` output."""
        try:
            space = Space.from_mapping(state["space"], "state: space")
            config = OptimizerConfig.from_mapping(state["config"], "state: config")
            X, y, failed = state["X"], state["y"], state["failed"]
            pending = state.get("pending", [])
        except KeyError as exc:
            raise ConfigError(f"optimizer state: missing key {exc.args[0]!r}") from None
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

    def _model(self) -> _Model | None:
        n = len(self._y)
        if self._model_cache is not None and self._model_cache[0] == n:
            return self._model_cache[1]
        model = self._fit()
        self._model_cache = (n, model)
        return model

    def _fit(self) -> _Model | None:
        n = len(self._y)
        if n < 2:
            return None
        y = self._fit_values()
        y_mean = float(y.mean())
        y_std = float(y.std())
        if not y_std > 1e-12 * max(1.0, abs(y_mean)):
            return None
        ys = (y - y_mean) / y_std
        U = self.space.to_unit(self.X)
        cfg = self.config
        d = self.space.ndim
        jitter = 1e-10
        kernel = ConstantKernel(1.0, cfg.amplitude_bounds) * Matern(
            length_scale=np.full(d, 0.5), length_scale_bounds=cfg.length_scale_bounds, nu=2.5
        ) + WhiteKernel(
            noise_level=max(cfg.noise_bounds[0], min(1e-4, cfg.noise_bounds[1])),
            noise_level_bounds=cfg.noise_bounds,
        )
        seed = int(_rng(cfg.seed, _STREAM_FIT, n).integers(2**31 - 1))
        gpr = GaussianProcessRegressor(
            kernel=kernel,
            alpha=jitter,
            optimizer=_HyperFit(_MaternLikelihood(U, ys, jitter, cfg.length_scale_prior)),
            n_restarts_optimizer=cfg.n_restarts_optimizer,
            normalize_y=False,
            random_state=seed,
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            gpr.fit(U, ys)
        k = gpr.kernel_
        amplitude = float(k.k1.k1.constant_value)
        length_scales = np.atleast_1d(np.asarray(k.k1.k2.length_scale, dtype=float))
        if length_scales.size == 1:
            length_scales = np.full(d, float(length_scales[0]))
        noise = float(k.k2.noise_level)
        post = _Posterior.build(U, ys, amplitude, length_scales, noise, jitter)
        return _Model(post, ys, y_mean, y_std, gpr)

    def _liar_posterior(
        self, model: _Model, batch: list[np.ndarray]
    ) -> tuple[_Posterior, float]:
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
        self, model: _Model, batch: list[np.ndarray], index: int, taken: np.ndarray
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

    def _candidates(self, model: _Model, rng: np.random.Generator) -> np.ndarray:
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
    def _score(post: _Posterior, U: np.ndarray, best: float, xi: float) -> np.ndarray:
        mu, var = post.mean_var(U)
        return log_expected_improvement(mu, np.sqrt(var), best, xi)

    def _refine(
        self, post: _Posterior, cand: np.ndarray, scores: np.ndarray, best: float, xi: float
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
            sd = math.sqrt(var)
            z = (best - xi - mu) / sd
            lh = float(_log_h(np.array([z]))[0])
            dlh = float(_dlog_h(np.array([z]), np.array([lh]))[0])
            dsd = 0.5 * dvar / sd
            dz = -dmu / sd - z * dsd / sd
            val = math.log(sd) + lh
            grad = dsd / sd + dlh * dz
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


def convergence_iteration(y: Sequence[float] | np.ndarray) -> int:
    """The last (1-based) iteration at which the best-so-far value improved.

    Parameters
    ----------
    y
        Objective values in evaluation order, shape ``(n,)``; non-finite
        values never count as improvements.

    Returns
    -------
    The iteration of the last strict improvement of the running minimum
    (``1`` if the first value was never beaten), or ``0`` when no value is
    finite.
    """
    best = math.inf
    last = 0
    for i, v in enumerate(np.asarray(y, dtype=float).ravel(), start=1):
        if math.isfinite(v) and v < best:
            best = float(v)
            last = i
    return last

