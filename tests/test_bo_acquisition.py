"""Tests of log expected improvement (:mod:`vpbo.bo.acquisition`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vpbo.bo.acquisition import log_expected_improvement, log_expected_improvement_grad


def test_log_ei_matches_closed_form_and_asymptotics() -> None:
    from scipy.stats import norm

    mean = np.array([0.3, -0.2, 1.0, 0.0])
    std = np.array([0.5, 1.0, 2.0, 0.1])
    best = 0.1
    z = (best - mean) / std
    ei = std * (z * norm.cdf(z) + norm.pdf(z))
    np.testing.assert_allclose(np.exp(log_expected_improvement(mean, std, best)), ei, rtol=1e-12)
    # moderately negative z: the direct formula still has ~1e-13 relative accuracy
    zz = -12.0
    direct = math.log(norm.pdf(zz) + zz * norm.cdf(zz))
    got = float(log_expected_improvement(np.array([-zz]), np.array([1.0]), 0.0)[0])
    assert got == pytest.approx(direct, rel=1e-10)
    # h(z) = phi(z) (1/z^2 - 3/z^4 + 15/z^6 - ...) for z -> -inf
    for zz in (-40.0, -1e3):
        series = -0.5 * zz * zz - 0.5 * math.log(2 * math.pi) + math.log(
            1 / zz**2 - 3 / zz**4 + 15 / zz**6 - 105 / zz**8
        )
        got = float(log_expected_improvement(np.array([-zz]), np.array([1.0]), 0.0)[0])
        assert math.isfinite(got)
        assert got == pytest.approx(series, rel=1e-9)
    # continuity across the branch points
    zs = np.array([-1.0 - 1e-9, -1.0 + 1e-9])
    v = log_expected_improvement(-zs, np.ones(2), 0.0)
    assert abs(v[0] - v[1]) < 1e-7
    # monotone in z
    grid = np.linspace(-60, 5, 500)
    vals = log_expected_improvement(-grid, np.ones_like(grid), 0.0)
    assert np.all(np.diff(vals) > 0)


def test_log_ei_grad_matches_value_and_finite_differences() -> None:
    """The point version equals the array version and chains the posterior gradients correctly."""
    rng = np.random.default_rng(0)
    dmu = rng.standard_normal(3)
    dvar = rng.standard_normal(3)
    for mu, var, best in ((0.3, 0.25, 0.1), (2.0, 0.01, -1.0), (-0.5, 4.0, 0.0), (30.0, 0.04, 0.0)):
        val, grad = log_expected_improvement_grad(mu, var, dmu, dvar, best, 0.05)
        ref = float(log_expected_improvement(np.array([mu]), np.array([math.sqrt(var)]), best, 0.05)[0])
        assert val == pytest.approx(ref, rel=1e-14, abs=1e-14)
        assert grad.shape == (3,)
        # along direction e_j the mean moves by dmu_j and the variance by dvar_j
        eps = 1e-6
        for j in range(3):
            fp = log_expected_improvement_grad(mu + eps * dmu[j], var + eps * dvar[j], dmu, dvar, best, 0.05)[0]
            fm = log_expected_improvement_grad(mu - eps * dmu[j], var - eps * dvar[j], dmu, dvar, best, 0.05)[0]
            assert grad[j] == pytest.approx((fp - fm) / (2 * eps), rel=1e-5, abs=1e-7)
