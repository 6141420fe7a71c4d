"""``vpbo race``: race a controller on the simulator and report the paper's Table II metrics."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any

import click

from vpbo._format import fmt
from vpbo._outputs import check_outputs, record_outputs
from vpbo.cli.options import (
    planner_variant_options,
    race_limit_options,
    setup_additions,
    smooth_option,
    vehicle_option,
)
from vpbo.cli.outputs import force_option
from vpbo.cli.progress import Progress, quiet_option
from vpbo.cli.race_opponents import opponent_options
from vpbo.control import PLANNER_NAMES

COMMANDS: list[click.Command] = []
"""CLI commands (registered by :mod:`vpbo.cli`)."""

RACE_FAILED = 3
"""Exit status of ``vpbo race`` when a lap was not completed."""


def _fmt(value: float, scale: float = 1.0, digits: int = 3) -> str:
    return fmt(value * scale, digits)


def _percent(share: float) -> str:
    """``share`` in percent with two decimals, ``-`` when there is none (no completed lap)."""
    text = _fmt(share, 100, 2)
    return text if text == "-" else text + " %"


@click.command("race")
@click.option("--params", "params_path", type=click.Path(dir_okay=False), default=None,
              help="Params file written by `vpbo tune` (default: the shipped parameters).")
@click.option("--track", "track_name", default="four_corners", show_default=True,
              help="Built-in track name or track file.")
@click.option("--planner", type=click.Choice(list(PLANNER_NAMES)), default=None,
              help="Controller (default: the params file's planner, else vpmpcc).")
@click.option("--laps", type=click.IntRange(1, 1000), default=25, show_default=True, help="Laps to race.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="race_out", show_default=True,
              help="Directory for the summary JSON, the CSV log and the figures.")
@click.option("--plot/--no-plot", default=False, help="Write figures into --out.")
@click.option("--no-friction-limit", is_flag=True, help="Planner without its lateral-acceleration limit.")
@click.option("--as-printed", is_flag=True,
              help="The paper's eq. (6) exactly as printed: no friction limit and none of the planner's "
                   "additions (chassis bounds, pose prediction, steering correction).")
@vehicle_option
@race_limit_options
@smooth_option
@planner_variant_options
@click.option("--no-compile", is_flag=True, help="Use the uncompiled CasADi functions.")
@click.option("--report", "report", is_flag=True,
              help="Also write --out/report.html: the Table II row, the lap table and the figures in one page.")
@opponent_options
@force_option
@quiet_option
def race(params_path: str | None, track_name: str, planner: str | None, laps: int, out_dir: str,
         plot: bool, no_friction_limit: bool, as_printed: bool, vehicle_spec: str, lap_timeout: float | None,
         margin: float | None, smooth: float | None, planner_version: str | None,
         with_additions: tuple[str, ...], without: tuple[str, ...], latency: float | None, no_compile: bool,
         report: bool, opponents: tuple[str, ...], opponent_params: str | None, stop_at_contact: bool,
         tracker_noise: float, tracker_range: float | None, tracker_seed: int, force: bool, quiet: bool) -> None:
    """Race a planner for LAPS laps on the dynamic simulator.

    Writes summary.json and log.csv into --out (with --plot the figures, with
    --report report.html). Exit status: 0 when every lap was completed, 3
    when the race stopped early (off track, spin, stall, timeout; the outputs
    are written all the same), 2 on a user error. Files in --out that are
    not the outputs of an earlier `vpbo race` are replaced only with --force.

    With --opponent the planner races against opponents: its own outputs as
    alone, every opponent's summary.json and log.csv in --out/car<k>/ and the
    race (lap tables, contacts, overtakes, gaps every 0.5 s) in race.json,
    with --plot also overtakes.png (the track, every car's path, the overtakes
    and contacts marked where and when they happened); the exit status is 3
    when the planner's race ended in a failure, a contact included (not when
    an opponent finished first).
    """
    from vpbo.cli.race_opponents import parse_opponents
    from vpbo.export import check_output_directory
    from vpbo.planner.theta import ParamsFile, default_params
    from vpbo.race import SetupOptions, make_controller, make_setup, run_race
    from vpbo.sim import SimConfig
    from vpbo.track import load_track
    from vpbo.vehicle import VehicleParams

    progress = Progress(quiet)
    specs = parse_opponents(opponents)
    check_output_directory(out_dir)
    out = Path(out_dir)
    outputs = [out / "summary.json", out / "log.csv"]
    if specs:
        outputs += [out / "race.json"] + [out / f"car{k}" / n for k in range(1, len(specs) + 1)
                                          for n in ("summary.json", "log.csv")]
    if plot:
        from vpbo.viz.race import RACE_FIGURES

        outputs += [out / n for n in RACE_FIGURES]
        if specs:
            from vpbo.viz.headtohead import OVERTAKE_FIGURE

            outputs.append(out / OVERTAKE_FIGURE)
    if report:
        outputs.append(out / "report.html")
    check_outputs(outputs, force=force)  # before the race: nothing is lost, no race is wasted
    vehicle = VehicleParams.load(vehicle_spec)
    params = ParamsFile.load(params_path) if params_path else None
    name = planner or (params.planner if params else "vpmpcc")
    if params is not None and name != "vtapp" and params.planner != name:
        raise click.BadParameter(f"params file is for {params.planner}, not {name}", param_hint="--planner")
    track = load_track(track_name, smooth=smooth)
    if params is not None and name != "vtapp" and params.track and params.track != track.name:
        progress.warn(f"{params_path} was tuned on {params.track}, not on {track.name}: tuned θ sit at the edge "
                      "of the track and plant they were tuned on (tune on this track with `vpbo tune`)")
    out.mkdir(parents=True, exist_ok=True)  # the inputs read: a directory that cannot be made is reported at once
    given: dict[str, Any] = {} if margin is None else {"raceline_margin": margin}
    options = SetupOptions(friction_aware=not no_friction_limit, as_printed=as_printed,
                           additions=setup_additions(planner_version, with_additions, without),
                           latency=latency or 0.0, **given)
    with progress.step(f"set-up: reference line and vehicle limits of {track.name}"):
        setup = make_setup(track, name, vehicle, options=options)
    race_config = setup.race_config(laps, lap_timeout)
    theta = None
    source = "-"
    if name != "vtapp":
        builtin = track.name if track.source == f"builtin:{track.name}" else None
        chosen = params or default_params(name, builtin, vehicle)
        theta = chosen.theta
        source = str(params_path) if params is not None else f"shipped ({chosen.track or 'generic'})"
    with progress.step(f"planner: {name}"):
        controller = make_controller(setup, theta, compile=not no_compile)
    bar = progress.bar(laps, f"{name} on {track.name}", "lap")

    def on_lap(lap: object) -> None:
        bar.update(1)
        bar.set_postfix_str(f"last {getattr(lap, 'lap_time', float('nan')):.2f} s")

    sim = SimConfig(latency=options.latency)
    context = race_context(setup, track_name, source, theta, laps)
    multi = None
    if specs:
        from vpbo.cli.race_opponents import race_with_opponents

        multi = race_with_opponents(
            setup=setup, controller=controller, theta=theta, specs=specs, race_config=race_config, sim=sim,
            opponent_params=opponent_params, stop_at_contact=stop_at_contact, tracker_noise=tracker_noise,
            tracker_range=tracker_range, tracker_seed=tracker_seed, compile=not no_compile, progress=progress,
            on_lap=on_lap)
        log = multi.logs[0]
        context["opponents"] = list(opponents)
    else:
        log = run_race(controller, setup.make_simulator(sim), track, setup.reference, race_config, on_lap=on_lap)
    bar.close()
    if multi is not None:
        written = multi.write(out, context)
        summary_path, log_path = written[0], written[1]
        record_outputs(written)
    else:
        summary_path, log_path = log.write(out, context)
        record_outputs([summary_path, log_path])
    s: dict[str, Any] = log.summary()
    for line in table_lines(s, setup, name, laps):
        click.echo(line)
    if log.event:
        click.echo(f"stopped: {log.event}")
    click.echo(f"fallbacks: {s['fallbacks']}; summary: {summary_path}; log: {log_path}")
    if multi is not None:
        from vpbo.cli.race_opponents import race_lines

        for line in race_lines(multi, [None, *[sp.slot for sp in specs]]):
            click.echo(line)
        click.echo(f"race: {out / 'race.json'}")
    if plot:
        from vpbo.viz.race import save_race_figures

        with progress.step("figures"):
            paths = save_race_figures(log, track, setup.reference, out, limits=setup.limits)
            if multi is not None:
                from vpbo.viz.headtohead import save_overtake_figure

                paths.append(save_overtake_figure(multi, track, out))
        record_outputs(paths)
        for path in paths:
            click.echo(f"figure: {path}")
    if report:
        from vpbo.viz.report import race_report

        with progress.step("report"):
            page = race_report(log, context, track, setup.reference, setup.limits).save(out / "report.html")
        record_outputs([page])
        click.echo(f"report: {page}")
    failed = s["laps_completed"] < laps if multi is None else any(lap.failure for lap in log.laps)
    if failed:
        sys.exit(RACE_FAILED)


def race_context(setup: Any, track_spec: str, source: str, theta: Any, laps: int) -> dict[str, Any]:
    """What ``summary.json`` records of a race under ``"race"``: enough for ``vpbo report`` to redraw it.

    Parameters
    ----------
    setup
        The race's :class:`~vpbo.race.RaceSetup`.
    track_spec
        The track as given on the command line (a built-in name or a file).
    source
        Where θ came from (a params file, or the shipped parameters).
    theta
        The planner's θ, or ``None`` (VTAPP).
    laps
        Laps requested [-].
    """
    from vpbo.tuning.evaluation import package_versions

    lim = setup.limits
    return {
        "track": setup.track.name, "track_spec": track_spec, "track_source": setup.track.source,
        "planner": setup.planner,
        "planner_label": "vtapp" if setup.planner == "vtapp" else setup.planner_label,
        "options": dataclasses.asdict(setup.options),
        "params": source, "theta": None if theta is None else theta.to_dict(), "laps_requested": laps,
        "vehicle": dataclasses.asdict(setup.vehicle),
        "limits": {"lap_time": lim.lap_time, "length": lim.length, "mean_vp": lim.length / lim.lap_time,
                   "max_speed": lim.max_speed},
        "versions": package_versions(),
    }


def table_lines(s: dict[str, Any], setup: Any, name: str, laps: int) -> list[str]:
    """The rows of the paper's Table II that ``vpbo race`` prints: the vehicle limits and the race."""
    lim = setup.limits
    lim_vp = lim.length / lim.lap_time
    rows = [
        ("vehicle limits (full grip)", _fmt(lim.lap_time), "-", _fmt(lim_vp), "-", _fmt(lim.max_speed),
         "-", "-", "-", "-"),
        (f"{name}" + ("" if name == "vtapp" else f" ({setup.planner_label})"),
         _fmt(s["mean_lap_time"]),
         _percent((s["mean_lap_time"] - lim.lap_time) / s["mean_lap_time"]),
         _fmt(s["mean_vp"]), _percent(s["mean_vp"] / lim_vp), _fmt(s["max_speed"]),
         f"{s['laps_completed']}/{laps}", _fmt(s["mean_solve_time"], 1e3), _fmt(s["std_solve_time"], 1e3),
         _fmt(s["std_ax"])),
    ]
    header = ("method", "lap time [s]", "vs limit", "mean vp [m/s]", "of limit", "max v [m/s]",
              "laps", "mean CT [ms]", "std CT [ms]", "std ax [m/s2]")
    widths = [max(len(str(r[i])) for r in (header, *rows)) for i in range(len(header))]
    return ["  ".join(str(c).ljust(w) for c, w in zip(r, widths)).rstrip() for r in (header, *rows)]


COMMANDS.append(race)
