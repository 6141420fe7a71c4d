"""Export of tracks and racelines in the F1TENTH file formats.

Two kinds of file are written, all in SI units:

* **Raceline CSV**, the layout of the TUM ``global_racetrajectory_optimization``
  output (``traj_race_cl.csv``) and of the ``<Name>_raceline.csv`` files of
  the ``f1tenth_racetracks`` repository: three ``#`` comment lines, then one
  node per line, semicolon separated, columns ``s;x;y;psi;kappa;vx;ax``. The
  three header lines let F1TENTH Gym's examples read the file with
  ``np.loadtxt(path, delimiter=";", skiprows=3)``; ``comments="#"`` works too.
* **Centerline CSV**, ``x,y,w_right,w_left`` with the header
  ``# x_m,y_m,w_tr_right_m,w_tr_left_m`` (TUM racetrack-database layout);
  :func:`vpbo.track.load_track` reads it back. The vpbo track CSV
  (:func:`write_centerline_csv`) is the same with a ``# <name>`` line first.

Occupancy maps are in :mod:`vpbo.export.rosmap`; :func:`vpbo.export.folder.export_track`
writes a whole track folder in the ``f1tenth_racetracks`` layout.

Heading convention
------------------
By default ``psi`` is the heading of the line measured from the +x axis
(east), counter-clockwise positive, in ``(-pi, pi]`` rad: the yaw of ROS
REP 103 and of F1TENTH Gym poses, the convention of
:attr:`vpbo.raceline.Raceline.psi` and of the ``*_raceline_newconv.csv``
files of ``f1tenth_racetracks``. The TUM optimiser, and the older
``*_raceline.csv`` files derived from it, measure ``psi`` from the +y axis
(north) instead, ``psi_tum = psi - pi/2``; pass ``psi_zero="north"`` to
write that. The file's second header line states which one it holds.

All files are written atomically (:mod:`vpbo.export.files`): temporary file
and rename; a group of files is renamed into place only after every one of
them was written.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from vpbo._config import atomic_write_text
from vpbo.errors import ConfigError, show
from vpbo.export.files import ExportError, write_files
from vpbo.geometry.angles import wrap_angle
from vpbo.raceline.model import CSV_HEADER

if TYPE_CHECKING:
    from vpbo.raceline.model import Raceline
    from vpbo.track.model import Track

PsiZero = Literal["east", "north"]
"""Where ``psi = 0`` points: the +x axis (``"east"``) or the +y axis (``"north"``, TUM)."""

RACELINE_COLUMNS = CSV_HEADER
"""First header line of the raceline CSV, ``# s;x;y;psi;kappa;vx;ax`` (:data:`vpbo.raceline.CSV_HEADER`)."""

RACELINE_UNITS = "# s_m;x_m;y_m;psi_rad;kappa_radpm;vx_mps;ax_mps2"
"""Third header line of the raceline CSV: the column names of the TUM format."""

CENTERLINE_HEADER = "# x_m,y_m,w_tr_right_m,w_tr_left_m"
"""Header line of the centerline CSV."""


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def f1tenth_raceline_text(raceline: Raceline, psi_zero: PsiZero = "east") -> str:
    """The raceline as F1TENTH raceline CSV text.

    Parameters
    ----------
    raceline
        The line and its velocity profile, M nodes.
    psi_zero
        ``"east"``: ``psi`` is the heading from the +x axis (vpbo, ROS and
        F1TENTH Gym convention); ``"north"``: from the +y axis, ``psi -
        pi/2`` (TUM convention). Both counter-clockwise, in ``(-pi, pi]``.

    Returns
    -------
    str
        Three ``#`` header lines (:data:`RACELINE_COLUMNS`; a description
        with the track, kind, length, lap time and ``psi`` convention;
        :data:`RACELINE_UNITS`), then M lines ``s;x;y;psi;kappa;vx;ax``:
        arc length from node 0 [m], position [m], heading [rad], signed
        curvature [1/m] (positive turning left), profile speed [m/s] and
        longitudinal acceleration [m/s^2], seven decimals. ``ax`` at node
        ``i`` is the constant acceleration of the segment to node ``i + 1``,
        ``(vx[i+1]^2 - vx[i]^2) / (2 (s[i+1] - s[i]))``, i.e.
        ``vx dvx/ds`` of the profile; the last segment closes the loop to
        node 0, whose point is not repeated.

    Raises
    ------
    ConfigError
        For an unknown ``psi_zero``.
    """
    if psi_zero == "east":
        psi = np.asarray(raceline.psi, dtype=float)
        convention = "psi = heading from the +x axis (east), counter-clockwise, in (-pi, pi]; TUM psi = psi - pi/2"
    elif psi_zero == "north":
        psi = wrap_angle(np.asarray(raceline.psi, dtype=float) - 0.5 * math.pi)
        convention = "psi = heading from the +y axis (north), counter-clockwise, in (-pi, pi] (TUM convention)"
    else:
        raise ConfigError(f"unknown psi convention {show(psi_zero)} (allowed: east, north)")
    info = (
        f"# {_one_line(raceline.track_name)} {raceline.kind} raceline, {raceline.length:.4f} m, "
        f"lap {raceline.lap_time:.4f} s at friction scale {raceline.friction_scale:g}; {convention}"
    )
    cols = np.column_stack(
        [raceline.s, raceline.x, raceline.y, psi, raceline.kappa, raceline.v, raceline.ax]
    )
    lines = [RACELINE_COLUMNS, info, RACELINE_UNITS]
    lines.extend(";".join(f"{value:.7f}" for value in row) for row in cols)
    return "\n".join(lines) + "\n"


def f1tenth_centerline_text(track: Track) -> str:
    """The track as F1TENTH centerline CSV text.

    Parameters
    ----------
    track
        The track, M centerline nodes.

    Returns
    -------
    str
        The header :data:`CENTERLINE_HEADER`, then M lines ``x,y,w_right,w_left``
        [m], seven decimals: the centerline nodes in the direction of travel
        (the closing point not repeated) and the distances to the right and
        left boundary.
    """
    c = track.centerline
    lines = [CENTERLINE_HEADER]
    lines.extend(
        f"{x:.7f},{y:.7f},{wr:.7f},{wl:.7f}"
        for (x, y), wr, wl in zip(c.xy, track.w_right, track.w_left, strict=True)
    )
    return "\n".join(lines) + "\n"


def centerline_csv_text(track: Track) -> str:
    """The track as a vpbo track CSV file: its name, then the F1TENTH centerline CSV.

    Parameters
    ----------
    track
        The track, M centerline nodes.

    Returns
    -------
    str
        ``# <name>``, then :func:`f1tenth_centerline_text`: the header
        :data:`CENTERLINE_HEADER` and M lines ``x,y,w_right,w_left`` [m].
        :func:`vpbo.track.load_track` reads it back (the ``#`` line is a
        comment; the name then comes from the file stem).
    """
    return f"# {track.name}\n" + f1tenth_centerline_text(track)


def write_centerline_csv(track: Track, path: str | os.PathLike[str]) -> None:
    """Write the track as ``x,y,w_right,w_left`` CSV, atomically (``vpbo tracks generate --out FILE.csv``).

    Parameters
    ----------
    track
        The track.
    path
        Destination file; the layout is that of :func:`centerline_csv_text`.
    """
    atomic_write_text(path, centerline_csv_text(track))


# --------------------------------------------------------------------------
# writing


def centerline_path_beside(raceline_path: str | os.PathLike[str]) -> Path:
    """Name of the centerline CSV written beside a raceline CSV.

    Parameters
    ----------
    raceline_path
        Raceline CSV file.

    Returns
    -------
    pathlib.Path
        Same folder and suffix; a stem ending in ``_raceline`` has that
        replaced by ``_centerline`` (``Spa_raceline.csv`` ->
        ``Spa_centerline.csv``), any other stem gets ``_centerline``
        appended (``line.csv`` -> ``line_centerline.csv``).
    """
    p = Path(raceline_path)
    stem = p.stem[: -len("_raceline")] if p.stem.endswith("_raceline") else p.stem
    return p.with_name(f"{stem}_centerline{p.suffix}")


def write_f1tenth_raceline(
    raceline: Raceline, path: str | os.PathLike[str], psi_zero: PsiZero = "east"
) -> Path:
    """Write the raceline as F1TENTH raceline CSV, atomically.

    Parameters
    ----------
    raceline
        The line and its velocity profile.
    path
        File to write; missing parent folders are created.
    psi_zero
        Heading convention, see :func:`f1tenth_raceline_text`.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ExportError
        If the file cannot be written.
    ConfigError
        For an unknown ``psi_zero``.
    """
    p = Path(path)
    write_files([(p, f1tenth_raceline_text(raceline, psi_zero).encode("utf-8"))])
    return p


def write_f1tenth_centerline(track: Track, path: str | os.PathLike[str]) -> Path:
    """Write the track as F1TENTH centerline CSV, atomically.

    Parameters
    ----------
    track
        The track.
    path
        File to write; missing parent folders are created.

    Returns
    -------
    pathlib.Path
        The file written; see :func:`f1tenth_centerline_text` for the layout.

    Raises
    ------
    ExportError
        If the file cannot be written.
    """
    p = Path(path)
    write_files([(p, f1tenth_centerline_text(track).encode("utf-8"))])
    return p


def write_f1tenth_csvs(
    track: Track,
    raceline: Raceline,
    raceline_path: str | os.PathLike[str],
    centerline_path: str | os.PathLike[str] | None = None,
    psi_zero: PsiZero = "east",
) -> tuple[Path, Path]:
    """Write the raceline CSV and the centerline CSV beside it, atomically as a pair.

    Parameters
    ----------
    track
        The track the line belongs to.
    raceline
        The line and its velocity profile.
    raceline_path
        Raceline CSV file.
    centerline_path
        Centerline CSV file; default :func:`centerline_path_beside`.
    psi_zero
        Heading convention, see :func:`f1tenth_raceline_text`.

    Returns
    -------
    raceline_path, centerline_path : pathlib.Path
        The files written.

    Raises
    ------
    ExportError
        If a file cannot be written, or both paths are the same; then
        neither file is changed.
    """
    r_path = Path(raceline_path)
    c_path = centerline_path_beside(r_path) if centerline_path is None else Path(centerline_path)
    if os.path.abspath(r_path) == os.path.abspath(c_path):
        raise ExportError(f"{r_path}: raceline and centerline CSV must be different files")
    write_files(
        [
            (r_path, f1tenth_raceline_text(raceline, psi_zero).encode("utf-8")),
            (c_path, f1tenth_centerline_text(track).encode("utf-8")),
        ]
    )
    return r_path, c_path
