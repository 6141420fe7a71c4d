"""Tests of the GP surrogate (:mod:`vpbo.bo.gp`) against scikit-learn."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

from vpbo.bo.config import OptimizerConfig
from vpbo.bo.gp import JITTER, MaternLikelihood, Posterior, fit_surrogate, matern52, scaled_dist


def test_fast_likelihood_matches_sklearn() -> None:
    rng = np.random.default_rng(3)
    X = rng.random((30, 3))
    y = np.sin(5 * X).sum(1)
    y = (y - y.mean()) / y.std()
    kernel = ConstantKernel(1.7, (1e-2, 1e2)) * Matern(
        np.array([0.2, 0.6, 1.5]), (1e-2, 1e2), nu=2.5
    ) + WhiteKernel(1e-3, (1e-6, 1e-1))
    gpr = GaussianProcessRegressor(kernel, alpha=1e-10, optimizer=None).fit(X, y)
    theta = gpr.kernel_.theta
    lml, grad = gpr.log_marginal_likelihood(theta, eval_gradient=True)
    val, g = MaternLikelihood(X, y, 1e-10)(theta)
    assert -val == pytest.approx(lml, rel=1e-10)
    np.testing.assert_allclose(-g, grad, rtol=1e-7, atol=1e-9)

    post = Posterior.build(X, y, 1.7, np.array([0.2, 0.6, 1.5]), 1e-3, 1e-10)
    Xq = rng.random((7, 3))
    m_ref, s_ref = gpr.predict(Xq, return_std=True)
    mu, var = post.mean_var(Xq)
    np.testing.assert_allclose(mu, m_ref, atol=1e-10)
    np.testing.assert_allclose(var, s_ref**2 - 1e-3, atol=1e-10)  # latent: no white noise
    x = Xq[0]
    _, _, dmu, dvar = post.mean_var_grad(x)
    eps = 1e-6
    for j in range(3):
        e = np.zeros(3)
        e[j] = eps
        mp, vp = post.mean_var((x + e)[None])
        mm, vm = post.mean_var((x - e)[None])
        assert dmu[j] == pytest.approx((mp[0] - mm[0]) / (2 * eps), rel=1e-5, abs=1e-7)
        assert dvar[j] == pytest.approx((vp[0] - vm[0]) / (2 * eps), rel=1e-5, abs=1e-7)


def _sklearn_reference(n: int, d: int, seed: int) -> tuple[np.ndarray, np.ndarray, GaussianProcessRegressor]:
    rng = np.random.default_rng(seed)
    X = rng.random((n, d))
    y = np.cos(4 * X).sum(1) + 0.1 * rng.standard_normal(n)
    y = (y - y.mean()) / y.std()
    kernel = ConstantKernel(0.8, (1e-2, 1e2)) * Matern(
        np.linspace(0.15, 1.2, d), (1e-2, 1e2), nu=2.5
    ) + WhiteKernel(3e-4, (1e-6, 1e-1))
    gpr = GaussianProcessRegressor(kernel, alpha=JITTER, optimizer=None).fit(X, y)
    return X, y, gpr


@pytest.mark.parametrize(("n", "d"), [(12, 1), (40, 4), (60, 9)])
def test_matern_likelihood_and_posterior_match_sklearn_to_1e8(n: int, d: int) -> None:
    """Kernel matrix, log marginal likelihood and gradient, posterior mean and std agree with
    scikit-learn's ``ConstantKernel * Matern(nu=2.5) + WhiteKernel`` to 1e-8."""
    X, y, gpr = _sklearn_reference(n, d, seed=n + d)
    k = gpr.kernel_
    c = float(k.k1.k1.constant_value)
    ls = np.broadcast_to(np.asarray(k.k1.k2.length_scale, dtype=float), (d,)).copy()
    w = float(k.k2.noise_level)
    K_ref = k.k1(X)  # signal part, (n, n)

    # the shared Matern function
    np.testing.assert_allclose(c * matern52(scaled_dist(X, X, ls))[0], K_ref, rtol=0, atol=1e-8)
    Xq = np.random.default_rng(1).random((9, d))
    np.testing.assert_allclose(c * matern52(scaled_dist(Xq, X, ls))[0], k.k1(Xq, X), rtol=0, atol=1e-8)

    # the likelihood: its kernel matrix, value and gradient
    lik = MaternLikelihood(X, y, JITTER)
    val, grad = lik(k.theta)
    lml, lml_grad = gpr.log_marginal_likelihood(k.theta, eval_gradient=True)
    K_lik = np.tril(lik.K, -1)
    K_lik = c * (K_lik + K_lik.T + np.eye(n))
    np.testing.assert_allclose(K_lik, K_ref, rtol=0, atol=1e-8)
    np.testing.assert_allclose(np.diag(c * lik.K), c + w + JITTER, rtol=1e-12)
    assert -val == pytest.approx(lml, rel=1e-8, abs=1e-8)
    np.testing.assert_allclose(-grad, lml_grad, rtol=1e-8, atol=1e-8)

    # the posterior: covariance factor, mean and std (latent, and with noise)
    post = Posterior.build(X, y, c, ls, w, JITTER)
    np.testing.assert_allclose(post.L @ post.L.T, k(X) + JITTER * np.eye(n), rtol=0, atol=1e-8)
    m_ref, s_ref = gpr.predict(Xq, return_std=True)
    mu, var = post.mean_var(Xq)
    np.testing.assert_allclose(mu, m_ref, rtol=0, atol=1e-8)
    np.testing.assert_allclose(np.sqrt(var + w), s_ref, rtol=0, atol=1e-8)
    mu1, var1, _, _ = post.mean_var_grad(Xq[0])
    assert mu1 == pytest.approx(m_ref[0], abs=1e-8)
    assert np.sqrt(var1 + w) == pytest.approx(s_ref[0], abs=1e-8)


def test_likelihood_prior_adds_gamma_log_density() -> None:
    X, y, gpr = _sklearn_reference(20, 3, seed=5)
    theta = gpr.kernel_.theta
    shape, rate = 3.0, 6.0
    val0, g0 = MaternLikelihood(X, y, JITTER)(theta)
    val1, g1 = MaternLikelihood(X, y, JITTER, (shape, rate))(theta)
    t = theta[1:4]
    assert val0 - val1 == pytest.approx(float(((shape - 1) * t - rate * np.exp(t)).sum()), rel=1e-12)
    np.testing.assert_allclose(g0[1:4] - g1[1:4], (shape - 1) - rate * np.exp(t), rtol=1e-12)


def test_fit_surrogate_predicts_as_sklearn_with_its_hyperparameters() -> None:
    rng = np.random.default_rng(2)
    U = rng.random((25, 2))
    y = np.sin(6 * U[:, 0]) + U[:, 1] ** 2
    cfg = OptimizerConfig(seed=0, constant_mean="sample")
    model = fit_surrogate(U, y, cfg, seed=123)
    assert model is not None
    post = model.posterior
    kernel = ConstantKernel(post.amplitude, "fixed") * Matern(post.length_scales, "fixed", nu=2.5) + WhiteKernel(
        post.noise, "fixed")
    ys = (y - y.mean()) / y.std()
    ref = GaussianProcessRegressor(kernel, alpha=JITTER, optimizer=None).fit(U, ys)
    m_ref, s_ref = ref.predict(U[:5], return_std=True)
    mu, var = post.mean_var(U[:5])
    np.testing.assert_allclose(mu, m_ref, rtol=0, atol=1e-8)
    np.testing.assert_allclose(var + post.noise, s_ref**2, rtol=1e-6, atol=1e-10)  # sklearn's std adds the noise
    np.testing.assert_allclose(model.y_mean + model.y_std * model.y_fit, y, rtol=1e-12)
    assert fit_surrogate(U, np.full(25, 3.0), cfg, seed=0) is None


def test_gls_constant_mean_is_the_ordinary_kriging_estimate() -> None:
    """With ``constant_mean="gls"`` the prior mean is ``1'K^-1 y / 1'K^-1 1`` for the fitted kernel:
    far from the data the posterior mean returns to it, not to the sample mean, and the
    posterior at the data is unchanged (same hyperparameters, same interpolant up to the noise)."""
    rng = np.random.default_rng(4)
    # A cluster of low values around (0.2, 0.2), as a search leaves it, plus a spread design.
    U = np.vstack([rng.random((10, 2)), 0.2 + 0.02 * rng.standard_normal((15, 2))])
    y = np.sum((U - 0.2) ** 2, axis=1)
    sample = fit_surrogate(U, y, OptimizerConfig(seed=0, constant_mean="sample"), seed=1)
    gls = fit_surrogate(U, y, OptimizerConfig(seed=0, constant_mean="gls"), seed=1)
    assert sample is not None and gls is not None
    np.testing.assert_allclose(gls.posterior.length_scales, sample.posterior.length_scales)
    p = sample.posterior
    K = p.amplitude * matern52(scaled_dist(U, U, p.length_scales))[0] + (p.noise + p.jitter) * np.eye(25)
    a = np.linalg.solve(K, np.ones(25))
    m = float(a @ sample.y_fit / a.sum())
    np.testing.assert_allclose(gls.y_mean, sample.y_mean + m * sample.y_std, rtol=1e-9)
    np.testing.assert_allclose(gls.y_mean + gls.y_std * gls.y_fit, y, rtol=1e-10, atol=1e-12)
    far = np.array([[50.0, 50.0]])
    assert gls.y_mean + gls.y_std * gls.posterior.mean_var(far)[0][0] == pytest.approx(gls.y_mean, abs=1e-9)
    # The 15 clustered low values pull the sample mean down; the GLS mean counts the cluster about once.
    assert gls.y_mean > sample.y_mean + 0.1 * sample.y_std
    mu_s = sample.y_mean + sample.y_std * sample.posterior.mean_var(U)[0]
    mu_g = gls.y_mean + gls.y_std * gls.posterior.mean_var(U)[0]
    np.testing.assert_allclose(mu_g, mu_s, atol=1e-3 * float(y.std()))
