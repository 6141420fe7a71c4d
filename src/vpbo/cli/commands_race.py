"""``vpbo race``: race a controller on the simulator and report the paper's Table II metrics."""

from __future__ import annotations

from pathlib import Path

import click

from vpbo._format import fmt
from vpbo.cli.options import planner_variant_options, setup_additions
from vpbo.control import PLANNER_NAMES

COMMANDS: list[click.Command] = []


def _fmt(value: float, scale: float = 1.0, digits: int = 3) -> str:
    return fmt(value * scale, digits)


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
@planner_variant_options
@click.option("--no-compile", is_flag=True, help="Use the uncompiled CasADi functions.")
def race(params_path: str | None, track_name: str, planner: str | None, laps: int, out_dir: str,
         plot: bool, no_friction_limit: bool, as_printed: bool, previous_planner: bool,
         with_additions: tuple[str, ...], without: tuple[str, ...], latency: float | None, no_compile: bool) -> None:
    """Race a planner for LAPS laps on the dynamic simulator."""
    from tqdm import tqdm

    from vpbo.export import check_output_directory
    from vpbo.planner.theta import ParamsFile, default_params
    from vpbo.race import SetupOptions, make_controller, make_setup, run_race
    from vpbo.sim import SimConfig
    from vpbo.track import load_track

    check_output_directory(out_dir)
    params = ParamsFile.load(params_path) if params_path else None
    name = planner or (params.planner if params else "vpmpcc")
    if params is not None and name != "vtapp" and params.planner != name:
        raise click.BadParameter(f"params file is for {params.planner}, not {name}", param_hint="--planner")
    track = load_track(track_name)
    options = SetupOptions(friction_aware=not no_friction_limit, as_printed=as_printed,
                           additions=setup_additions(previous_planner, with_additions, without),
                           latency=latency or 0.0)
    setup = make_setup(track, name, options=options)
    theta = None
    if name != "vtapp":
        builtin = track.name if track.source == f"builtin:{track.name}" else None
        theta = (params or default_params(name, builtin)).theta
    controller = make_controller(setup, theta, compile=not no_compile)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    bar = tqdm(total=laps, unit="lap", desc=f"{name} on {track.name}", leave=False)

    def on_lap(lap: object) -> None:
        bar.update(1)
        bar.set_postfix_str(f"last {getattr(lap, 'lap_time', float('nan')):.2f} s")

    log = run_race(controller, setup.make_simulator(SimConfig(latency=options.latency)), track, setup.reference,
                   setup.race_config(laps), on_lap=on_lap)
    bar.close()
    summary_path, log_path = log.write(out)
    s = log.summary()
    lim = setup.limits
    lim_vp = lim.length / lim.lap_time
    rows = [
        ("vehicle limits (full grip)", _fmt(lim.lap_time), "-", _fmt(lim_vp), "-", _fmt(lim.max_speed),
         "-", "-", "-", "-"),
        (f"{name}" + ("" if name == "vtapp" else f" ({setup.planner_label})"),
         _fmt(s["mean_lap_time"]),
         _fmt((s["mean_lap_time"] - lim.lap_time) / s["mean_lap_time"], 100, 2) + " %",
         _fmt(s["mean_vp"]), _fmt(s["mean_vp"] / lim_vp, 100, 2) + " %", _fmt(s["max_speed"]),
         f"{s['laps_completed']}/{laps}", _fmt(s["mean_solve_time"], 1e3), _fmt(s["std_solve_time"], 1e3),
         _fmt(s["std_ax"])),
    ]
    header = ("method", "lap time [s]", "vs limit", "mean vp [m/s]", "of limit", "max v [m/s]",
              "laps", "mean CT [ms]", "std CT [ms]", "std ax [m/s2]")
    widths = [max(len(str(r[i])) for r in (header, *rows)) for i in range(len(header))]
    for r in (header, *rows):
        click.echo("  ".join(str(c).ljust(w) for c, w in zip(r, widths)))
    if log.event:
        click.echo(f"stopped: {log.event}")
    click.echo(f"fallbacks: {s['fallbacks']}; summary: {summary_path}; log: {log_path}")
    if plot:
        from vpbo.viz.race import save_race_figures

        for path in save_race_figures(log, track, setup.reference, out):
            click.echo(f"figure: {path}")


COMMANDS.append(race)
