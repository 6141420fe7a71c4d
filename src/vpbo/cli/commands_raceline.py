"""``vpbo raceline``: the reference line of a track and its limit lap."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import click

from vpbo._outputs import check_outputs, record_outputs
from vpbo.cli.options import friction_scale_option, psi_option, smooth_option, vehicle_option
from vpbo.cli.outputs import force_option
from vpbo.export import centerline_path_beside, check_output_directory, write_f1tenth_csvs
from vpbo.export.f1tenth import PsiZero
from vpbo.raceline import compute_raceline
from vpbo.track import load_track
from vpbo.vehicle import VehicleParams


@click.command("raceline")
@click.argument("track")
@click.option(
    "--plot",
    "plot_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write a figure (track map coloured by speed, speed over s); .png, .pdf or .svg.",
)
@click.option(
    "--csv",
    "csv_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help=(
        "Write the line as F1TENTH raceline CSV (s;x;y;psi;kappa;vx;ax) and the centerline "
        "(x,y,w_right,w_left) beside it as <stem>_centerline.csv (a stem ending in _raceline "
        "has that replaced)."
    ),
)
@psi_option
@friction_scale_option
@click.option(
    "--kind",
    type=click.Choice(["mincurv", "centerline"]),
    default="mincurv",
    show_default=True,
    help="Reference line: the minimum-curvature line or the centerline.",
)
@vehicle_option
@smooth_option
@force_option
def raceline(
    track: str,
    plot_path: Path | None,
    csv_path: Path | None,
    psi_zero: PsiZero,
    friction_scale: float,
    kind: Literal["mincurv", "centerline"],
    vehicle_spec: str,
    smooth: float | None,
    force: bool,
) -> None:
    """Compute the reference line of TRACK (a file or a built-in name) and its limit lap.

    Existing files that are not earlier outputs of vpbo (the --csv file, the
    centerline CSV beside it, the --plot figure) are replaced only with --force.
    """
    outputs = []
    if plot_path is not None:
        from vpbo.viz.figure import image_format

        image_format(plot_path)
        check_output_directory(plot_path.parent)
        outputs.append(plot_path)
    if csv_path is not None:
        check_output_directory(csv_path.parent)
        outputs += [csv_path, centerline_path_beside(csv_path)]
    check_outputs(outputs, force=force)
    t = load_track(track, smooth=smooth)
    vehicle = VehicleParams.load(vehicle_spec)
    line = compute_raceline(t, vehicle, kind=kind, friction_scale=friction_scale)
    a_lat = friction_scale * vehicle.a_lat_max
    click.echo(f"track:           {t.name} ({t.source})")
    click.echo(f"centerline:      {t.length:.3f} m")
    click.echo(f"reference line:  {kind}, {line.length:.3f} m")
    click.echo(
        f"friction scale:  {friction_scale:.2f} (lateral limit {a_lat:.2f} m/s^2, "
        f"mu = {vehicle.mu:g})"
    )
    click.echo(f"limit lap time:  {line.lap_time:.3f} s")
    click.echo(f"mean speed:      {line.mean_speed:.3f} m/s")
    click.echo(f"max speed:       {line.max_speed:.3f} m/s")
    if csv_path is not None:
        _, center_path = write_f1tenth_csvs(t, line, csv_path, psi_zero=psi_zero)
        record_outputs([csv_path, center_path])
        click.echo(f"csv:             {csv_path}")
        click.echo(f"centerline csv:  {center_path}")
    if plot_path is not None:
        from vpbo.viz.track import save_raceline_figure

        save_raceline_figure(line, t, plot_path)
        record_outputs([plot_path])
        click.echo(f"plot:            {plot_path}")


COMMANDS: list[click.Command] = [raceline]
