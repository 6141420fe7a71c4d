"""Benchmark of the Bayesian optimizer; prints one JSON document.

Measured:

* ``overhead``: wall time of one proposal (GP fit + acquisition) at 50, 100
  and 200 observations in the paper's 9-D space, median over repeats
  (target: <= 0.5 s at 200 on a 2-core machine);
* ``hartmann6``: regret after 60 evaluations, BO against uniform random
  search, over seeds (target: median BO regret <= 0.002);
* ``failure_handling``: Hartmann-6 whose evaluations fail (value 5.0, above
  every successful value) when ``x6 > 0.8``, the optimum lying 0.14 inside
  the boundary: median regret of ``clip`` against ``raw``;
* ``fast_path_9d`` (one BLAS thread, as the optimizer runs): whether the hand-written GP numerics of :mod:`vpbo.bo.gp`
  are worth keeping: time of one log-marginal-likelihood + gradient evaluation
  (:class:`~vpbo.bo.gp.MaternLikelihood` against scikit-learn's
  ``log_marginal_likelihood``) and of the posterior mean and std at 4000
  candidates (:class:`~vpbo.bo.gp.Posterior` against ``predict``), at 50, 100
  and 200 observations, with the largest absolute differences.

Run ``python benchmarks/bench_optimizer.py [--seeds 5] [--budget 60] [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable

import numpy as np
from threadpoolctl import threadpool_limits

from vpbo.bo import BayesianOptimizer, Dimension, OptimizerConfig, Space
from vpbo.bo.gp import JITTER, MaternLikelihood, Posterior, make_kernel
from vpbo.bo.test_functions import HARTMANN6_MIN, hartmann6
from vpbo.planner.theta import THETA_LOWER, THETA_NAMES, THETA_UPPER


def unit_space(d: int) -> Space:
    return Space(tuple(Dimension(f"x{i + 1}", 0.0, 1.0) for i in range(d)))


def theta_space() -> Space:
    """The paper's nine-dimensional theta with its bounds."""
    return Space(tuple(Dimension(n, lo, hi) for n, lo, hi in zip(THETA_NAMES, THETA_LOWER, THETA_UPPER, strict=True)))


def _best_time(fn: Callable[[], object], repeats: int) -> float:
    """Smallest wall time of ``repeats`` calls of ``fn`` [s]."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def fast_path(n_obs: int, repeats: int) -> dict[str, float]:
    """Times [s] of the hand-written likelihood and posterior against scikit-learn's, in 9-D."""
    from sklearn.gaussian_process import GaussianProcessRegressor

    d = 9
    rng = np.random.default_rng(7)
    U = rng.random((n_obs, d))
    y = np.sum((U - 0.3) ** 2, axis=1) + 0.3 * np.sin(7.0 * U).sum(axis=1)
    y = (y - y.mean()) / y.std()
    kernel = make_kernel(OptimizerConfig(), d).clone_with_theta(
        np.log(np.r_[1.3, np.linspace(0.2, 1.5, d), 1e-3])
    )
    gpr = GaussianProcessRegressor(kernel, alpha=JITTER, optimizer=None).fit(U, y)
    theta = gpr.kernel_.theta
    lik = MaternLikelihood(U, y, JITTER)
    t_fast = _best_time(lambda: lik(theta), 5 * repeats)
    t_sk = _best_time(lambda: gpr.log_marginal_likelihood(theta, eval_gradient=True), 5 * repeats)
    val, grad = lik(theta)
    ref, ref_grad = gpr.log_marginal_likelihood(theta, eval_gradient=True)
    k = gpr.kernel_
    post = Posterior.build(U, y, float(k.k1.k1.constant_value), np.asarray(k.k1.k2.length_scale, dtype=float),
                           float(k.k2.noise_level), JITTER)
    Q = rng.random((4000, d))
    p_fast = _best_time(lambda: post.mean_var(Q), repeats)
    p_sk = _best_time(lambda: gpr.predict(Q, return_std=True), repeats)
    mu, var = post.mean_var(Q)
    m_ref, s_ref = gpr.predict(Q, return_std=True)
    return {
        "likelihood_fast_s": round(t_fast, 6),
        "likelihood_sklearn_s": round(t_sk, 6),
        "likelihood_speedup": round(t_sk / t_fast, 2),
        "likelihood_max_abs_diff": float(max(abs(-val - ref), np.max(np.abs(-grad - ref_grad)))),
        "posterior_fast_s": round(p_fast, 6),
        "posterior_sklearn_s": round(p_sk, 6),
        "posterior_speedup": round(p_sk / p_fast, 2),
        "posterior_max_abs_diff": float(max(np.max(np.abs(mu - m_ref)),
                                            np.max(np.abs(np.sqrt(var + float(k.k2.noise_level)) - s_ref)))),
    }


def run_bo(
    f: Callable[[np.ndarray], tuple[float, bool]],
    space: Space,
    config: OptimizerConfig,
    budget: int,
) -> tuple[float, list[float]]:
    """Best successful value after ``budget`` evaluations, and ask times [s]."""
    opt = BayesianOptimizer(space, config)
    times = []
    for i in range(budget):
        t0 = time.perf_counter()
        (x,) = opt.ask()
        if i >= config.n_initial:
            times.append(time.perf_counter() - t0)
        y, failed = f(x)
        opt.tell(x, y, failed=failed)
    return opt.best[1], times


def overhead(n_obs: int, repeats: int) -> dict[str, float]:
    """Median wall and CPU times of fit, acquisition and one proposal at
    ``n_obs`` observations in the paper's 9-D space."""
    space = theta_space()
    rng = np.random.default_rng(12345)
    U = rng.random((n_obs, space.ndim))
    y = np.sum((U - 0.3) ** 2, axis=1) + 0.3 * np.sin(7.0 * U).sum(axis=1)
    X = space.from_unit(U)
    wall_fit, wall_total, cpu_fit, cpu_total = [], [], [], []
    for r in range(repeats):
        cfg = OptimizerConfig(seed=r)
        opt = BayesianOptimizer.from_observations(space, cfg, X, y)
        w0, c0 = time.perf_counter(), time.process_time()
        opt.predict(X[:1])  # fits the GP (cached for the next ask)
        wall_fit.append(time.perf_counter() - w0)
        cpu_fit.append(time.process_time() - c0)
        opt = BayesianOptimizer.from_observations(space, cfg, X, y)
        w0, c0 = time.perf_counter(), time.process_time()
        opt.ask()
        wall_total.append(time.perf_counter() - w0)
        cpu_total.append(time.process_time() - c0)
    med = statistics.median
    return {
        "wall_total_s": round(med(wall_total), 4),
        "wall_fit_s": round(med(wall_fit), 4),
        "wall_acquisition_s": round(max(med(wall_total) - med(wall_fit), 0.0), 4),
        "cpu_total_s": round(med(cpu_total), 4),
        "cpu_fit_s": round(med(cpu_fit), 4),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--budget", type=int, default=60)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="2 seeds, 3 repeats")
    args = parser.parse_args(argv)
    seeds = 2 if args.quick else args.seeds
    repeats = 3 if args.quick else args.repeats
    t_start = time.perf_counter()

    out: dict[str, object] = {
        "machine": {
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "load_avg_1min": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None,
        },
        "config": OptimizerConfig().to_dict(),
    }

    out["overhead_9d"] = {str(n): overhead(n, repeats) for n in (50, 100, 200)}
    out["overhead_target_s_at_200"] = 0.5
    with threadpool_limits(limits=1, user_api="blas"):  # as the optimizer runs (blas_threads=1)
        out["fast_path_9d"] = {str(n): fast_path(n, repeats) for n in (50, 100, 200)}

    space6 = unit_space(6)

    def h6(x: np.ndarray) -> tuple[float, bool]:
        return hartmann6(x), False

    bo_regret, rs_regret, ask_times = [], [], []
    for s in range(seeds):
        best, times = run_bo(h6, space6, OptimizerConfig(seed=s), args.budget)
        bo_regret.append(best - HARTMANN6_MIN)
        ask_times.extend(times)
        rng = np.random.default_rng(1000 + s)
        rs = min(hartmann6(x) for x in rng.random((args.budget, 6)))
        rs_regret.append(rs - HARTMANN6_MIN)
    out["hartmann6"] = {
        "budget": args.budget,
        "seeds": list(range(seeds)),
        "bo_regret": [round(r, 6) for r in bo_regret],
        "bo_median_regret": round(statistics.median(bo_regret), 6),
        "random_regret": [round(r, 6) for r in rs_regret],
        "random_median_regret": round(statistics.median(rs_regret), 6),
        "median_ask_s": round(statistics.median(ask_times), 4),
        "target_median_regret": 0.002,
    }

    def h6_fail(x: np.ndarray) -> tuple[float, bool]:
        if x[5] > 0.8:
            return 5.0, True
        return hartmann6(x), False

    fh: dict[str, object] = {}
    for mode in ("clip", "raw"):
        regrets, n_failed = [], []
        for s in range(seeds):
            opt = BayesianOptimizer(space6, OptimizerConfig(seed=s, failure_handling=mode))
            for _ in range(args.budget):
                (x,) = opt.ask()
                y, failed = h6_fail(x)
                opt.tell(x, y, failed=failed)
            regrets.append(opt.best[1] - HARTMANN6_MIN)
            n_failed.append(int(opt.failed.sum()))
        fh[mode] = {
            "regret": [round(r, 6) for r in regrets],
            "median_regret": round(statistics.median(regrets), 6),
            "failed_evaluations": n_failed,
        }
    out["failure_handling_hartmann6"] = fh
    out["wall_time_s"] = round(time.perf_counter() - t_start, 1)
    json.dump(out, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
