"""``vpbo tracks``: list the built-in tracks, inspect a track, generate or export one."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from vpbo._outputs import check_outputs, record_outputs
from vpbo.cli.options import friction_scale_option, psi_option, smooth_option, vehicle_option
from vpbo.cli.outputs import force_option
from vpbo.errors import TrackError
from vpbo.export import check_output_directory, export_track, occupancy_grid, write_centerline_csv
from vpbo.export.f1tenth import PsiZero
from vpbo.raceline import compute_raceline
from vpbo.track import Track, builtin_track_names, generate_track, load_track
from vpbo.track.frommap import HOLE_AREA, OPEN_RADIUS
from vpbo.vehicle import VehicleParams


def _summary(track: Track) -> tuple[float, float, float, float]:
    """Length [m], smallest and largest total width [m], smallest radius [m]."""
    c = track.centerline
    s = np.arange(4 * len(c.s)) * (c.length / (4 * len(c.s)))
    total = track.width_left(s) + track.width_right(s)
    kmax = float(np.max(np.abs(c.curvature(s))))
    return c.length, float(total.min()), float(total.max()), (1.0 / kmax if kmax > 0 else np.inf)


def _width_text(lo: float, hi: float) -> str:
    return f"{lo:.2f}" if abs(hi - lo) < 5e-3 else f"{lo:.2f}-{hi:.2f}"


def _print_table() -> None:
    names = builtin_track_names()
    rows = []
    for name in names:
        length, lo, hi, r_min = _summary(load_track(name))
        rows.append((name, f"{length:.2f}", _width_text(lo, hi), f"{r_min:.2f}"))
    header = ("name", "length [m]", "width [m]", "min radius [m]")
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    click.echo("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)).rstrip())
    for row in rows:
        click.echo("  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)).rstrip())


@click.group("tracks", invoke_without_command=True)
@click.pass_context
def tracks(ctx: click.Context) -> None:
    """List the built-in tracks (default), inspect, generate or export tracks."""
    if ctx.invoked_subcommand is None:
        _print_table()


@tracks.command("list")
def list_tracks() -> None:
    """List the built-in tracks with their lengths."""
    _print_table()


@tracks.command("info")
@click.argument("track")
@smooth_option
def info(track: str, smooth: float | None) -> None:
    """Load and validate TRACK (a file or a built-in name) and describe it."""
    t = load_track(track, smooth=smooth)
    length, lo, hi, r_min = _summary(t)
    click.echo(f"name:        {t.name}")
    click.echo(f"source:      {t.source}")
    click.echo(f"length:      {length:.3f} m")
    click.echo(f"width:       {_width_text(lo, hi)} m")
    click.echo(f"min radius:  {r_min:.3f} m")
    click.echo(f"nodes:       {len(t.centerline.s)} (spacing {length / len(t.centerline.s):.4f} m)")
    if t.description:
        click.echo(f"description: {t.description}")


@tracks.command("generate")
@click.option(
    "--seed", type=click.IntRange(0, None), required=True,
    help="Random seed (an integer >= 0); the same seed gives the same track.",
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Output file (.yaml, or .csv for x,y,w_right,w_left); default random_<seed>.yaml.",
)
@click.option("--width", type=float, default=1.8, show_default=True, help="Total track width [m].")
@force_option
def generate(seed: int, out: Path | None, width: float, force: bool) -> None:
    """Generate a random closed track and write it to a file (an existing file that vpbo did not write only
    with --force)."""
    track = generate_track(seed, width=width)
    path = out if out is not None else Path(f"{track.name}.yaml")
    suffix = path.suffix.lower()
    if suffix not in (".yaml", ".yml", ".csv"):
        raise TrackError(f"{path}: output must end in .yaml, .yml or .csv")
    check_output_directory(path.parent)
    check_outputs([path], force=force)
    if suffix in (".yaml", ".yml"):
        track.to_yaml(path)
    elif suffix == ".csv":
        write_centerline_csv(track, path)
    else:
        raise TrackError(f"{path}: output must end in .yaml, .yml or .csv")
    record_outputs([path])
    click.echo(f"{track.name}: {track.length:.2f} m -> {path}")


@tracks.command("export")
@click.argument("track")
@click.argument("directory", type=click.Path(path_type=Path))
@click.option(
    "--resolution",
    type=float,
    default=0.05,
    show_default=True,
    help="Occupancy map resolution [m/pixel].",
)
@click.option(
    "--margin",
    type=float,
    default=1.0,
    show_default=True,
    help="Occupied border of the map around the track boundaries [m].",
)
@click.option(
    "--format",
    "layout",
    type=click.Choice(["f1tenth_racetracks", "f1tenth_gym"]),
    default="f1tenth_racetracks",
    show_default=True,
    help="f1tenth_racetracks: the files in DIRECTORY; f1tenth_gym: in DIRECTORY/<name>/, the map yaml "
         "without 'mode' (DIRECTORY is the gym's maps folder).",
)
@psi_option
@friction_scale_option
@vehicle_option
@smooth_option
@force_option
def export(
    track: str,
    directory: Path,
    resolution: float,
    margin: float,
    layout: str,
    psi_zero: PsiZero,
    friction_scale: float,
    vehicle_spec: str,
    smooth: float | None,
    force: bool,
) -> None:
    """Write TRACK as an F1TENTH map folder DIRECTORY.

    DIRECTORY/<name>_map.png and <name>_map.yaml are a ROS map_server occupancy
    map (free 254 on the track, occupied 0 elsewhere); <name>_centerline.csv
    (x,y,w_right,w_left) and <name>_raceline.csv (s;x;y;psi;kappa;vx;ax, the
    minimum-curvature line and its velocity profile) complete the
    f1tenth_racetracks layout. DIRECTORY is created if missing. With
    --format f1tenth_gym the files go into DIRECTORY/<name>/ and the map
    yaml has no 'mode' key, the layout the F1TENTH gym loads maps from.
    Existing files that vpbo did not write are replaced only with --force.
    """
    t = load_track(track, smooth=smooth)
    occupancy_grid(t, resolution, margin)
    check_output_directory(directory)
    vehicle = VehicleParams.load(vehicle_spec)
    line = compute_raceline(t, vehicle, friction_scale=friction_scale)
    out = export_track(t, line, directory, resolution, margin, psi_zero=psi_zero,
                       layout="f1tenth_gym" if layout == "f1tenth_gym" else "f1tenth_racetracks", force=force)
    grid = out.occupancy
    ox, oy, _ = grid.origin
    click.echo(
        f"{t.name}: {grid.width} x {grid.height} pixels at {grid.resolution:g} m/pixel, "
        f"origin ({ox:g}, {oy:g}) m"
    )
    for label, path in (
        ("map image", out.map_image),
        ("map yaml", out.map_yaml),
        ("centerline", out.centerline_csv),
        ("raceline", out.raceline_csv),
    ):
        click.echo(f"  {label + ':':<12}{path}")


def _point(value: str | None) -> tuple[float, float] | None:
    if value is None:
        return None
    try:
        x, y = (float(v) for v in value.split(","))
    except ValueError:
        raise click.BadParameter(f"expected X,Y in metres, got {value!r}", param_hint="--start") from None
    if not (np.isfinite(x) and np.isfinite(y)):
        raise click.BadParameter(f"expected finite X,Y, got {value!r}", param_hint="--start")
    return x, y


@tracks.command("from-map")
@click.argument("map_yaml", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Track file to write (.yaml, .yml, or .csv for x,y,w_right,w_left); default <name>.yaml.")
@click.option("--start", default=None, metavar="X,Y",
              help="A point [m] on the track: its free region is the track, and the centerline starts nearest "
                   "to it (default: the free region around one infield that does not reach the map's border, "
                   "started nearest to (0, 0)).")
@click.option("--direction", type=click.Choice(["ccw", "cw"]), default="ccw", show_default=True,
              help="Direction of travel: counter-clockwise (infield on the left) or clockwise.")
@click.option("--name", default=None, help="Track name (default: the map file's stem without _map).")
@click.option("--spacing", type=click.FloatRange(0.0, None, min_open=True), default=0.1, show_default=True,
              help="Node spacing of the centerline [m].")
@click.option("--hole-area", type=click.FloatRange(0.0, None), default=HOLE_AREA, show_default=True,
              help="Islands of non-free cells inside the free space up to this area [m²] are noise (speckle, "
                   "cones, small obstacles) and become free.")
@click.option("--open-radius", type=click.FloatRange(0.0, None), default=OPEN_RADIUS, show_default=True,
              help="Radius [m] of the opening that removes free speckle and cuts gaps narrower than twice it "
                   "(0: none).")
@click.option("--smooth", type=click.FloatRange(0.0, None, min_open=True), default=None, metavar="TOL",
              help="Also fit the centerline with a periodic smoothing spline whose RMS distance from the traced "
                   "points is at most TOL [m] (e.g. 0.05).")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write a figure of the track over the map (.png, .pdf or .svg).")
@force_option
def from_map(map_yaml: Path, out: Path | None, start: str | None, direction: str, name: str | None,
             spacing: float, hole_area: float, open_radius: float, smooth: float | None,
             plot_path: Path | None, force: bool) -> None:
    """Make a track from a ROS map_server occupancy map MAP_YAML (yaml + pgm/png).

    The free space is cleaned (speckle, small obstacles, gaps in walls; unknown
    cells count as walls), the one loop of free space around one infield is
    found, and its centerline (the points equidistant from both walls) is
    traced, smoothed and resampled; the widths come from the distance to each
    wall. A map with no closed loop, or with several, is an error. Without
    --start the track is the free region around one infield that does not
    reach the map's border (not the free space outside the walls of a map
    drawn on free paper). Where a wall would fold over in a tight corner the
    width is clipped to what the corner allows, with one warning line.
    Existing files (--out, --plot) that vpbo did not write are replaced only
    with --force.
    """
    from vpbo.track.frommap import track_from_map
    from vpbo.track.mapfile import read_map

    point = _point(start)
    stem = map_yaml.stem[:-4] if map_yaml.stem.endswith("_map") and len(map_yaml.stem) > 4 else map_yaml.stem
    track_name = name or stem
    path = out if out is not None else Path(f"{track_name}.yaml")
    if path.suffix.lower() not in (".yaml", ".yml", ".csv"):
        raise TrackError(f"{path}: output must end in .yaml, .yml or .csv")
    check_output_directory(path.parent)
    if plot_path is not None:
        from vpbo.viz.figure import image_format

        image_format(plot_path)
        check_output_directory(plot_path.parent)
    check_outputs([path, *([plot_path] if plot_path is not None else [])], force=force)
    found = track_from_map(read_map(map_yaml), name=track_name, start=point, direction=direction, spacing=spacing,
                           hole_area=hole_area, open_radius=open_radius, smooth=smooth)
    t = found.track
    if path.suffix.lower() == ".csv":
        write_centerline_csv(t, path)
    else:
        t.to_yaml(path)
    record_outputs([path])
    length, lo, hi, r_min = _summary(t)
    click.echo(f"{t.name}: {length:.2f} m, width {_width_text(lo, hi)} m, min radius {r_min:.2f} m -> {path}")
    if plot_path is not None:
        from vpbo.viz.figure import new_figure, save_figure
        from vpbo.viz.track import plot_map_track

        fig = new_figure((8.0, 6.4))
        plot_map_track(found, fig.add_subplot(1, 1, 1))
        save_figure(fig, plot_path)
        record_outputs([plot_path])
        click.echo(f"  figure:     {plot_path}")


COMMANDS: list[click.Command] = [tracks]
