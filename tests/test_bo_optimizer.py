"""Tests of the ask/tell Bayesian optimizer (:mod:`vpbo.bo.optimizer`) and its optimisation quality."""

from __future__ import annotations

import json
import math
import statistics

import numpy as np
import pytest

from helpers_bo import BRANIN_SPACE, UNIT6, run
from vpbo.bo import BayesianOptimizer, Dimension, OptimizerConfig, Space
from vpbo.bo.test_functions import BRANIN_MIN, HARTMANN6_MIN, branin, hartmann6
from vpbo.errors import ParamsError


def xs(trials) -> np.ndarray:
    return np.array([t.x for t in trials])


def test_public_names_of_the_package() -> None:
    import vpbo.bo
    from vpbo.bo import convergence_iteration, dimensions_from_list, log_expected_improvement

    assert set(vpbo.bo.__all__) == {
        "BayesianOptimizer", "Dimension", "OptimizerConfig", "Space", "Trial", "convergence_iteration",
        "dimensions_from_list", "log_expected_improvement",
    }
    assert callable(convergence_iteration) and callable(dimensions_from_list) and callable(log_expected_improvement)


def test_test_functions_reference_minima() -> None:
    assert branin(np.array([math.pi, 2.275])) == pytest.approx(BRANIN_MIN, abs=1e-5)
    x_star = np.array([0.20169, 0.150011, 0.476874, 0.275332, 0.311652, 0.6573])
    assert hartmann6(x_star) == pytest.approx(HARTMANN6_MIN, abs=1e-5)


def test_predict_interpolates_observations() -> None:
    opt = run(BayesianOptimizer(BRANIN_SPACE, OptimizerConfig(seed=0, n_initial=12)), branin, 12)
    mean, std = opt.predict(opt.X)
    np.testing.assert_allclose(mean, opt.y, atol=1e-2 * np.ptp(opt.y))
    assert np.all(std < 0.05 * np.std(opt.y))
    assert mean.shape == std.shape == (12,)


def test_initial_design_order() -> None:
    start = ((2.0, 3.0), (9.0, 1.0))
    opt = BayesianOptimizer(BRANIN_SPACE, OptimizerConfig(seed=4, n_initial=4,
                                                           initial_points=start))
    trials = opt.ask(6)
    assert [t.id for t in trials] == [0, 1, 2, 3, 4, 5]
    np.testing.assert_array_equal(trials[0].x, [2.0, 3.0])
    np.testing.assert_array_equal(trials[1].x, [9.0, 1.0])
    U = BRANIN_SPACE.to_unit(xs(trials[2:]))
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
    np.testing.assert_array_equal(a.ask(2)[1].x, b.ask(2)[1].x)
    state = json.loads(json.dumps(a.state_dict()))
    c = BayesianOptimizer.from_state_dict(state)
    assert len(c.pending) == 2
    assert [t.id for t in c.pending_trials] == [t.id for t in a.pending_trials] == [14, 15]
    c.forget_pending()
    a.forget_pending()
    ta, tc = a.ask()[0], c.ask()[0]
    np.testing.assert_array_equal(ta.x, tc.x)
    assert ta.id == tc.id == 16


def test_from_observations_inside_initial_design() -> None:
    cfg = OptimizerConfig(seed=2, n_initial=8)
    a = run(BayesianOptimizer(BRANIN_SPACE, cfg), branin, 3)
    b = BayesianOptimizer.from_observations(BRANIN_SPACE, cfg, a.X, a.y)
    np.testing.assert_array_equal(xs(a.ask(3)), xs(b.ask(3)))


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
        (trial,) = opt.ask()
        a, b = trial.params["a"], trial.params["b"]
        assert type(a) is int and type(b) is int
        assert (a, b) not in seen
        seen.add((a, b))
        opt.tell(trial, (a - 1.3) ** 2 + (b - 0.6) ** 2)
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
    P = BRANIN_SPACE.to_unit(xs(batch + more))
    allp = np.vstack([BRANIN_SPACE.to_unit(opt.X), P])
    dist = np.max(np.abs(allp[:, None, :] - allp[None, :, :]), axis=2) + np.eye(len(allp))
    assert dist.min() > 1e-3
    assert len(opt.pending) == 6
    opt.tell(batch[1], branin(batch[1].x))
    assert len(opt.pending) == 5
    opt.forget_pending(more[0].id)
    assert [t.id for t in opt.pending_trials] == [batch[0].id, batch[2].id, batch[3].id, more[1].id]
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
        (trial,) = opt.ask()
        opt.tell(trial, 17.6, failed=True)
    assert opt.best[1] == 17.6
    assert len({tuple(r) for r in opt.X.tolist()}) == 6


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
                (trial,) = opt.ask()
                y, failed = f(trial.x)
                opt.tell(trial, y, failed=failed)
            assert opt.y[opt.failed].tolist() == [1000.0] * int(opt.failed.sum())
            regrets.append(opt.best[1] - BRANIN_MIN)
        med[mode] = statistics.median(regrets)
    assert med["clip"] < 0.3
    assert med["clip"] < med["raw"]


def test_pending_trials_are_told_by_id_not_by_value() -> None:
    """Two trials at the same point (one registered with add_pending) stay two pending
    trials; telling one by id leaves the other, and a trial told twice is an error."""
    opt = run(BayesianOptimizer(BRANIN_SPACE, OptimizerConfig(seed=3)), branin, 12)
    (t,) = opt.ask()
    twin = opt.add_pending(t.x)
    assert twin.id == t.id + 1 and len(opt.pending) == 2
    opt.tell(t.id, branin(t.x))
    assert [p.id for p in opt.pending_trials] == [twin.id]
    with pytest.raises(ValueError, match=f"trial {t.id} is not pending"):
        opt.tell(t, 1.0)
    with pytest.raises(ValueError, match="is not pending"):
        opt.tell(999, 1.0)
    other = BayesianOptimizer(BRANIN_SPACE, OptimizerConfig(seed=4))
    for _ in range(twin.id + 1):
        stranger = other.ask()[0]
    assert stranger.id == twin.id
    with pytest.raises(ValueError, match="not this optimizer's"):
        opt.tell(stranger, 1.0)
    # a plain vector is an outside observation: pending trials are left alone
    opt.tell(np.array([0.0, 0.0]), branin(np.array([0.0, 0.0])))
    assert [p.id for p in opt.pending_trials] == [twin.id] and opt.n_observations == 14


def test_failure_told_without_a_value() -> None:
    """A failure needs no value: it is recorded as nan, fitted at the worst successful value,
    kept out of ``best``, and survives the state round trip."""
    opt = run(BayesianOptimizer(BRANIN_SPACE, OptimizerConfig(seed=2, n_initial=6)), branin, 6)
    (t,) = opt.ask()
    opt.tell(t, failed=True)
    assert math.isnan(opt.y[-1]) and opt.failed[-1]
    assert opt.best[1] == pytest.approx(float(np.min(opt.y[:6])))
    with pytest.raises(ValueError, match="needs its value"):
        opt.tell(opt.ask()[0])
    ok = ~opt.failed
    mean, _ = opt.predict(opt.X[~ok])
    # the fit holds the failed point at (about) the worst successful value
    assert mean[0] == pytest.approx(float(opt.y[ok].max()), rel=0.05)
    state = json.loads(json.dumps(opt.state_dict()))
    assert state["y"][-1] is None
    again = BayesianOptimizer.from_state_dict(state)
    assert math.isnan(again.y[-1]) and again.failed[-1]
    again.forget_pending()
    opt.forget_pending()
    np.testing.assert_array_equal(opt.ask()[0].x, again.ask()[0].x)
    only_failures = BayesianOptimizer(BRANIN_SPACE, OptimizerConfig(seed=0, n_initial=2))
    for _ in range(4):
        only_failures.tell(only_failures.ask()[0], failed=True)
    with pytest.raises(ValueError, match="no observations with a value"):
        _ = only_failures.best


def test_trial_params_give_integer_dimensions_as_int() -> None:
    space = Space((Dimension("N", 6, 40, integer=True, step=2), Dimension("q", 0.1, 10.0, log=True)))
    opt = BayesianOptimizer(space, OptimizerConfig(seed=0, n_initial=3, n_candidates=128))
    for _ in range(6):
        (t,) = opt.ask()
        n, q = t.params["N"], t.params["q"]
        assert type(n) is int and n % 2 == 0 and 6 <= n <= 40 and t.x[0] == n
        assert type(q) is float and 0.1 <= q <= 10.0
        assert repr(t).startswith(f"Trial(id={t.id}, N={n}, q=")
        with pytest.raises(ValueError):
            t.x[0] = 1.0  # read-only
        opt.tell(t, (n - 21) ** 2 / 100.0 + math.log(q) ** 2)
    assert type(opt.best_params["N"]) is int


@pytest.mark.slow
def test_kriging_believer_keeps_refining_with_four_pending() -> None:
    """Hartmann-6, four evaluations pending at all times (tell the oldest, ask one more),
    60 evaluations, seeds 0 and 1 (neither stalls in the -3.20 local minimum):
    the kriging believer ends within 2e-3 of the minimum; the constant liar, which holds the
    pending points at the best value, stops about 0.02-0.03 short (measured over seeds 0-9:
    medians 1.6e-4 against 0.031, ``benchmarks/bench_optimizer.py``)."""
    def async4(strategy: str, seed: int) -> float:
        opt = BayesianOptimizer(UNIT6, OptimizerConfig(seed=seed, pending_strategy=strategy))
        queue = opt.ask(4)
        while queue:
            t = queue.pop(0)
            opt.tell(t, hartmann6(t.x))
            if opt.n_observations + len(queue) < 60:
                queue += opt.ask(1)
        assert opt.n_observations == 60 and len(opt.pending) == 0
        return opt.best[1] - HARTMANN6_MIN

    for seed in (0, 1):
        assert async4("kriging_believer", seed) < 2e-3
        assert async4("constant_liar", seed) > 5e-3


def test_model_fits_run_with_the_configured_blas_threads(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every GP fit of an ask runs with BLAS limited to ``blas_threads``; the limit is lifted after the ask."""
    import threadpoolctl

    import vpbo.bo.optimizer as optimizer_module

    def blas_threads() -> set[int]:
        return {lib["num_threads"] for lib in threadpoolctl.threadpool_info() if lib["user_api"] == "blas"}

    if not blas_threads():
        pytest.skip("numpy has no BLAS that threadpoolctl can control")
    seen: list[set[int]] = []
    fit = optimizer_module.fit_surrogate

    def watched(*args, **kwargs):
        seen.append(blas_threads())
        return fit(*args, **kwargs)

    monkeypatch.setattr(optimizer_module, "fit_surrogate", watched)
    before = blas_threads()
    opt = BayesianOptimizer(BRANIN_SPACE, OptimizerConfig(n_initial=3, seed=0, blas_threads=1, n_candidates=64))
    for _ in range(6):
        (trial,) = opt.ask(1)
        opt.tell(trial, branin(trial.x))
    assert len(seen) == 3  # the asks after the three design points
    assert all(s == {1} for s in seen)
    assert blas_threads() == before
