"""The Gaussian-process surrogate: kernel, hyperparameter fit and posterior.

The model is a scikit-learn ``GaussianProcessRegressor`` with the kernel
``ConstantKernel * Matern(nu=2.5, one length scale per dimension) + WhiteKernel``
on unit-cube inputs and standardised outputs (:func:`make_kernel`). Its
hyperparameters are fitted by scikit-learn, with :class:`HyperFit` as its
``optimizer``: L-BFGS-B on :class:`MaternLikelihood`, a vectorised evaluation
of the same log marginal likelihood and gradient (plus an optional Gamma prior
on the length scales), several times faster than scikit-learn's own for ARD
kernels. Predictions use :class:`Posterior`, the closed-form posterior of the
fitted model, built on :func:`matern52`; the likelihood evaluates the same
Matérn-5/2 formula fused in place (see :meth:`MaternLikelihood.__call__`). The
tests check the kernel matrix, likelihood, gradient and posterior against
scikit-learn.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import cho_solve, cholesky, solve_triangular
from scipy.linalg.lapack import dpotrf, dpotri, dpotrs
from scipy.optimize import minimize
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Kernel, Matern, WhiteKernel

from vpbo.bo.config import OptimizerConfig

__all__ = [
    "JITTER", "HyperFit", "MaternLikelihood", "Posterior", "Surrogate", "clip_failures", "fit_surrogate",
    "make_kernel", "matern52", "scaled_dist",
]

JITTER = 1e-10
"""Variance added to the kernel diagonal (scikit-learn's ``alpha``) [standardised units]."""

_SQRT5 = math.sqrt(5.0)
_LOG_2PI_HALF = 0.5 * math.log(2.0 * math.pi)
_VAR_FLOOR = 1e-12


def matern52(r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Matern-5/2 correlation ``m(r)`` and ``g(r) = -(dm/dr) / r``.

    Parameters
    ----------
    r
        Scaled distances ``|x - x'| / l`` (ARD: per-dimension length scales), any shape.

    Returns
    -------
    ``(m, g)``, each of the shape of ``r``: ``m(r) = (1 + sqrt(5) r + 5 r^2 / 3) exp(-sqrt(5) r)``
    and ``g(r) = (5/3) (1 + sqrt(5) r) exp(-sqrt(5) r)``.
    """
    e = np.exp(-_SQRT5 * r)
    m = (1.0 + _SQRT5 * r + (5.0 / 3.0) * r * r) * e
    g = (5.0 / 3.0) * (1.0 + _SQRT5 * r) * e
    return m, g


def scaled_dist(A: np.ndarray, B: np.ndarray, length_scales: np.ndarray) -> np.ndarray:
    """Euclidean distances between rows of ``A/l`` (m, d) and ``B/l`` (n, d): (m, n)."""
    As = A / length_scales
    Bs = B / length_scales
    r2 = (As * As).sum(1)[:, None] + (Bs * Bs).sum(1)[None, :] - 2.0 * As @ Bs.T
    return np.asarray(np.sqrt(np.maximum(r2, 0.0)), dtype=float)


def make_kernel(config: OptimizerConfig, d: int) -> Kernel:
    """The surrogate's scikit-learn kernel, at its initial hyperparameters.

    ``ConstantKernel(1) * Matern(length_scale=0.5 in each of the d dimensions,
    nu=2.5) + WhiteKernel(1e-4 clipped to the noise bounds)``, with the bounds
    of ``config``.
    """
    return ConstantKernel(1.0, config.amplitude_bounds) * Matern(
        length_scale=np.full(d, 0.5), length_scale_bounds=config.length_scale_bounds, nu=2.5
    ) + WhiteKernel(
        noise_level=max(config.noise_bounds[0], min(1e-4, config.noise_bounds[1])),
        noise_level_bounds=config.noise_bounds,
    )


class MaternLikelihood:
    """Negative log marginal likelihood of the ARD Matern-5/2 + white GP.

    The parametrisation is scikit-learn's: ``theta = log([c, l_1..l_d, w])``
    for ``c * Matern(l) + WhiteKernel(w)`` with ``jitter`` added to the
    diagonal, so without a prior the value equals
    ``-GaussianProcessRegressor.log_marginal_likelihood(theta)``. With
    ``length_scale_prior = (k, beta)`` the negative log density of a
    Gamma(k, beta) prior on each length scale is added (MAP estimation).

    Parameters
    ----------
    X
        Inputs, shape ``(n, d)``.
    y
        Outputs, shape ``(n,)``.
    jitter
        Variance added to the diagonal.
    length_scale_prior
        ``(shape, rate)`` of the Gamma prior, or ``None``.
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
        """Value and gradient at log-hyperparameters ``theta``, shape ``(d + 2,)``."""
        n, d = self.n, self.d
        c = math.exp(theta[0])
        inv_l2 = np.exp(-2.0 * theta[1 : 1 + d])
        w = math.exp(theta[1 + d])
        # matern52 of the pair distances, fused in place (a = sqrt(5) r); kept separate
        # from matern52 only because its rounding differs in the last bit, which would
        # change seeded runs. The tests check both against scikit-learn.
        a = inv_l2 @ self.D2
        np.maximum(a, 0.0, out=a)
        np.sqrt(a, out=a)
        a *= _SQRT5
        e = np.exp(-a)
        h = 1.0 + a
        m = a * a
        m *= 1.0 / 3.0
        m += h
        m *= e
        h *= e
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
        h *= w_pairs
        grad[1 : 1 + d] = (c * 5.0 / 3.0) * (self.D2 @ h) * inv_l2
        grad[1 + d] = 0.5 * w * float(w_diag.sum())
        if self.prior is not None:
            shape, rate = self.prior
            t = theta[1 : 1 + d]
            lml += float(((shape - 1.0) * t - rate * np.exp(t)).sum())
            grad[1 : 1 + d] += (shape - 1.0) - rate * np.exp(t)
        return -lml, -grad


@dataclass(frozen=True)
class HyperFit:
    """Callable handed to scikit-learn as its ``optimizer``: L-BFGS-B on ``objective``.

    Attributes
    ----------
    objective
        The negative log marginal likelihood (or posterior) and its gradient.
    maxiter, ftol
        L-BFGS-B settings.
    """

    objective: MaternLikelihood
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
class Posterior:
    """GP posterior of the standardised latent function on the unit cube.

    Attributes
    ----------
    X
        Conditioning inputs, shape ``(n, d)``.
    amplitude, length_scales, noise, jitter
        Kernel hyperparameters (``length_scales`` of shape ``(d,)``); ``noise``
        includes any diagonal added to make the covariance positive definite.
    L
        Lower Cholesky factor of the covariance, shape ``(n, n)``.
    alpha
        ``K^-1 y``, shape ``(n,)``.
    """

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
    ) -> Posterior:
        """Condition on inputs ``X`` (n, d) and outputs ``y`` (n,) with the given hyperparameters."""
        K = amplitude * matern52(scaled_dist(X, X, length_scales))[0]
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

    def condition(self, Xnew: np.ndarray, ynew: np.ndarray, y_old: np.ndarray) -> Posterior:
        """Posterior with extra observations ``Xnew`` (k, d), ``ynew`` (k,), same hyperparameters;
        ``y_old`` (n,) are the outputs this posterior was built from."""
        return Posterior.build(
            np.vstack([self.X, Xnew]),
            np.concatenate([y_old, ynew]),
            self.amplitude,
            self.length_scales,
            self.noise,
            self.jitter,
        )

    def mean_var(self, Xq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Latent mean and variance at ``Xq`` (m, d): two arrays (m,)."""
        Ks = self.amplitude * matern52(scaled_dist(Xq, self.X, self.length_scales))[0]
        mu = Ks @ self.alpha
        V = solve_triangular(self.L, Ks.T, lower=True, check_finite=False)
        var = self.amplitude - np.einsum("ij,ij->j", V, V)
        return mu, np.maximum(var, _VAR_FLOOR * self.amplitude)

    def mean_var_grad(self, x: np.ndarray) -> tuple[float, float, np.ndarray, np.ndarray]:
        """Mean, variance and their gradients (d,) at one point ``x`` (d,)."""
        inv_l2 = 1.0 / (self.length_scales**2)
        diff = x[None, :] - self.X  # (n, d)
        r = np.sqrt(np.maximum((diff * diff) @ inv_l2, 0.0))
        m, g = matern52(r)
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


@dataclass(frozen=True)
class Surrogate:
    """A fitted surrogate: posterior plus the output standardisation.

    Attributes
    ----------
    posterior
        Posterior of the standardised latent function.
    y_fit
        Standardised fitted values, shape ``(n,)``, centred on the prior mean
        (``constant_mean``).
    y_mean, y_std
        The standardisation: ``y = y_mean + y_std * y_fit``.
    """

    posterior: Posterior
    y_fit: np.ndarray  # (n,) standardised fitted values
    y_mean: float
    y_std: float


def clip_failures(y: np.ndarray, failed: np.ndarray) -> np.ndarray:
    """The values a GP is fitted to under ``"clip"`` failure handling.

    Parameters
    ----------
    y
        Values, shape ``(n,)``.
    failed
        Failure flags, shape ``(n,)``.

    Returns
    -------
    numpy.ndarray
        A copy of ``y``, shape ``(n,)``, with the failed values replaced by the
        worst (largest) successful value when at least two evaluations
        succeeded; unchanged otherwise. A large failure value then does not
        flatten the model of the successful region.
    """
    out = np.array(y, dtype=float)
    bad = np.asarray(failed, dtype=bool)
    ok = ~bad
    if bad.any() and ok.sum() >= 2:
        out[bad] = out[ok].max()
    return out


def fit_surrogate(U: np.ndarray, y: np.ndarray, config: OptimizerConfig, seed: int) -> Surrogate | None:
    """Fit the GP to unit-cube inputs and (failure-handled) values.

    Parameters
    ----------
    U
        Inputs on the unit cube, shape ``(n, d)``.
    y
        Values to fit, shape ``(n,)``; standardised here.
    config
        Kernel bounds, restarts and length-scale prior.
    seed
        Seed of scikit-learn's hyperparameter restarts.

    Returns
    -------
    The fitted surrogate, or ``None`` while the values are (numerically) all equal.
    With ``config.constant_mean == "gls"`` the standardised values are
    re-centred on their generalised-least-squares mean after the fit (the
    hyperparameters are those fitted to the plain standardisation).
    """
    y_mean = float(y.mean())
    y_std = float(y.std())
    if not y_std > 1e-12 * max(1.0, abs(y_mean)):
        return None
    ys = (y - y_mean) / y_std
    d = U.shape[1]
    gpr = GaussianProcessRegressor(
        kernel=make_kernel(config, d),
        alpha=JITTER,
        optimizer=HyperFit(MaternLikelihood(U, ys, JITTER, config.length_scale_prior)),
        n_restarts_optimizer=config.n_restarts_optimizer,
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
    post = Posterior.build(U, ys, amplitude, length_scales, noise, JITTER)
    if config.constant_mean == "gls":
        post, ys, y_mean = _gls_centred(post, ys, y_mean, y_std)
    return Surrogate(post, ys, y_mean, y_std)


def _gls_centred(
    post: Posterior, ys: np.ndarray, y_mean: float, y_std: float
) -> tuple[Posterior, np.ndarray, float]:
    """Re-centre the standardised values on their generalised-least-squares mean.

    With ``a = K^-1 1``, the constant mean is ``m = a' ys / a' 1`` (ordinary
    kriging). Returns the posterior of ``ys - m`` (same factor, ``alpha - m a``),
    those values, and the standardisation offset ``y_mean + m y_std``.
    """
    a = cho_solve((post.L, True), np.ones(ys.shape[0]), check_finite=False)
    total = float(a.sum())
    if not (math.isfinite(total) and total > 0.0):
        return post, ys, y_mean
    m = float(a @ ys) / total
    shifted = Posterior(post.X, post.amplitude, post.length_scales, post.noise, post.jitter, post.L,
                        post.alpha - m * a)
    return shifted, ys - m, y_mean + m * y_std
