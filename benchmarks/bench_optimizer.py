"""Benchmark of the Bayesian optimizer; prints one JSON document.

Measured:

* ``h6_seq_median_regret``, ``h6_async4_median_regret``, ``h6_batch4_median_regret``:
  Hartmann-6 regret after 60 evaluations, median over seeds (default 10), one
  evaluation at a time, with four evaluations pending at all times (tell the
  oldest, ask one more: what ``vpbo tune --workers 4`` does) and in batches of
  four; the same with the constant liar (``h6_async4_constant_liar_median_regret``),
  and per mode the seeds whose regret stays above 0.1 (the -3.20 local minimum).
  Targets: async4 <= 2 x seq and <= 2e-3; at most one seed in ten above 0.1;
* ``h9_seq_median_regret`` (with ``--with-9d``): Hartmann-6 embedded in a 9-D space shaped
  like the planner's theta (:func:`h9_space`): its first coordinate an integer "horizon"
  0..40 (x1 = N / 40), five continuous coordinates and three that the function ignores;
  regret against the best value on that grid after ``--budget-9d`` evaluations (default
  80), one at a time;
* ``--variant`` (:mod:`bo_variants`) replaces the optimizer of the Hartmann-6 and 9-D runs
  by a proposal strategy that was measured and not kept (``default``: the library's);
* ``--stall-diagnosis 2,5,7,0`` (:func:`stall_diagnosis`): the basins of Hartmann-6 by the
  share of the cube that local descent carries to each, and per seed where the search stands
  after 60 and 150 evaluations;
* ``--design-basins``: per seed, where local descent ends from each point of the initial
  design (:func:`design_basins`), which tells whether the best design point lies in the
  -3.20 basin;
* ``--probe-budget``/``--probe-regions`` set the probes of the design's regions (default:
  :class:`OptimizerConfig`'s, off), so that the same code measures them off and on
  (``--probe-budget 15``); ``--modes`` selects the Hartmann-6 modes and ``--seed0`` the
  first seed;
* ``ask_s_at_200``: wall time of one ask at 200 observations in the paper's 9-D
  space, median over ten consecutive asks (each told before the next), for vpbo
  and, when Optuna is installed (a benchmark-only dependency: ``pip install optuna
  torch``), for Optuna's ``GPSampler`` on the same observations, one thread each,
  in the same run (target: vpbo <= Optuna); ``ask_s_at_100`` likewise; with ``--variant``,
  ``vpbo_variant`` is the variant's ask time beside the library's;
* ``overhead``: wall time of one proposal (GP fit + acquisition) at 50, 100
  and 200 observations in the paper's 9-D space, median over repeats
  (target: <= 0.5 s at 200 on a 2-core machine);
* ``failure_handling``: Hartmann-6 whose evaluations fail (value 5.0, above
  every successful value) when ``x6 > 0.8``, the optimum lying 0.14 inside
  the boundary: median regret of ``clip`` against ``raw``;
* ``fast_path_9d`` (one BLAS thread, as the optimizer runs): whether the hand-written GP numerics of :mod:`vpbo.bo.gp`
  are worth keeping: time of one log-marginal-likelihood + gradient evaluation
  (:class:`~vpbo.bo.gp.MaternLikelihood` against scikit-learn's
  ``log_marginal_likelihood``) and of the posterior mean and std at 4000
  candidates (:class:`~vpbo.bo.gp.Posterior` against ``predict``), at 50, 100
  and 200 observations, with the largest absolute differences.

Run ``python benchmarks/bench_optimizer.py [--seeds 10] [--budget 60] [--quick]``.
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
from bo_variants import VARIANTS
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


def h6_regret(mode: str, config: OptimizerConfig, budget: int, q: int = 4,
              cls: type[BayesianOptimizer] = BayesianOptimizer) -> float:
    """Hartmann-6 regret after ``budget`` evaluations: ``"seq"`` one at a time, ``"async"``
    with ``q`` pending at all times (the oldest told first), ``"batch"`` ``q`` at once;
    ``cls`` is the optimizer (a strategy of :mod:`bo_variants`)."""
    opt = cls(unit_space(6), config)
    if mode == "seq":
        for _ in range(budget):
            (t,) = opt.ask()
            opt.tell(t, hartmann6(t.x))
    elif mode == "batch":
        while opt.n_observations < budget:
            for t in opt.ask(min(q, budget - opt.n_observations)):
                opt.tell(t, hartmann6(t.x))
    else:
        queue = opt.ask(q)
        while queue:
            t = queue.pop(0)
            opt.tell(t, hartmann6(t.x))
            if opt.n_observations + len(queue) < budget:
                queue += opt.ask(1)
    return opt.best[1] - HARTMANN6_MIN


H9_ACTIVE = (0, 1, 3, 4, 6, 8)
"""Coordinates of the 9-D space that carry Hartmann-6's x1..x6 (the rest are ignored)."""

H9_HORIZON_STEPS = 40
"""Grid of the integer first coordinate: x1 = N / 40 for N = 0..40."""


def h9_space() -> Space:
    """Nine dimensions like the planner's theta: an integer horizon first, then eight continuous."""
    dims = [Dimension("N", 0, H9_HORIZON_STEPS, integer=True)]
    dims += [Dimension(f"x{i + 1}", 0.0, 1.0) for i in range(1, 9)]
    return Space(tuple(dims))


def h9(x: np.ndarray) -> float:
    """Hartmann-6 of the active coordinates of a 9-D point of :func:`h9_space`."""
    u = np.asarray(x, dtype=float)[list(H9_ACTIVE)].copy()
    u[0] /= H9_HORIZON_STEPS
    return hartmann6(u)


def h9_min() -> float:
    """Hartmann-6's minimum with x1 on the grid N / 40 (the nearest grid value to 0.2017 is 0.2)."""
    from scipy.optimize import minimize

    x0 = np.array([0.150011, 0.476874, 0.275332, 0.311652, 0.6573])
    res = minimize(lambda v: hartmann6(np.r_[8 / H9_HORIZON_STEPS, v]), x0, method="Nelder-Mead",
                   options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 20000})
    return float(res.fun)


def h9_regret(config: OptimizerConfig, budget: int, f_min: float,
              cls: type[BayesianOptimizer] = BayesianOptimizer) -> float:
    """Regret of one sequential run on :func:`h9` after ``budget`` evaluations."""
    opt = cls(h9_space(), config)
    for _ in range(budget):
        (t,) = opt.ask()
        opt.tell(t, h9(t.x))
    return opt.best[1] - f_min


H6_ARGMIN = np.array([0.20169, 0.150011, 0.476874, 0.275332, 0.311652, 0.6573])
"""Hartmann-6's global minimiser (Dixon & Szegő)."""


def stall_diagnosis(seeds: list[int], budget: int, long_budget: int) -> dict[str, object]:
    """Why expected improvement stalls on Hartmann-6: the shares of the cube that local descent
    (L-BFGS-B from 1000 uniform points) carries to each minimum, and per seed the regret after
    ``budget`` and ``long_budget`` sequential evaluations, the distance of the closest evaluation
    to the global minimiser and the posterior mean and std there after ``budget``."""
    from scipy.optimize import minimize

    starts = np.random.default_rng(1).random((1000, 6))
    ends = [round(float(minimize(hartmann6, u, method="L-BFGS-B", bounds=[(0.0, 1.0)] * 6).fun), 2) for u in starts]
    shares = {str(v): ends.count(v) / len(ends) for v in sorted(set(ends))}
    per_seed = {}
    for s in seeds:
        opt = BayesianOptimizer(unit_space(6), OptimizerConfig(seed=s))
        row: dict[str, float] = {}
        for i in range(long_budget):
            (t,) = opt.ask()
            opt.tell(t, hartmann6(t.x))
            if i + 1 == budget:
                mu, sd = opt.predict(H6_ARGMIN[None, :])
                row |= {"regret": opt.best[1] - HARTMANN6_MIN, "closest_to_argmin": float(
                    np.linalg.norm(opt.X - H6_ARGMIN, axis=1).min()), "mean_at_argmin": float(mu[0]),
                    "std_at_argmin": float(sd[0]), "best": opt.best[1]}
        row[f"regret_at_{long_budget}"] = opt.best[1] - HARTMANN6_MIN
        per_seed[str(s)] = {k: round(v, 5) for k, v in row.items()}
    return {"descent_end_shares": shares, "seeds": per_seed}


def design_basins(seeds: list[int]) -> dict[str, dict[str, object]]:
    """Per seed, where L-BFGS-B descent on Hartmann-6 from each point of the optimizer's initial
    design (10 scrambled Sobol points) ends, the design's points in order of value (best first)."""
    from scipy.optimize import minimize

    out: dict[str, dict[str, object]] = {}
    for s in seeds:
        U = BayesianOptimizer(unit_space(6), OptimizerConfig(seed=s))._sobol_unit(OptimizerConfig().n_initial)
        y = np.array([hartmann6(u) for u in U])
        order = np.argsort(y, kind="stable")
        ends = [round(float(minimize(hartmann6, U[i], method="L-BFGS-B", bounds=[(0.0, 1.0)] * 6).fun), 4)
                for i in order]
        out[str(s)] = {"values_best_first": [round(float(y[i]), 4) for i in order], "descent_ends_best_first": ends}
    return out


def _synthetic(U: np.ndarray) -> np.ndarray:
    return np.sum((U - 0.3) ** 2, axis=1) + 0.3 * np.sin(7.0 * U).sum(axis=1)


def ask_times_vpbo(n_obs: int, steps: int, cls: type[BayesianOptimizer] = BayesianOptimizer) -> list[float]:
    """Wall times [s] of ``steps`` consecutive asks from ``n_obs`` observations (9-D), each told;
    ``cls`` is the optimizer (a strategy of :mod:`bo_variants`)."""
    space = theta_space()
    U = np.random.default_rng(12345).random((n_obs, space.ndim))
    opt = cls.from_observations(space, OptimizerConfig(seed=0), space.from_unit(U), _synthetic(U))
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        (t,) = opt.ask()
        times.append(time.perf_counter() - t0)
        opt.tell(t, float(_synthetic(space.to_unit(t.x[None, :]))[0]))
    return times


def ask_times_optuna(n_obs: int, steps: int) -> list[float] | None:
    """The same for Optuna's GPSampler (one torch thread), or ``None`` without Optuna."""
    try:
        import optuna
        import torch
    except ImportError:
        return None
    torch.set_num_threads(1)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    space = theta_space()
    dists: dict[str, optuna.distributions.BaseDistribution] = {}
    for d in space.dims:
        if d.integer:
            dists[d.name] = optuna.distributions.IntDistribution(int(d.low), int(d.high), step=d.step)
        else:
            dists[d.name] = optuna.distributions.FloatDistribution(d.low, d.high, log=d.log)
    study = optuna.create_study(sampler=optuna.samplers.GPSampler(seed=0))
    U = np.random.default_rng(12345).random((n_obs, space.ndim))
    X = space.from_unit(U)
    for x, y in zip(X, _synthetic(U), strict=True):
        study.add_trial(optuna.trial.create_trial(params=space.params(x), distributions=dists, value=float(y)))
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        trial = study.ask(dists)
        times.append(time.perf_counter() - t0)
        x = np.array([trial.params[n] for n in space.names], dtype=float)
        study.tell(trial, float(_synthetic(space.to_unit(x[None, :]))[0]))
    return times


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
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--seed0", type=int, default=0, help="first seed of the Hartmann-6 and 9-D runs")
    parser.add_argument("--budget", type=int, default=60)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--quick", action="store_true", help="2 seeds, 3 repeats")
    parser.add_argument("--only-h6", action="store_true", help="only the Hartmann-6 and ask-time figures")
    parser.add_argument("--modes", default="seq,async4,batch4,async4_constant_liar",
                        help="Hartmann-6 modes, comma-separated")
    parser.add_argument("--probe-budget", type=int, default=None, help="OptimizerConfig.probe_budget")
    parser.add_argument("--probe-regions", type=int, default=None, help="OptimizerConfig.probe_regions")
    parser.add_argument("--with-9d", action="store_true", help="also Hartmann-6 embedded in 9-D")
    parser.add_argument("--budget-9d", type=int, default=80)
    parser.add_argument("--no-ask-times", action="store_true", help="skip the ask-time figures")
    parser.add_argument("--stall-diagnosis", default="", help="seeds (comma-separated) for stall_diagnosis")
    parser.add_argument("--design-basins", action="store_true",
                        help="where local descent from each design point ends, per seed (design_basins)")
    parser.add_argument("--variant", default="default", choices=sorted(VARIANTS),
                        help="proposal strategy of the Hartmann-6 and 9-D runs (bo_variants.py)")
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
    }
    probe: dict[str, int] = {}
    if args.probe_budget is not None:
        probe["probe_budget"] = args.probe_budget
    if args.probe_regions is not None:
        probe["probe_regions"] = args.probe_regions
    out["config"] = OptimizerConfig(**probe).to_dict()
    out["variant"] = args.variant
    out["seeds"] = [args.seed0, args.seed0 + seeds - 1]
    cls = VARIANTS[args.variant]

    space6 = unit_space(6)

    def h6(x: np.ndarray) -> tuple[float, bool]:
        return hartmann6(x), False

    h6_runs: dict[str, list[float]] = {}
    modes = {"seq": {}, "async4": {}, "batch4": {}, "async4_constant_liar": {"pending_strategy": "constant_liar"}}
    for mode in filter(None, args.modes.split(",")):
        kw = {**modes[mode], **probe}
        h6_runs[mode] = [h6_regret(mode.split("4")[0], OptimizerConfig(seed=s, **kw), args.budget, cls=cls)
                         for s in range(args.seed0, args.seed0 + seeds)]
    for mode, regrets in h6_runs.items():
        out[f"h6_{mode}_median_regret"] = round(statistics.median(regrets), 7)
    out["h6_seeds_above_0.1"] = {mode: sum(r > 0.1 for r in regrets) for mode, regrets in h6_runs.items()}
    out["h6_regrets"] = {mode: [round(r, 6) for r in regrets] for mode, regrets in h6_runs.items()}
    if "seq" in h6_runs and "async4" in h6_runs:
        out["h6_async4_over_seq"] = round(out["h6_async4_median_regret"] / out["h6_seq_median_regret"], 2)
    out["h6_targets"] = {"async4_over_seq_max": 2.0, "async4_median_regret_max": 2e-3, "seeds_above_0.1_max": 1}

    if args.with_9d:
        f_min = h9_min()
        regrets9 = [h9_regret(OptimizerConfig(seed=s, **probe), args.budget_9d, f_min, cls=cls)
                    for s in range(args.seed0, args.seed0 + seeds)]
        out["h9_min_on_grid"] = round(f_min, 6)
        out["h9_budget"] = args.budget_9d
        out["h9_seq_median_regret"] = round(statistics.median(regrets9), 7)
        out["h9_seq_regrets"] = [round(r, 6) for r in regrets9]
        out["h9_seeds_above_0.1"] = sum(r > 0.1 for r in regrets9)

    if args.design_basins:
        out["design_basins"] = design_basins(list(range(args.seed0, args.seed0 + seeds)))

    if args.stall_diagnosis:
        out["stall_diagnosis"] = stall_diagnosis([int(v) for v in args.stall_diagnosis.split(",")], args.budget, 150)

    for n_obs in () if args.no_ask_times else (100, 200):
        with threadpool_limits(limits=1, user_api="blas"):
            ours = ask_times_vpbo(n_obs, 10)
            variant = ask_times_vpbo(n_obs, 10, cls) if cls is not BayesianOptimizer else None
            theirs = ask_times_optuna(n_obs, 10)
        out[f"ask_s_at_{n_obs}"] = {
            "vpbo": round(statistics.median(ours), 4),
            **({} if variant is None else {"vpbo_variant": round(statistics.median(variant), 4)}),
            "optuna_gp": None if theirs is None else round(statistics.median(theirs), 4),
        }
    if not args.no_ask_times and out["ask_s_at_200"]["optuna_gp"] is not None:
        out["ask_s_at_200"]["vpbo_over_optuna"] = round(
            out["ask_s_at_200"]["vpbo"] / out["ask_s_at_200"]["optuna_gp"], 2)

    rs_regret = []
    for s in range(seeds):
        rng = np.random.default_rng(1000 + s)
        rs_regret.append(min(hartmann6(x) for x in rng.random((args.budget, 6))) - HARTMANN6_MIN)
    out["hartmann6_random_search_median_regret"] = round(statistics.median(rs_regret), 6)
    if args.only_h6:
        out["wall_time_s"] = round(time.perf_counter() - t_start, 1)
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0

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
                (trial,) = opt.ask()
                y, failed = h6_fail(trial.x)
                opt.tell(trial, y, failed=failed)
            regrets.append(opt.best[1] - HARTMANN6_MIN)
            n_failed.append(int(opt.failed.sum()))
        fh[mode] = {
            "regret": [round(r, 6) for r in regrets],
            "median_regret": round(statistics.median(regrets), 6),
            "failed_evaluations": n_failed,
        }
    out["failure_handling_hartmann6"] = fh
    out["overhead_9d"] = {str(n): overhead(n, repeats) for n in (50, 100, 200)}
    out["overhead_target_s_at_200"] = 0.5
    with threadpool_limits(limits=1, user_api="blas"):  # as the optimizer runs (blas_threads=1)
        out["fast_path_9d"] = {str(n): fast_path(n, repeats) for n in (50, 100, 200)}
    out["wall_time_s"] = round(time.perf_counter() - t_start, 1)
    json.dump(out, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
