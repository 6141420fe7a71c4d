"""``vpbo tracks``: list the built-in tracks, inspect a track, generate one."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from ..errors import TrackError
from ..track import Track, builtin_track_names, load_track
from ..trackgen import generate_track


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
    """List the built-in tracks (default), inspect or generate tracks."""
    if ctx.invoked_subcommand is None:
        _print_table()


@tracks.command("list")
def list_tracks() -> None:
    """List the built-in tracks with their lengths."""
    _print_table()


@tracks.command("info")
@click.argument("track")
def info(track: str) -> None:
    """Load and validate TRACK (a file or a built-in name) and describe it."""
    t = load_track(track)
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
    "--seed", type=int, required=True, help="Random seed; the same seed gives the same track."
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Output file (.yaml, or .csv for x,y,w_right,w_left); default random_<seed>.yaml.",
)
@click.option("--width", type=float, default=1.8, show_default=True, help="Total track width [m].")
def generate(seed: int, out: Path | None, width: float) -> None:
    """Generate a random closed track and write it to a file."""
    track = generate_track(seed, width=width)
    path = out if out is not None else Path(f"{track.name}.yaml")
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        track.to_yaml(path)
    elif suffix == ".csv":
        track.to_csv(path)
    else:
        raise TrackError(f"{path}: output must end in .yaml, .yml or .csv")
    click.echo(f"{track.name}: {track.length:.2f} m -> {path}")


COMMANDS: list[click.Command] = [tracks]
