"""Cost of closed-loop tuning evaluations, and of a full ``vpbo tune`` run.

Prints JSON. The default run evaluates ``--evaluations`` points (the shipped
default θ first, then the Sobol design and EI proposals) one by one on
``four_corners`` and reports the median wall time per evaluation (overall,
and of the successful ones, which drive all three laps), the optimizer's
time per proposal and the compile share. The solver cache starts empty (a
fresh temporary directory) unless ``--warm-cache`` is given, so the compile
time of a first run on a new machine is included.

``--full`` runs the 200-evaluation, 2-worker tuning of ``four_corners`` that
the README reports (target: under 10 minutes of wall time); ``busy_share`` is
the workers' busy time over ``workers`` times the wall time.

``--setup-ab N`` measures what the set-up kept between evaluations saves
(:class:`vpbo.tuning.evaluation.SetupCache`): N points of the Sobol design,
each evaluated alternately with the cache and without it (everything loaded
again, as every evaluation once did), in one process, so that both routes
see the same load of a shared machine; it reports the median wall and CPU
time of each route and checks that both give the same J.

Usage::

    python benchmarks/bench_tune.py [--evaluations N] [--warm-cache] [--full] [--workers 2] [--out DIR]
    python benchmarks/bench_tune.py --setup-ab 6 [--warm-cache]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

from scipy.stats import qmc

from vpbo.bo import OptimizerConfig
from vpbo.race import make_setup
from vpbo.track import load_track
from vpbo.tuning import ClosedLoopEvaluator, RunOptions, TuningSettings, run_tuning
from vpbo.tuning.evaluation import SetupCache
from vpbo.tuning.problem import TuningProblem


def _summary(result, wall: float) -> dict[str, object]:
    s = result.summary()
    walls = [r.wall_time for r in result.history]
    ok = [r.wall_time for r in result.history if r.ok]
    return {
        "evaluations": s["evaluations"],
        "successful": s["successful"],
        "failures": s["failures"],
        "median_evaluation_s": statistics.median(walls) if walls else None,
        "median_successful_evaluation_s": statistics.median(ok) if ok else None,
        "max_evaluation_s": max(walls) if walls else None,
        "compile_s": s["compile_time"],
        "evaluation_s": s["evaluation_time"],
        "compile_share": s["compile_share"],
        "compile_share_of_wall": s["compile_time"] / wall if wall > 0 else None,
        "wall_s": wall,
        "best_J": None if s["best"] is None else s["best"]["J"],
        "best_lap_time_s": None if s["best"] is None else s["best"]["lap_time"],
        "best_theta": None if s["best"] is None else s["best"]["theta"],
        "convergence_iteration": s["convergence_iteration"],
    }


def run(evaluations: int, workers: int, out: Path, seed: int) -> dict[str, object]:
    """Tune four_corners for ``evaluations`` evaluations into ``out``."""
    t_setup = time.perf_counter()
    setup = make_setup(load_track("four_corners"), "vpmpcc")
    setup_s = time.perf_counter() - t_setup
    settings = TuningSettings(optimizer=OptimizerConfig(seed=seed), start_from_default=True)
    t0 = time.perf_counter()
    result = run_tuning(setup, settings, RunOptions(iterations=evaluations, out_dir=out, workers=workers))
    wall = time.perf_counter() - t0
    out_json = _summary(result, wall)
    out_json["setup_s"] = setup_s
    out_json["workers"] = workers
    out_json["busy_share"] = out_json["evaluation_s"] / (workers * wall) if wall > 0 else None
    if workers == 1 and result.history:
        busy = sum(r.wall_time for r in result.history)
        out_json["loop_overhead_per_evaluation_s"] = (wall - busy) / len(result.history)
    return out_json


def setup_ab(points: int, rounds: int = 2) -> dict[str, object]:
    """``points`` Sobol points of ``four_corners``, each evaluated ``rounds`` times by each route, alternately."""
    setup = make_setup(load_track("four_corners"), "vpmpcc")
    problem = TuningProblem.from_settings(setup, TuningSettings())
    plain, kept = ClosedLoopEvaluator(problem), ClosedLoopEvaluator(problem, SetupCache())
    unit = qmc.Sobol(d=problem.space.ndim, scramble=True, seed=0).random(points)
    xs = [tuple(float(v) for v in x) for x in problem.space.from_unit(unit)]
    kept(xs[0])  # the cache's first load, and the compile on a fresh cache, outside the timing
    walls: dict[str, list[float]] = {"plain": [], "kept": []}
    cpus: dict[str, list[float]] = {"plain": [], "kept": []}
    setup_parts: dict[str, list[float]] = {"plain": [], "kept": []}
    same = True
    for k in range(rounds):
        for x in xs:
            order = (("plain", plain), ("kept", kept)) if k % 2 == 0 else (("kept", kept), ("plain", plain))
            js = []
            for name, evaluator in order:
                t0, c0 = time.perf_counter(), time.process_time()
                out = evaluator(x)
                walls[name].append(time.perf_counter() - t0)
                cpus[name].append(time.process_time() - c0)
                setup_parts[name].append(out.load_time + out.build_time)
                js.append(out.J)
            same = same and js[0] == js[1]
    med = {name: statistics.median(v) for name, v in walls.items()}
    return {
        "points": points, "rounds": rounds,
        "median_evaluation_plain_s": med["plain"], "median_evaluation_kept_s": med["kept"],
        "median_cpu_plain_s": statistics.median(cpus["plain"]), "median_cpu_kept_s": statistics.median(cpus["kept"]),
        "cpu_saving_share": 1.0 - sum(cpus["kept"]) / sum(cpus["plain"]),
        "median_setup_plain_s": statistics.median(setup_parts["plain"]),
        "median_setup_kept_s": statistics.median(setup_parts["kept"]),
        "saving_share": 1.0 - med["kept"] / med["plain"],
        "same_J": same,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--evaluations", type=int, default=12)
    parser.add_argument("--full", action="store_true", help="200 evaluations with --workers workers")
    parser.add_argument("--workers", type=int, default=2, help="workers of the --full run")
    parser.add_argument("--warm-cache", action="store_true", help="keep the user's solver cache")
    parser.add_argument("--out", type=Path, default=None, help="directory of the run (default: temporary)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--setup-ab", type=int, default=0, metavar="N",
                        help="compare N points with and without the set-up cache, alternately")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        if not args.warm_cache:
            os.environ["VPBO_CACHE_DIR"] = str(Path(tmp) / "cache")
        if args.setup_ab:
            print(json.dumps({"benchmark": "tune_setup_ab", "track": "four_corners", **setup_ab(args.setup_ab)},
                             indent=2))
            return
        n = 200 if args.full else args.evaluations
        workers = args.workers if args.full else 1
        out = args.out if args.out is not None else Path(tmp) / "run"
        report = {
            "benchmark": "tune_full" if args.full else "tune_evaluations",
            "track": "four_corners",
            "fresh_cache": not args.warm_cache,
            "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                        "processor": platform.processor() or platform.machine()},
            **run(n, workers, out, args.seed),
        }
        if args.full:
            report["target_wall_s"] = 600.0
            report["within_target"] = bool(report["wall_s"] < 600.0)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
