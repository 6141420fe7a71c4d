"""The paper's Table I: does OFR make Bayesian optimization converge faster?

For every objective (the baseline of Fröhlich et al., OFR, Ablations 1-3)
and seed, one tuning run of VPMPCC on a track; per run the optimal lap time
(the lap time of the evaluation with the lowest ``J``) and the convergence
iteration (the paper's: the last iteration at which the best ``J``
improved). Because each objective's ``J`` has its own scale, a second,
objective-free convergence measure is reported too: the first iteration at
which a successful evaluation reached a lap time within each of
``target_tolerances`` (2 %, 1 % and 0.5 %) of the best optimal lap time of all
runs. Medians and quartiles over seeds, and the paper's ratios from the
medians: training efficiency ``(N_BL − N) / N_BL`` and lap-time change ``(T − T_BL) / T_BL``.

The slip-angle comparison (the paper's Fig. 6b) races each run's optimum
for ``slip_laps`` laps after a warm-up lap and collects the body slip angle
``|atan2(v_y, v_x)|`` at speeds above 1 m/s.

Every run lives in ``out/<objective>/seed<k>/`` as a normal tuning
directory, so an interrupted experiment resumes where it stopped.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from vpbo.experiments.common import provenance, race, setup_for, write_csv, write_json
from vpbo.objective import KINDS
from vpbo.tuning import LapSettings, RunOptions, TuningResult, TuningSettings, run_tuning, theta_of

OBJECTIVES: tuple[str, ...] = ("baseline", *(k for k in KINDS if k != "baseline"))
"""The objectives of Table I, baseline first."""

PAPER_TABLE1: dict[str, dict[str, float]] = {
    "baseline": {"lap_time": 17.73, "convergence_iteration": 133},
    "ofr": {"lap_time": 16.12, "convergence_iteration": 76},
    "ablation1": {"lap_time": 16.33, "convergence_iteration": 121},
    "ablation2": {"lap_time": 17.18, "convergence_iteration": 84},
    "ablation3": {"lap_time": 16.06, "convergence_iteration": 79},
}
"""The paper's Table I (real-car track, D_ref 62.8 m)."""


@dataclass(frozen=True)
class Table1Config:
    """Settings of the Table I experiment.

    Attributes
    ----------
    track
        Built-in track name or track file.
    planner
        Planner tuned (``"vpmpcc"``).
    objectives
        Objectives compared; ``"baseline"`` must be among them for the ratios.
    seeds
        Optimizer seeds, one run per objective and seed.
    iterations
        Evaluations per run.
    workers
        Evaluations in parallel within a run.
    n_initial
        Size of the initial quasi-random design (``None``: the optimizer's default).
    laps
        Laps per evaluation (``None``: the tuning default).
    slip_laps
        Laps raced with each optimum for the slip-angle distribution (0 skips).
    target_tolerances
        Relative lap-time tolerances of the objective-free convergence measure [-],
        loosest first.
    """

    track: str = "four_corners"
    planner: str = "vpmpcc"
    objectives: tuple[str, ...] = OBJECTIVES
    seeds: tuple[int, ...] = tuple(range(10))
    iterations: int = 200
    workers: int = 2
    n_initial: int | None = None
    laps: LapSettings | None = None
    slip_laps: int = 2
    target_tolerances: tuple[float, ...] = (0.02, 0.01, 0.005)


def run_dir(out: Path, objective: str, seed: int) -> Path:
    """Directory of one run."""
    return out / objective / f"seed{seed}"


def run_table1(
    out: str | Path, config: Table1Config = Table1Config(), progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Run (or resume) every tuning run of Table I, then summarize.

    Parameters
    ----------
    out
        Output directory; one sub-directory per run, plus ``table1.json``,
        ``table1_runs.csv`` and the figures.
    config
        The experiment's settings.
    progress
        Called with a one-line message after every run.

    Returns
    -------
    dict
        The content of ``table1.json`` (see :func:`summarize_table1`).
    """
    out = Path(out)
    setup = setup_for(config.track, config.planner)
    # Seed by seed, every objective within a seed, so that an interrupted experiment
    # holds the same seeds for every objective.
    for seed in config.seeds:
        for objective in config.objectives:
            d = run_dir(out, objective, seed)
            settings = TuningSettings().with_options(objective=objective, seed=seed, n_initial=config.n_initial)
            if config.laps is not None:
                settings = replace(settings, laps=config.laps)
            done = 0
            if (d / "evaluations.jsonl").is_file():
                done = len(TuningResult.load(d).history)
            if done < config.iterations:
                run_tuning(setup, settings, RunOptions(iterations=config.iterations, out_dir=d, resume=done > 0,
                                                       workers=config.workers))
            if progress is not None:
                res = TuningResult.load(d)
                best = res.best
                lap = f"{best.lap_time:.3f} s" if best is not None and best.lap_time is not None else "-"
                progress(f"{objective} seed {seed}: {len(res.history)} evaluations, best lap {lap}, "
                         f"converged at {res.convergence_iteration}")
    return summarize_table1(out, config)


def _first_within(result: TuningResult, target: float) -> int | None:
    for r in result.history:
        if r.ok and r.lap_time is not None and r.lap_time <= target:
            return r.iteration
    return None


def _stats(values: list[float | None]) -> dict[str, float | None]:
    """Median, quartiles and range of the values; ``inf`` (never reached) counts, ``None`` is dropped."""
    v = np.array([x for x in values if x is not None and not np.isnan(x)], dtype=float)
    if v.size == 0:
        return {"median": None, "q25": None, "q75": None, "min": None, "max": None, "n": 0}
    q25, med, q75 = np.percentile(v, [25, 50, 75], method="nearest")

    def finite(x: float) -> float | None:
        return float(x) if np.isfinite(x) else None

    return {"median": finite(med), "q25": finite(q25), "q75": finite(q75), "min": finite(v.min()),
            "max": finite(v.max()), "n": int(v.size)}


def summarize_table1(out: str | Path, config: Table1Config = Table1Config()) -> dict[str, Any]:
    """Summarize the runs in ``out`` into ``table1.json``, ``table1_runs.csv`` and figures.

    Returns
    -------
    dict
        ``runs`` (per run: objective, seed, evaluations, successes, optimal
        lap time [s], convergence iteration, ``iterations_within_<k>``: the
        first iteration within each tolerance ``k`` ("2%", ...) of the best
        optimum, share of failed evaluations, fastest successful lap time of
        the run [s]), ``objectives`` (medians and quartiles over seeds, per
        tolerance the iterations and the runs reaching it, the paper's ratios
        against the baseline), ``target_lap_times`` (per tolerance) [s],
        ``slip`` (percentiles of the body slip angle [rad] along the
        optima), ``paper`` (the paper's Table I) and provenance.
    """
    out = Path(out)
    results = {(o, s): TuningResult.load(run_dir(out, o, s)) for o in config.objectives for s in config.seeds
               if (run_dir(out, o, s) / "evaluations.jsonl").is_file()}
    best_laps = [r.best.lap_time for r in results.values() if r.best is not None and r.best.lap_time is not None]
    best_lap = min(best_laps) if best_laps else float("nan")
    targets = {tolerance_key(t): (1.0 + t) * best_lap for t in config.target_tolerances}
    runs: list[dict[str, Any]] = []
    for (o, s), res in results.items():
        best = res.best
        runs.append({
            "objective": o, "seed": s, "evaluations": len(res.history),
            "successful": int(np.sum(~res.failed)) if len(res.history) else 0,
            "optimal_lap_time": None if best is None else best.lap_time,
            "optimal_iteration": None if best is None else best.iteration,
            "convergence_iteration": res.convergence_iteration,
            **{f"iterations_within_{k}": _first_within(res, lap) for k, lap in targets.items()},
            "failure_rate": float(np.mean(res.failed)) if len(res.history) else None,
            "fastest_lap_time": min((r.lap_time for r in res.history if r.ok and r.lap_time is not None),
                                    default=None),
        })
    objectives: dict[str, Any] = {}
    for o in config.objectives:
        rows = [r for r in runs if r["objective"] == o]
        objectives[o] = {
            "optimal_lap_time": _stats([r["optimal_lap_time"] for r in rows]),
            "convergence_iteration": _stats([float(r["convergence_iteration"]) for r in rows]),
            "iterations_to_target": {k: _stats([
                float(r[f"iterations_within_{k}"]) if r[f"iterations_within_{k}"] is not None else float("inf")
                for r in rows
            ]) for k in targets},
            "runs_reaching_target": {k: sum(1 for r in rows if r[f"iterations_within_{k}"] is not None)
                                     for k in targets},
            "failure_rate": _stats([r["failure_rate"] for r in rows]),
            "fastest_lap_time": _stats([r["fastest_lap_time"] for r in rows]),
            "runs": len(rows),
        }
    base = objectives.get("baseline")
    if base is not None:
        for stats in objectives.values():
            stats["vs_baseline"] = _ratios(base, stats)
    slip = _slip_angles(results, config) if config.slip_laps > 0 else {}
    summary = {
        "config": {**asdict(config), "laps": None if config.laps is None else asdict(config.laps)},
        "target_lap_times": targets,
        "runs": runs,
        "objectives": objectives,
        "slip": {k: v for k, v in slip.items() if k != "samples"},
        "paper": PAPER_TABLE1,
        **provenance(),
    }
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "table1.json", summary)
    write_csv(out / "table1_runs.csv", runs)
    _figures(out, results, config, slip.get("samples", {}))
    return summary


def tolerance_key(tolerance: float) -> str:
    """Key of a relative tolerance in the summary: ``0.02`` -> ``"2%"``, ``0.005`` -> ``"0.5%"``."""
    return f"{100.0 * tolerance:g}%"


def ratio_of(base: dict[str, Any], stats: dict[str, Any], sign: float) -> float | None:
    """``sign * (b - v) / b`` of the medians ``b`` (baseline) and ``v``, or ``None``."""
    b, v = base["median"], stats["median"]
    if b is None or v is None or not np.isfinite(b) or not np.isfinite(v) or b == 0:
        return None
    return float(sign * (b - v) / b)


def _ratios(base: dict[str, Any], stats: dict[str, Any]) -> dict[str, Any]:
    def ratio(key: str, sign: float) -> float | None:
        return ratio_of(base[key], stats[key], sign)

    return {
        "training_efficiency": ratio("convergence_iteration", 1.0),
        "training_efficiency_to_target": {
            k: ratio_of(base["iterations_to_target"][k], stats["iterations_to_target"][k], 1.0)
            for k in base.get("iterations_to_target", {}) if k in stats.get("iterations_to_target", {})
        },
        "lap_time_change": ratio("optimal_lap_time", -1.0),
    }


def _slip_angles(results: dict[tuple[str, int], TuningResult], config: Table1Config) -> dict[str, Any]:
    setup = setup_for(config.track, config.planner)
    samples: dict[str, list[float]] = {}
    for (o, _s), res in results.items():
        if o not in ("ofr", "ablation3") or res.best is None:
            continue
        log = race(setup, theta_of(res.best), 1 + config.slip_laps)
        rows = log.samples[log.column("lap") >= 1]
        v = np.hypot(rows[:, 4], rows[:, 5])
        beta = np.abs(np.arctan2(rows[:, 5], rows[:, 4]))[v > 1.0]
        samples.setdefault(o, []).extend(beta.tolist())
    out: dict[str, Any] = {"samples": samples}
    for o, vals in samples.items():
        arr = np.asarray(vals)
        out[o] = {"p50": float(np.percentile(arr, 50)), "p90": float(np.percentile(arr, 90)),
                  "p99": float(np.percentile(arr, 99)), "max": float(arr.max()), "n": int(arr.size)}
    return out


def _figures(out: Path, results: dict[tuple[str, int], TuningResult], config: Table1Config,
             slip: dict[str, list[float]]) -> None:
    from matplotlib.figure import Figure

    from vpbo.viz.track import save_figure
    from vpbo.viz.tuning import best_so_far

    fig = Figure(figsize=(7.0, 4.5))
    ax = fig.add_subplot()
    for o in config.objectives:
        curves = []
        for s in config.seeds:
            res = results.get((o, s))
            if res is None or not res.history:
                continue
            lap = np.array([r.lap_time if r.ok and r.lap_time is not None else np.nan for r in res.history])
            # Lap time of the best-J evaluation so far (what the optimizer would return at each iteration).
            J = np.where(res.failed, np.inf, res.J)
            idx = np.array([int(np.argmin(J[: i + 1])) for i in range(len(J))])
            best = np.where(np.isfinite(best_so_far(res.J, res.failed)), lap[idx], np.nan)
            curves.append(best)
        if not curves:
            continue
        n = min(len(c) for c in curves)
        stack = np.vstack([c[:n] for c in curves])
        it = np.arange(1, n + 1)
        med = np.full(n, np.nan)
        cols = np.any(np.isfinite(stack), axis=0)
        med[cols] = np.nanmedian(stack[:, cols], axis=0)
        ax.plot(it, med, label=o)
    ax.set_xlabel("iteration")
    ax.set_ylabel("lap time of the best θ so far [s] (median over seeds)")
    ax.legend(fontsize="small")
    ax.set_title(f"Table I runs on {config.track}")
    save_figure(fig, out / "table1_convergence.png", dpi=120)

    if slip:
        fig = Figure(figsize=(6.0, 4.0))
        ax = fig.add_subplot()
        bins = np.linspace(0.0, max(max(v) for v in slip.values() if v) + 1e-6, 40).tolist()
        for o, vals in slip.items():
            ax.hist(vals, bins=bins, alpha=0.5, density=True, label=o)
        ax.set_yscale("log")
        ax.set_xlabel("|body slip angle| [rad]")
        ax.set_ylabel("density (log scale)")
        ax.legend()
        ax.set_title("slip angle along the optimal laps")
        save_figure(fig, out / "table1_slip.png", dpi=120)
