"""Planner speed: closed-loop solve times per tick for several horizons, beside plain IPOPT.

For each horizon N this races one flying lap of VPMPCC (RTI, compiled, the
direct HPIPM loop) on four_corners and records every tick's computation time
(projection, warm start, QP assembly and HPIPM), races the same lap with the
QP solved through CasADi's HPIPM interface instead, then re-solves a sample
of the same OCPs with plain IPOPT (no code generation) from the same warm
starts, and races the same lap with the fully converged SQP scheme to
compare lap times; when the default planner uses the dynamic prediction model, it also
races the same lap with the kinematic one, side by side. ``profile_ms`` is the
planner's profile of a tick over both laps (:attr:`vpbo.planner.mpcc.MpccPlanner.profile`):
mean ms per tick of the projection, the warm start, the references, the stage
functions with their Jacobians, the QP set-up, HPIPM, the read-out of the
solution, the rest of the solver call and the logging. Prints one JSON object.

``--tick-only`` races the RTI laps alone (tick times and profile, no other
solver), and ``--repeat R`` races them R times with a fresh planner and keeps
every tick; it runs against any vpbo on ``PYTHONPATH`` (a release without the
profile reports none), so two releases can be timed alternately with the same
script; ``tick_cpu_ms`` is the CPU time of the planner's thread per tick of the whole race (``time.thread_time``
around each step: on a loaded machine it counts the tick's own work, not the waits for a
core, and compares releases more steadily than the wall time). ``--cache DIR`` keeps the
compiled libraries there instead of in a temporary directory. ``hpipm`` names the HPIPM and
BLASFEO the planner links: CasADi's, or the one ``$VPBO_HPIPM_DIR`` names
(:mod:`vpbo.planner.hpipm_build`).

Usage: python benchmarks/bench_planner.py [--horizons 20 30 45 60] [--ipopt-samples 40]
       [--tick-only] [--repeat 1] [--cache DIR]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import tempfile
import time

import numpy as np

from vpbo.planner import codegen
from vpbo.planner.solver import IpoptSolver
from vpbo.planner.spec import KINEMATIC_ADDITIONS
from vpbo.planner.theta import default_params
from vpbo.race import RaceConfig, RaceLog, SetupOptions, make_controller, make_setup, run_race
from vpbo.track import load_track


def _tick_ms(log: RaceLog) -> np.ndarray:
    """Computation time of every control tick of the second lap (the whole run if it has one) [ms]."""
    lap = log.lap_samples(1) if len(log.laps) > 1 else log.samples
    ct = lap[:, 12]
    return ct[np.isfinite(ct)] * 1e3


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--horizons", type=int, nargs="+", default=[20, 30, 45, 60])
    ap.add_argument("--ipopt-samples", type=int, default=40)
    ap.add_argument("--tick-only", action="store_true", help="race the RTI laps alone")
    ap.add_argument("--repeat", type=int, default=1, help="RTI races per horizon (--tick-only)")
    ap.add_argument("--cache", default=None, help="solver cache directory (default: a temporary one)")
    args = ap.parse_args()
    keep = contextlib.nullcontext(args.cache) if args.cache else tempfile.TemporaryDirectory()
    with keep as cache:
        os.environ["VPBO_CACHE_DIR"] = cache
        if args.tick_only:
            _tick_only(args.horizons, args.repeat)
            return
        t0 = time.perf_counter()
        track = load_track("four_corners")
        setup = make_setup(track, "vpmpcc")
        model = setup.spec.model
        funcs = codegen.load_stage_functions("vpmpcc", True, model=model)
        compile_wall = time.perf_counter() - t0
        kin_spec = setup.spec
        if model != "kinematic":
            kin_setup = make_setup(track, "vpmpcc", options=SetupOptions(additions=KINEMATIC_ADDITIONS))
            kin_spec = kin_setup.spec
            kin_funcs = codegen.load_stage_functions("vpmpcc", True, model=kin_spec.model)
        base = default_params("vpmpcc").theta
        results = []
        for n in args.horizons:
            theta = type(base)(**{**base.to_dict(), "N_p": n})
            planner = make_controller(setup, theta, funcs=funcs)
            captured: list[tuple] = []
            solver = planner._solver
            orig = solver.solve

            def recording(x0, X, U, P, q, _orig=orig, captured=captured):
                captured.append((x0.copy(), X.copy(), U.copy(), P.copy(), q.copy()))
                return _orig(x0, X, U, P, q)

            solver.solve = recording  # type: ignore[method-assign]
            cfg = RaceConfig(laps=2, lap_timeout=40)
            log = run_race(planner, setup.make_simulator(), track, setup.reference, cfg)
            ct = _tick_ms(log)
            profile = planner.profile
            cas_setup = make_setup(track, "vpmpcc", spec=setup.spec.replace(qp_interface="casadi"))
            cas = make_controller(cas_setup, theta, funcs=funcs)
            ct_cas = _tick_ms(run_race(cas, cas_setup.make_simulator(), track, cas_setup.reference, cfg))
            ct_kin = ct
            if model != "kinematic":
                kin = make_controller(kin_setup, theta, funcs=kin_funcs)
                ct_kin = _tick_ms(run_race(kin, kin_setup.make_simulator(), track, kin_setup.reference, cfg))
            ipopt = IpoptSolver("vpmpcc", True, n, (planner._lbu, planner._ubu), model=model)
            idx = np.linspace(len(captured) // 2, len(captured) - 1, args.ipopt_samples).astype(int)
            t_ipopt, t_rti = [], []
            for i in idx:
                x0, X, U, P, q = captured[i]
                t = time.perf_counter()
                ipopt.solve(x0, X, U, P, q)
                t_ipopt.append(time.perf_counter() - t)
                t = time.perf_counter()
                orig(x0, X, U, P, q)
                t_rti.append(time.perf_counter() - t)
            sqp_setup = make_setup(track, "vpmpcc", spec=setup.spec.replace(scheme="sqp"))
            sqp = make_controller(sqp_setup, theta, funcs=funcs)
            log_sqp = run_race(sqp, sqp_setup.make_simulator(), track, sqp_setup.reference, cfg)
            lt = [lap.lap_time for lap in log.laps]
            lt_sqp = [lap.lap_time for lap in log_sqp.laps]
            results.append({
                "N": n,
                "laps_completed": log.completed_laps,
                "tick_ms": {"mean": float(ct.mean()), "p50": float(np.median(ct)),
                            "p99": float(np.percentile(ct, 99)), "max": float(ct.max())},
                "qp_interface": solver.interface,
                "profile_ms": {**profile, "sum": float(sum(profile.values()))},
                "kinematic_tick_ms": {"mean": float(ct_kin.mean()), "p99": float(np.percentile(ct_kin, 99))},
                "over_kinematic_tick": float(ct.mean() / ct_kin.mean()),
                "qp_only_ms_median": float(np.median(t_rti) * 1e3),
                "casadi_interface_tick_ms_mean": float(ct_cas.mean()),
                "casadi_interface_over_tick": float(ct_cas.mean() / ct.mean()),
                "ipopt_ms_median": float(np.median(t_ipopt) * 1e3),
                "ipopt_over_rti_tick": float(np.median(t_ipopt) * 1e3 / np.median(ct)),
                "lap_time_rti": lt[-1] if lt else None,
                "lap_time_converged_sqp": lt_sqp[-1] if lt_sqp else None,
                "lap_time_rel_diff": (abs(lt[-1] - lt_sqp[-1]) / lt_sqp[-1]) if lt and lt_sqp else None,
            })
    print(json.dumps({"benchmark": "planner", "model": model, "hpipm": _hpipm(), "compile_s": compile_wall,
                      "results": results}, indent=2))


def _hpipm() -> dict[str, object] | None:
    """The HPIPM and BLASFEO the planner links (None for a release without ``hpipm_build``)."""
    try:
        from vpbo.planner import hpipm_build
    except ImportError:
        return None
    install = hpipm_build.resolve()
    return None if install is None else {"origin": install.origin, "blasfeo_target": install.target}


def _cpu_timed(step, out: list[float]):
    """``step`` that appends the CPU time of the calling thread per call [s] to ``out``."""

    def timed(obs):
        t = time.thread_time()
        result = step(obs)
        out.append(time.thread_time() - t)
        return result

    return timed


def _tick_only(horizons: list[int], repeat: int) -> None:
    """Print the RTI tick times and profile of ``repeat`` two-lap races per horizon (JSON)."""
    track = load_track("four_corners")
    setup = make_setup(track, "vpmpcc")
    model = setup.spec.model
    funcs = codegen.load_stage_functions("vpmpcc", True, model=model)
    base = default_params("vpmpcc").theta
    results = []
    for n in horizons:
        theta = type(base)(**{**base.to_dict(), "N_p": n})
        ticks, laps, profiles, cpu = [], [], [], []
        for _ in range(repeat):
            planner = make_controller(setup, theta, funcs=funcs)
            planner.step = _cpu_timed(planner.step, cpu)  # type: ignore[method-assign]
            log = run_race(planner, setup.make_simulator(), track, setup.reference, RaceConfig(laps=2, lap_timeout=40))
            ticks.append(_tick_ms(log))
            laps.append([lap.lap_time for lap in log.laps])
            profiles.append(getattr(planner, "profile", None))
        ct = np.concatenate(ticks)
        cpu_ms = np.array(cpu) * 1e3
        entry: dict[str, object] = {
            "N": n, "races": repeat, "lap_times": laps,
            "tick_ms": {"mean": float(ct.mean()), "p50": float(np.median(ct)),
                        "p99": float(np.percentile(ct, 99)), "max": float(ct.max())},
            "race_means_ms": [float(t.mean()) for t in ticks],
            "tick_cpu_ms": {"mean": float(cpu_ms.mean()), "p50": float(np.median(cpu_ms)),
                            "p99": float(np.percentile(cpu_ms, 99))},
        }
        if profiles[0] is not None:
            prof = {k: float(np.mean([p[k] for p in profiles])) for k in profiles[0]}
            entry["profile_ms"] = {**prof, "sum": float(sum(prof.values()))}
        results.append(entry)
    print(json.dumps({"benchmark": "planner", "mode": "tick-only", "model": model, "hpipm": _hpipm(),
                      "results": results}, indent=2))


if __name__ == "__main__":
    main()
