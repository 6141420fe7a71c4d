"""Tests of the ask/tell Bayesian optimizer, its search space and log EI."""

from __future__ import annotations

import json
import math
import statistics

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

from vpbo.bo import (
    BayesianOptimizer,
    Dimension,
    OptimizerConfig,
    Space,
    convergence_iteration,
    log_expected_improvement,
)
from vpbo.bo.optimizer import _MaternLikelihood, _Posterior
from vpbo.bo.test_functions import BRANIN_MIN, HARTMANN6_MIN, branin, hartmann6
from vpbo.errors import ConfigError, ParamsError

BRANIN_SPACE = Space((Dimension("x1", -5.0, 10.0), Dimension("x2", 0.0, 15.0)))
UNIT6 = Space(tuple(Dimension(f"x{i + 1}", 0.0, 1.0) for i in range(6)))


def run(opt: BayesianOptimizer, f, budget: int) -> BayesianOptimizer:
    for _ in range(budget):
        (x,) = opt.ask()
        opt.tell(x, f(x))
    return opt


# ---------------------------------------------------------------------------
# reference values of the test functions
# ---------------------------------------------------------------------------


def test_test_functions_reference_minima() -> None:
    assert branin(np.array([math.pi, 2.275])) == pytest.approx(BRANIN_MIN, abs=1e-5)
    x_star = np.array([0.20169, 0.150011, 0.476874, 0.275332, 0.311652, 0.6573])
    assert hartmann6(x_star) == pytest.approx(HARTMANN6_MIN, abs=1e-5)


# ---------------------------------------------------------------------------
# Space
# ---------------------------------------------------------------------------


def test_paper_default_space() -> None:
    space = Space.paper_default()
    assert space.names == (
        "N_p", "q_v", "gamma", "q_con", "q_lag", "q_dv", "q_ddelta", "q_dvp", "xi",
    )
    np.testing.assert_array_equal(
        space.bounds[:, 0], [0.1, 1, 1, 1, 1, 0.1, 1, 1, 0.01]
    )
    np.testing.assert_array_equal(space.bounds[:, 1], [1, 50, 10, 10, 10, 20, 50, 20, 0.4])
    assert not any(d.integer for d in space.dims)


def test_unit_round_trip_and_log_dimension() -> None:
    space = Space((Dimension("a", 1.0, 100.0, log=True), Dimension("b", -2.0, 2.0)))
    X = np.array([[1.0, -2.0], [10.0, 0.0], [100.0, 2.0]])
    U = space.to_unit(X)
    np.testing.assert_allclose(U, [[0.0, 0.0], [0.5, 0.5], [1.0, 1.0]], atol=1e-12)
    np.testing.assert_allclose(space.from_unit(U), X, rtol=1e-12)
    np.testing.assert_allclose(space.to_unit(X[1]), [0.5, 0.5])


def test_with_horizon_integer_grid() -> None:
    space = Space.paper_default().with_horizon(5, 40, 5)
    dim = space.dims[0]
    assert dim.name == "N_p" and dim.integer and dim.step == 5
    np.testing.assert_array_equal(dim.grid, [5, 10, 15, 20, 25, 30, 35, 40])
    U = np.array([[0.0] * 9, [0.07] * 9, [0.4] * 9, [1.0] * 9])
    np.testing.assert_array_equal(space.from_unit(U)[:, 0], [5.0, 5.0, 20.0, 40.0])
    assert space.names[1:] == Space.paper_default().names[1:]
    with pytest.raises(ConfigError, match="multiple of step"):
        Space.paper_default().with_horizon(5, 42, 5)


def test_validate_names_the_dimension() -> None:
    space = Space.paper_default().with_horizon(5, 40, 5)
    good = np.array([10.0, 5, 5, 5, 5, 1, 5, 5, 0.1])
    assert space.contains(good)
    bad = good.copy()
    bad[3] = 11.0
    with pytest.raises(ParamsError, match="q_con"):
        space.validate(bad)
    off_grid = good.copy()
    off_grid[0] = 12.0
    with pytest.raises(ParamsError, match="N_p.*grid"):
        space.validate(off_grid)
    nan = good.copy()
    nan[8] = math.nan
    with pytest.raises(ParamsError, match="xi"):
        space.validate(nan)
    with pytest.raises(ParamsError, match="9 values"):
        space.validate(good[:3])
    assert not space.contains(bad)


def test_space_from_mapping_is_strict() -> None:
    data = {"dims": [{"name": "a", "low": 0, "high": 1}, {"name": "n", "low": 2, "high": 8,
                                                          "integer": True, "step": 2}]}
    space = Space.from_mapping(data)
    assert space.names == ("a", "n") and space.dims[1].integer
    assert Space.from_mapping(space.to_mapping()) == space
    with pytest.raises(ConfigError, match="unknown key 'lo'"):
        Space.from_mapping({"dims": [{"name": "a", "low": 0, "high": 1, "lo": 3}]})
    with pytest.raises(ConfigError, match="missing key 'high'"):
        Space.from_mapping({"dims": [{"name": "a", "low": 0}]})
    with pytest.raises(ConfigError, match="below high"):
        Space.from_mapping({"dims": [{"name": "a", "low": 1, "high": 1}]})
    with pytest.raises(ConfigError, match="duplicate"):
        Space((Dimension("a", 0, 1), Dimension("a", 0, 2)))
    with pytest.raises(ConfigError, match="unknown key"):
        Space.from_mapping({"dimensions": []})
    with pytest.raises(ConfigError, match="log"):
        Dimension("a", 0.0, 1.0, log=True)


def test_optimizer_config_validation() -> None:
    with pytest.raises(ConfigError, match="failure_handling"):
        OptimizerConfig(failure_handling="drop")
    with pytest.raises(ConfigError, match="pending_strategy"):
        OptimizerConfig(pending_strategy="thompson")
    with pytest.raises(ConfigError, match="n_initial"):
        OptimizerConfig(n_initial=-1)
    with pytest.raises(ConfigError, match="length_scale_bounds"):
        OptimizerConfig(length_scale_bounds=(1.0, 0.5))
    with pytest.raises(ConfigError, match="unknown key 'seeds'"):
        OptimizerConfig.from_mapping({"seeds": 3})
    cfg = OptimizerConfig.from_mapping({"seed": 3, "initial_points": [[0.5, 2.0]]})
    assert cfg.seed == 3 and cfg.initial_points == ((0.5, 2.0),)
    assert OptimizerConfig.from_mapping(json.loads(json.dumps(cfg.to_mapping()))) == cfg


# ---------------------------------------------------------------------------
# numerics: log EI, likelihood, posterior
# ---------------------------------------------------------------------------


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
    val, g = _MaternLikelihood(X, y, 1e-10)(theta)
    assert -val == pytest.approx(lml, rel=1e-10)
    np.testing.assert_allclose(-g, grad, rtol=1e-7, atol=1e-9)

    post = _Posterior.build(X, y, 1.7, np.array([0.2, 0.6, 1.5]), 1e-3, 1e-10)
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


def test_predict_interpolates_observations() -> None:
    opt = run(BayesianOptimizer(BRANIN_SPACE, OptimizerConfig(seed=0, n_initial=12)), branin, 12)
    mean, std = opt.predict(opt.X)
    np.testing.assert_allclose(mean, opt.y, atol=1e-2 * np.ptp(opt.y))
    assert np.all(std < 0.05 * np.std(opt.y))
    assert mean.shape == std.shape == (12,)


# ---------------------------------------------------------------------------
# behaviour
# ---------------------------------------------------------------------------


def test_initial_design_order() -> None:
    start = ((2.0, 3.0), (9.0, 1.0))
    opt = BayesianOptimizer(BRANIN_SPACE, OptimizerConfig(seed=4, n_initial=4,
                                                           initial_points=start))
    xs = opt.ask(6)
    np.testing.assert_array_equal(xs[0], [2.0, 3.0])
    np.testing.assert_array_equal(xs[1], [9.0, 1.0])
    U = BRANIN_SPACE.to_unit(np.array(xs[2:]))
    # a scrambled Sobol design puts one point in each quarter of every axis
    for j in range(2):
        assert sorted(np.floor(U[:, j] * 4).astype(int).tolist()) == [0, 1, 2, 3]
    # the first initial points are "pending", so a fresh ask continues past them
    assert len(opt.pending) == 6
    with pytest.raises(ParamsError):
        BayesianOptimizer(BRANIN_SPACE, OptimizerConfig(initial_points=((20.0, 1.0),)))


def test_same_seed_same_asks() -> None:
    a = run(BayesianOptimizer(BRANIN_SPACE, OptimizerConfig(seed=7)), branin, 16)
    b = run(BayesianOptimizer(BRANIN_SPACE, OptimizerConfig(seed=7)), branin, 16)
    np.testing.assert_array_equal(a.X, b.X)
    c = run(BayesianOptimizer(BRANIN_SPACE, OptimizerConfig(seed=8)), branin, 3)
    assert not np.allclose(a.X[:3], c.X)


def test_from_observations_reproduces_next_ask() -> None:
    cfg = OptimizerConfig(seed=11)
    a = run(BayesianOptimizer(BRANIN_SPACE, cfg), branin, 14)
    b = BayesianOptimizer.from_observations(BRANIN_SPACE, cfg, a.X, a.y, a.failed)
    np.testing.assert_array_equal(a.ask(2)[1], b.ask(2)[1])
    state = json.loads(json.dumps(a.state_dict()))
    c = BayesianOptimizer.from_state_dict(state)
    assert len(c.pending) == 2
    c.forget_pending()
    a.forget_pending()
    np.testing.assert_array_equal(a.ask()[0], c.ask()[0])


def test_from_observations_inside_initial_design() -> None:
    cfg = OptimizerConfig(seed=2, n_initial=8)
    a = run(BayesianOptimizer(BRANIN_SPACE, cfg), branin, 3)
    b = BayesianOptimizer.from_observations(BRANIN_SPACE, cfg, a.X, a.y)
    np.testing.assert_array_equal(a.ask(3), b.ask(3))


def test_integer_dimension_on_grid_and_no_duplicates() -> None:
    space = Space((Dimension("n", 0.0, 20.0, integer=True, step=4), Dimension("x", -1.0, 1.0)))
    opt = BayesianOptimizer(space, OptimizerConfig(seed=1, n_initial=5))

    def f(x: np.ndarray) -> float:
        return (x[0] - 9.0) ** 2 / 16.0 + (x[1] - 0.3) ** 2

    run(opt, f, 20)
    assert set(opt.X[:, 0].tolist()) <= {0.0, 4.0, 8.0, 12.0, 16.0, 20.0}
    U = space.to_unit(opt.X)
    dist = np.max(np.abs(U[:, None, :] - U[None, :, :]), axis=2) + np.eye(len(U))
    assert dist.min() > 1e-6
    assert opt.best[0][0] == 8.0
    assert abs(opt.best[0][1] - 0.3) < 0.05


def test_exhausted_integer_space() -> None:
    space = Space((Dimension("a", 0, 3, integer=True), Dimension("b", 0, 2, integer=True)))
    opt = BayesianOptimizer(space, OptimizerConfig(seed=0, n_initial=4, n_candidates=64))
    seen = set()
    for _ in range(12):
        (x,) = opt.ask()
        key = tuple(x.tolist())
        assert key not in seen
        seen.add(key)
        opt.tell(x, float(x[0] - 1.3) ** 2 + float(x[1] - 0.6) ** 2)
    assert len(seen) == 12
    with pytest.raises(ParamsError, match="no untried point"):
        opt.ask()


@pytest.mark.parametrize("strategy", ["constant_liar", "kriging_believer"])
def test_batch_asks_are_distinct(strategy: str) -> None:
    opt = run(
        BayesianOptimizer(BRANIN_SPACE, OptimizerConfig(seed=5, pending_strategy=strategy)),
        branin,
        12,
    )
    batch = opt.ask(4)
    more = opt.ask(2)
    P = BRANIN_SPACE.to_unit(np.array(batch + more))
    allp = np.vstack([BRANIN_SPACE.to_unit(opt.X), P])
    dist = np.max(np.abs(allp[:, None, :] - allp[None, :, :]), axis=2) + np.eye(len(allp))
    assert dist.min() > 1e-3
    assert len(opt.pending) == 6
    opt.tell(batch[1], branin(batch[1]))
    assert len(opt.pending) == 5
    opt.forget_pending()
    assert len(opt.pending) == 0


def test_tell_validates() -> None:
    opt = BayesianOptimizer(BRANIN_SPACE)
    with pytest.raises(ParamsError, match="x1"):
        opt.tell([11.0, 1.0], 1.0)
    with pytest.raises(ValueError, match="finite"):
        opt.tell([1.0, 1.0], math.nan)
    with pytest.raises(ValueError, match="no observations"):
        _ = opt.best
    opt.tell([1.0, 1.0], 5.0, failed=True)
    opt.tell([2.0, 1.0], 7.0)
    assert opt.best[1] == 7.0  # best successful, not the failure's value
    np.testing.assert_array_equal(opt.failed, [True, False])


def test_all_failures_fall_back_to_space_filling() -> None:
    opt = BayesianOptimizer(BRANIN_SPACE, OptimizerConfig(seed=0, n_initial=3))
    for _ in range(6):
        (x,) = opt.ask()
        opt.tell(x, 17.6, failed=True)
    assert opt.best[1] == 17.6
    assert len({tuple(r) for r in opt.X.tolist()}) == 6


def test_convergence_iteration() -> None:
    assert convergence_iteration([5.0, 3.0, 4.0, 2.0, 2.0, 2.5]) == 4
    assert convergence_iteration([1.0, 2.0, 3.0]) == 1
    assert convergence_iteration([]) == 0
    assert convergence_iteration([math.nan, 4.0, math.nan, 3.0]) == 4


# ---------------------------------------------------------------------------
# optimisation quality
# ---------------------------------------------------------------------------


def test_branin_regret() -> None:
    """Regret < 0.05 after 30 evaluations for each of three seeds (measured
    <= 0.032 over seeds 0-9)."""
    for seed in range(3):
        opt = run(BayesianOptimizer(BRANIN_SPACE, OptimizerConfig(seed=seed)), branin, 30)
        assert opt.best[1] - BRANIN_MIN < 0.05, seed


def test_hartmann6_regret_fast() -> None:
    """One seed, 60 evaluations: regret < 0.01 (measured about 1e-4)."""
    opt = run(BayesianOptimizer(UNIT6, OptimizerConfig(seed=1)), hartmann6, 60)
    assert opt.best[1] - HARTMANN6_MIN < 0.01


def test_hartmann6_median_regret() -> None:
    """Median regret over five seeds < 0.005 after 60 evaluations (measured
    about 1e-4; about one seed in three ends in the -3.20 local minimum)."""
    regrets = [
        run(BayesianOptimizer(UNIT6, OptimizerConfig(seed=s)), hartmann6, 60).best[1]
        - HARTMANN6_MIN
        for s in range(5)
    ]
    assert statistics.median(regrets) < 0.005


def test_clip_beats_raw_with_failure_region() -> None:
    """Branin failing (value 1000) when x2 < 2 or x1 > 8, which removes two of
    its three minima and puts the boundary 0.28 below the third: clipping the
    failures to the worst success keeps the model usable, feeding 1000 does
    not (measured medians over seeds 0-9: 0.26 against 1.09)."""

    def f(x: np.ndarray) -> tuple[float, bool]:
        if x[1] < 2.0 or x[0] > 8.0:
            return 1000.0, True
        return branin(x), False

    med = {}
    for mode in ("clip", "raw"):
        regrets = []
        for seed in range(5):
            opt = BayesianOptimizer(
                BRANIN_SPACE, OptimizerConfig(seed=seed, failure_handling=mode)
            )
            for _ in range(30):
                (x,) = opt.ask()
                y, failed = f(x)
                opt.tell(x, y, failed=failed)
            assert opt.y[opt.failed].tolist() == [1000.0] * int(opt.failed.sum())
            regrets.append(opt.best[1] - BRANIN_MIN)
        med[mode] = statistics.median(regrets)
    assert med["clip"] < 0.3
    assert med["clip"] < med["raw"]
