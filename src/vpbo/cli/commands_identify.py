"""``vpbo identify``: the car from its driving logs, as a vehicle YAML every ``--vehicle`` takes."""

from __future__ import annotations

from pathlib import Path

import click

from vpbo._outputs import check_outputs, record_outputs
from vpbo.cli.outputs import force_option
from vpbo.errors import ConfigError

COMMANDS: list[click.Command] = []
"""CLI commands (registered by :mod:`vpbo.cli`)."""


@click.command("identify")
@click.argument("logs", nargs=-1, type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Vehicle YAML to write; its standard errors go to <stem>.identification.json beside it.")
@click.option("--base", "base_spec", default="f1tenth", show_default=True,
              help="The car the fit starts from and that supplies every parameter the logs do not determine: "
                   "a preset name or a vehicle YAML.")
@click.option("--base-latency", type=click.FloatRange(0.0, 0.3), default=0.0, show_default=True,
              help="The base car's command latency [s] (the fit's starting point).")
@click.option("--tyres", type=click.Choice(["pacejka", "linear"]), default=None,
              help="Tyre model to fit (default: the base car's).")
@click.option("--odom-topic", default=None, help="The nav_msgs/Odometry topic of a bag (default: its only one).")
@click.option("--drive-topic", default=None,
              help="The ackermann_msgs/AckermannDriveStamped topic of a bag (default: its only one).")
@click.option("--report", "report_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write the report page (HTML) here.")
@click.option("--plan", "plan", is_flag=True, default=False,
              help="Print the maneuver set that identifies the car from under a minute of driving, and exit.")
@force_option
def identify(logs: tuple[Path, ...], out: Path | None, base_spec: str, base_latency: float, tyres: str | None,
             odom_topic: str | None, drive_topic: str | None, report_path: Path | None, plan: bool,
             force: bool) -> None:
    """Fit the car from its driving logs LOG... and write it as a vehicle YAML.

    A LOG is a CSV file with the columns time,x,y,yaw,speed,v_cmd,delta_cmd
    (docs/formats.md), the log.csv (or output directory) of vpbo race, or a ROS
    bag of nav_msgs/Odometry and ackermann_msgs/AckermannDriveStamped. The fit
    uses vpbo's own plant model on short segments of the logs; parameters the
    logs do not determine stay at --base, and the output says why. A file
    vpbo did not write is replaced only with --force.
    """
    from vpbo.vehicle import VehicleParams

    base = VehicleParams.load(base_spec)
    if plan:
        from vpbo.ident.plan import plan_text

        click.echo(plan_text(base))
        return
    if not logs:
        raise ConfigError("give at least one LOG (or --plan for the maneuver set)")
    if out is None:
        raise ConfigError("give --out FILE.yaml for the identified vehicle")
    from vpbo.export import check_output_directory
    from vpbo.ident.identify import identify as run_identify
    from vpbo.ident.logs import load_log
    from vpbo.ident.output import sidecar_path, write_outputs
    from vpbo.ident.validate import validate

    check_output_directory(out.parent)
    if report_path is not None:
        check_output_directory(report_path.parent)
    check_outputs([out, sidecar_path(out), *([report_path] if report_path is not None else [])], force=force)
    loaded = [load_log(p, odom_topic, drive_topic) for p in logs]
    total = sum(log.duration for log in loaded)
    click.echo(f"{len(loaded)} log(s), {total:.1f} s of driving; fitting on base {base_spec}")
    ident = run_identify(loaded, base, base_latency=base_latency, tyres=tyres, progress=click.echo)
    validation = {"identified": validate(ident.car, ident.data, ident.settings),
                  "base": validate(ident.base, ident.data, ident.settings)}
    yaml_path, side = write_outputs(ident, out, validation)
    record_outputs([yaml_path, side])
    for e in ident.estimates:
        if e.determined:
            click.echo(f"  {e.name:<22} {e.value:10.5g} +- {e.se:.3g}")
        elif e.fitted:
            click.echo(f"  {e.name:<22} {e.value:10.5g} +- {e.se:.3g}  {e.reason}")
        else:
            click.echo(f"  {e.name:<22} {e.value:10.5g}  base: {e.reason}")
    v, b = validation["identified"], validation["base"]
    if v.windows:
        click.echo(f"1 s open-loop position error on {v.windows} held-out windows: {100 * v.mean_rms:.1f} cm RMS "
                   f"(base car {100 * b.mean_rms:.1f} cm)")
    else:
        click.echo("no held-out window (the logs are too short): no validation")
    click.echo(f"-> {yaml_path}, {side}")
    if report_path is not None:
        from vpbo.viz.report_identify import save_identify_report

        page = save_identify_report(ident, validation, str(yaml_path), report_path)
        record_outputs([page])
        click.echo(f"-> {page}")


COMMANDS.append(identify)
