"""The paper's Table II: does VPMPCC race closer to the limit than MPCC and VTAPP?

VPMPCC and MPCC are tuned with OFR on the track (one run each, resumable,
in ``out/tune-<planner>/``); from each run the optimum is the lowest-``J``
evaluation among the ``validate_top`` best that completes ``laps``
consecutive laps (:func:`~vpbo.tuning.validation.validate_candidates`), written as
``validation.json`` and ``best.json`` (its params file) in the run's directory. Each
optimum and VTAPP then race ``laps`` laps from a standing start with the
planners' friction-aware limit on (the default) and, as a second table,
off (the paper's formulation), with the same θ. Every column of the
paper's Table II is reported beside the limits row, with crashes and
fallbacks. The single-lap figures (the paper's Figs. 7 and 8) show the
second lap of each run: the trajectories through the sharpest corner, the
speed over the lap and the plan cost over time.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vpbo.control import OCP_PLANNERS, PLANNER_NAMES
from vpbo.experiments.common import limits_row, provenance, race, setup_for, table2_row, write_csv, write_json
from vpbo.race import RaceLog
from vpbo.tuning import (
    RunOptions,
    TuningResult,
    TuningSettings,
    run_tuning,
    theta_of,
    validate_candidates,
    write_validation,
)

PAPER_TABLE2: dict[str, dict[str, Any]] = {
    "limits": {"mean_lap_time": 15.88, "mean_vp": 3.95, "max_speed": 9.16},
    "mpcc": {"mean_lap_time": 30.44, "lap_time_gap": 0.4782, "mean_vp": 2.16, "vp_ratio": 0.5451,
             "max_speed": 4.91, "laps": 7, "std_ct": 19.52, "mean_ct": 36.37, "std_cost": 6.16, "std_ax": 0.65},
    "vtapp": {"mean_lap_time": 19.90, "lap_time_gap": 0.2018, "mean_vp": 3.16, "vp_ratio": 0.7982,
              "max_speed": 6.25, "laps": 25, "std_ax": 1.03},
    "vpmpcc": {"mean_lap_time": 17.05, "lap_time_gap": 0.0682, "mean_vp": 3.68, "vp_ratio": 0.9318,
               "max_speed": 6.39, "laps": 25, "std_ct": 4.64, "mean_ct": 7.04, "std_cost": 1.49, "std_ax": 1.39},
}
"""The paper's Table II (real F1TENTH car, 25 laps)."""

ROW_ORDER: tuple[str, ...] = tuple(sorted(PLANNER_NAMES, key=lambda n: PAPER_TABLE2[n]["mean_lap_time"]))
"""The planners in the order of the paper's Table II rows (fastest first)."""


@dataclass(frozen=True)
class Table2Config:
    """Settings of the Table II experiment.

    Attributes
    ----------
    track
        Built-in track name or track file.
    iterations
        Evaluations of each tuning run.
    seed
        Optimizer seed of both tuning runs.
    workers
        Evaluations in parallel.
    n_initial
        Initial design size (``None``: the optimizer's default).
    laps
        Laps raced by every method (and by the validation of candidates).
    validate_top
        Best evaluations raced for ``laps`` laps when choosing the optimum.
    """

    track: str = "four_corners"
    iterations: int = 200
    seed: int = 0
    workers: int = 2
    n_initial: int | None = None
    laps: int = 25
    validate_top: int = 30


def run_table2(
    out: str | Path, config: Table2Config = Table2Config(), progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Tune, choose the optima, race all methods and write ``table2.json``, ``table2.csv`` and figures.

    Returns
    -------
    dict
        ``limits`` (the limits row), ``friction_on`` and ``friction_off``
        (rows of :func:`~vpbo.experiments.common.table2_row` for vpmpcc,
        vtapp, mpcc), ``optima`` (θ, iteration, validation per planner),
        ``paper`` and provenance.
    """
    out = Path(out)
    note = progress or (lambda _m: None)
    optima: dict[str, Any] = {}
    thetas = {}
    for planner in OCP_PLANNERS:
        setup = setup_for(config.track, planner)
        d = out / f"tune-{planner}"
        settings = TuningSettings().with_options(objective="ofr", seed=config.seed, n_initial=config.n_initial)
        done = len(TuningResult.load(d).history) if (d / "evaluations.jsonl").is_file() else 0
        if done < config.iterations:
            run_tuning(setup, settings, RunOptions(iterations=config.iterations, out_dir=d, resume=done > 0,
                                                   workers=config.workers))
        result = TuningResult.load(d)
        sel = validate_candidates(result, setup, config.validate_top, config.laps)
        write_validation(d, result, sel)
        thetas[planner] = theta_of(sel.record)
        optima[planner] = {
            "theta": sel.record.theta, "iteration": sel.record.iteration, "J": sel.record.J,
            "tuning_lap_time": sel.record.lap_time, "validated": sel.validated,
            "candidates": sel.to_dict()["candidates"],
            "convergence_iteration": result.convergence_iteration,
        }
        note(f"{planner}: optimum at iteration {sel.record.iteration} (J {sel.record.J:.3f}), "
             f"{'validated' if sel.validated else 'not validated'} over {config.laps} laps")
    tables: dict[str, list[dict[str, Any]]] = {}
    logs: dict[str, RaceLog] = {}
    limits = limits_row(setup_for(config.track, "vpmpcc"))
    for key, aware in (("friction_on", True), ("friction_off", False)):
        rows = []
        for name in ROW_ORDER:
            setup = setup_for(config.track, name, friction_aware=aware)
            log = race(setup, thetas.get(name), config.laps)
            row = table2_row(log, limits, config.laps)
            row["friction_limit"] = aware if name != "vtapp" else None
            rows.append(row)
            if aware:
                logs[name] = log
            if row["laps"]:
                note(f"{key} {name}: {row['laps']}/{config.laps} laps, mean lap {row['mean_lap_time']:.3f} s, "
                     f"{100 * row['vp_ratio']:.1f} % of the limits' v_p")
            else:
                note(f"{key} {name}: no lap completed ({row['failure']})")
        tables[key] = rows
    summary = {
        "config": asdict(config),
        "limits": limits,
        **tables,
        "optima": optima,
        "paper": PAPER_TABLE2,
        **provenance(),
    }
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "table2.json", summary)
    write_csv(out / "table2.csv", [{"table": k, **r} for k in ("friction_on", "friction_off") for r in tables[k]])
    _figures(out, logs, config)
    return summary


def _sharpest_corner(setup_track: Any) -> tuple[float, float]:
    c = setup_track.centerline
    k = np.abs(c.curvature(c.s))
    i = int(np.argmax(k))
    return float(c.s[i]), float(c.length)


def _figures(out: Path, logs: dict[str, RaceLog], config: Table2Config) -> None:
    from matplotlib.figure import Figure

    from vpbo.viz.race import profile_over_centerline
    from vpbo.viz.track import plot_track, save_figure

    setup = setup_for(config.track, "vpmpcc")
    track = setup.track
    lap = 1 if config.laps > 1 else 0
    s_corner, _ = _sharpest_corner(track)
    centre = track.centerline.position(s_corner)
    fig = Figure(figsize=(12.0, 4.2))
    ax_traj, ax_v, ax_c = fig.add_subplot(1, 3, 1), fig.add_subplot(1, 3, 2), fig.add_subplot(1, 3, 3)
    plot_track(track, ax_traj, centerline=True)
    colors = {"vpmpcc": "tab:blue", "vtapp": "tab:orange", "mpcc": "tab:green"}
    for name, log in logs.items():
        if lap >= len(log.laps):
            continue
        rows = log.lap_samples(lap)
        color = colors.get(name)
        ax_traj.plot(rows[:, 1], rows[:, 2], lw=1.2, label=name, color=color)
        prog = rows[:, 10] - rows[0, 10]
        ax_v.plot(prog, np.hypot(rows[:, 4], rows[:, 5]), lw=1.0, label=name, color=color)
        cost = rows[:, 13]
        ok = np.isfinite(cost)
        if np.any(ok):
            ax_c.plot(rows[ok, 0] - rows[0, 0], cost[ok], lw=1.0, label=name, color=color)
    x, v = profile_over_centerline(setup.reference, track)
    ax_v.plot(x, v, "k--", lw=0.8, label="RVP (VPMPCC, VTAPP)")
    r = 4.0
    ax_traj.set_xlim(centre[0] - r, centre[0] + r)
    ax_traj.set_ylim(centre[1] - r, centre[1] + r)
    ax_traj.set_aspect("equal", adjustable="box")
    ax_traj.set_title("sharpest corner")
    ax_traj.legend(fontsize="small")
    ax_v.set_xlabel("progress along the centerline in lap 2 [m]" if lap == 1 else "progress along the centerline [m]")
    ax_v.set_ylabel("speed [m/s]")
    ax_v.legend(fontsize="small")
    ax_c.set_xlabel("time in lap [s]")
    ax_c.set_ylabel("plan cost [-]")
    ax_c.legend(fontsize="small")
    fig.tight_layout()
    save_figure(fig, out / "table2_lap.png", dpi=120)


def summarize_seeds(out: str | Path, seeds: tuple[int, ...]) -> dict[str, Any]:
    """Collect the runs ``out/seed<k>/table2.json`` of several seeds into ``out/table2_seeds.json``.

    Returns
    -------
    dict
        ``seeds``: per seed and method (friction-aware table) the mean lap time
        [s], the share of the limits' mean projected velocity, laps completed,
        the failure with the friction limit off, and for the tuned planners N_p,
        the optimum's iteration and the candidates raced before one completed
        the laps; ``spread``: per method the range over the seeds of the mean
        lap time [s] and of that share; provenance.
    """
    out = Path(out)
    per_seed: dict[str, Any] = {}
    for k in seeds:
        path = out / f"seed{k}" / "table2.json"
        if not path.is_file():
            continue
        data = json.loads(path.read_text())
        off = {r["controller"]: r for r in data["friction_off"]}
        rows: dict[str, Any] = {}
        for r in data["friction_on"]:
            name = r["controller"]
            row: dict[str, Any] = {"mean_lap_time": r["mean_lap_time"] if r["laps"] else None,
                                   "vp_ratio": r["vp_ratio"] if r["laps"] else None,
                                   "laps": r["laps"], "laps_attempted": r["laps_attempted"],
                                   "failure": r["failure"], "friction_off_failure": off[name]["failure"]}
            opt = data["optima"].get(name)
            if opt is not None:
                row.update(N_p=opt["theta"]["N_p"], iteration=opt["iteration"],
                           candidates_raced=len(opt["candidates"]), validated=opt["validated"])
            rows[name] = row
        per_seed[str(k)] = rows
    spread: dict[str, Any] = {}
    for name in ROW_ORDER:
        laps = [r[name]["mean_lap_time"] for r in per_seed.values() if r[name]["mean_lap_time"] is not None]
        ratios = [r[name]["vp_ratio"] for r in per_seed.values() if r[name]["vp_ratio"] is not None]
        spread[name] = {"mean_lap_time": [min(laps), max(laps)] if laps else None,
                        "vp_ratio": [min(ratios), max(ratios)] if ratios else None,
                        "completed": f"{len(laps)}/{len(per_seed)}"}
    summary = {"seeds": per_seed, "spread": spread, **provenance()}
    write_json(out / "table2_seeds.json", summary)
    return summary
