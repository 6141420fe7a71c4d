"""A track folder in the ``f1tenth_racetracks`` layout::

    <dir>/<name>_map.png
    <dir>/<name>_map.yaml
    <dir>/<name>_centerline.csv
    <dir>/<name>_raceline.csv

The occupancy map of :mod:`vpbo.export.rosmap` and the CSV files of
:mod:`vpbo.export.f1tenth`, written together (:func:`export_track`). The
F1TENTH gym (``layout="f1tenth_gym"``) finds a map named ``<name>`` only as
``<maps folder>/<name>/<name>_map.yaml`` and rejects a ``mode`` key in it:
that layout writes the same four files into ``<dir>/<name>/`` without it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from vpbo._outputs import check_outputs, record_outputs
from vpbo.errors import show
from vpbo.export.f1tenth import PsiZero, f1tenth_centerline_text, f1tenth_raceline_text
from vpbo.export.files import ExportError, check_output_directory, write_files
from vpbo.export.rosmap import OccupancyMap, occupancy_grid

if TYPE_CHECKING:
    from vpbo.raceline.model import Raceline
    from vpbo.track.model import Track


@dataclass(frozen=True)
class TrackExport:
    """The files of an exported track.

    Attributes
    ----------
    directory
        The folder written into.
    map_image
        ``<name>_map.png``, the occupancy image.
    map_yaml
        ``<name>_map.yaml``, its ``map_server`` description.
    centerline_csv
        ``<name>_centerline.csv``.
    raceline_csv
        ``<name>_raceline.csv``.
    occupancy
        The occupancy map written.
    """

    directory: Path
    map_image: Path
    map_yaml: Path
    centerline_csv: Path
    raceline_csv: Path
    occupancy: OccupancyMap


def _file_stem(name: str) -> str:
    text = str(name)
    if not text or text in (".", "..") or any(ch in text for ch in ("/", "\\", "\0")):
        raise ExportError(f"track name {show(name)} cannot be used as a file name")
    return text


def export_track(
    track: Track,
    raceline: Raceline,
    directory: str | os.PathLike[str],
    resolution: float = 0.05,
    margin: float = 1.0,
    psi_zero: PsiZero = "east",
    layout: Literal["f1tenth_racetracks", "f1tenth_gym"] = "f1tenth_racetracks",
    *,
    force: bool | None = None,
) -> TrackExport:
    """Write a track folder in the ``f1tenth_racetracks`` layout.

    Parameters
    ----------
    track
        The track; its name is the base name of the files.
    raceline
        The line to write as ``<name>_raceline.csv``.
    directory
        Folder to write into; created with missing parents.
    resolution
        Map resolution [m/pixel].
    margin
        Occupied border around the track boundaries [m].
    psi_zero
        Heading convention of the raceline CSV, see
        :func:`f1tenth_raceline_text`.
    layout
        ``"f1tenth_racetracks"``: the files in ``directory``, the map YAML
        with ``mode: trinary`` (ROS ``map_server``). ``"f1tenth_gym"``: the
        files in ``directory/<name>/`` (``directory`` is the gym's maps
        folder), the YAML without ``mode``.
    force
        ``None``: replace existing files. ``True`` or ``False``: the rule of
        the commands (:mod:`vpbo._outputs`, ``vpbo tracks export``): replace
        only vpbo's own earlier output unless ``True`` (``--force``), and
        record the files written as vpbo's.

    Returns
    -------
    TrackExport
        The paths written and the occupancy map.

    Raises
    ------
    ConfigError
        For a bad resolution, margin or ``psi_zero``.
    ExportError
        If ``directory`` is not a directory or a file cannot be written;
        then no file is changed (except in a failure between the renames).

    Notes
    -----
    Everything is computed and checked before the first byte is written;
    the four files are then written to temporary files and renamed into
    place together.
    """
    stem = _file_stem(track.name)
    if layout not in ("f1tenth_racetracks", "f1tenth_gym"):
        raise ExportError(f"unknown export layout {show(layout)} (choose f1tenth_racetracks or f1tenth_gym)")
    folder = check_output_directory(directory)
    if layout == "f1tenth_gym":
        folder = check_output_directory(folder / stem)
    grid = occupancy_grid(track, resolution, margin)
    raceline_text = f1tenth_raceline_text(raceline, psi_zero)
    result = TrackExport(
        directory=folder,
        map_image=folder / f"{stem}_map.png",
        map_yaml=folder / f"{stem}_map.yaml",
        centerline_csv=folder / f"{stem}_centerline.csv",
        raceline_csv=folder / f"{stem}_raceline.csv",
        occupancy=grid,
    )
    paths = [result.map_image, result.map_yaml, result.centerline_csv, result.raceline_csv]
    if force is not None:
        check_outputs(paths, force=force)
    write_files(
        [
            (result.map_image, grid.png_bytes()),
            (result.map_yaml, grid.yaml_text(result.map_image.name, mode=layout != "f1tenth_gym").encode("utf-8")),
            (result.centerline_csv, f1tenth_centerline_text(track).encode("utf-8")),
            (result.raceline_csv, raceline_text.encode("utf-8")),
        ]
    )
    if force is not None:
        record_outputs(paths)
    return result
