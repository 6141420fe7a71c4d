"""Export of tracks and racelines in the F1TENTH file formats.

Three kinds of file are written, all in SI units:

* **Raceline CSV**, the layout of the TUM ``global_racetrajectory_optimization``
  output (``traj_race_cl.csv``) and of the ``<Name>_raceline.csv`` files of
  the ``f1tenth_racetracks`` repository: three ``#`` comment lines, then one
  node per line, semicolon separated, columns ``s;x;y;psi;kappa;vx;ax``. The
  three header lines let F1TENTH Gym's examples read the file with
  ``np.loadtxt(path, delimiter=";", skiprows=3)``; ``comments="#"`` works too.
* **Centerline CSV**, ``x,y,w_right,w_left`` with the header
  ``# x_m,y_m,w_tr_right_m,w_tr_left_m`` (TUM racetrack-database layout);
  :func:`vpbo.track.load_track` reads it back.
* **Occupancy map** for ROS ``map_server`` and the F1TENTH Gym / simulator:
  an 8-bit grayscale PNG (free 254, occupied 0) and its YAML description.

:func:`export_track` writes all four into one folder in the
``f1tenth_racetracks`` layout::

    <dir>/<name>_map.png
    <dir>/<name>_map.yaml
    <dir>/<name>_centerline.csv
    <dir>/<name>_raceline.csv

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

All files are written atomically (temporary file and rename); a group of
files is renamed into place only after every one of them was written.
"""

from __future__ import annotations

import io
import json
import math
import os
import re
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import ArrayLike

from vpbo.errors import ConfigError, VpboError

if TYPE_CHECKING:
    from vpbo.raceline import Raceline
    from vpbo.track import Track

PsiZero = Literal["east", "north"]
"""Where ``psi = 0`` points: the +x axis (``"east"``) or the +y axis (``"north"``, TUM)."""

RACELINE_COLUMNS = "# s;x;y;psi;kappa;vx;ax"
"""First header line of the raceline CSV (same as :data:`vpbo.raceline.CSV_HEADER`)."""

RACELINE_UNITS = "# s_m;x_m;y_m;psi_rad;kappa_radpm;vx_mps;ax_mps2"
"""Third header line of the raceline CSV: the column names of the TUM format."""

CENTERLINE_HEADER = "# x_m,y_m,w_tr_right_m,w_tr_left_m"
"""Header line of the centerline CSV."""

FREE = 254
"""Gray value of a free pixel [-]."""

OCCUPIED = 0
"""Gray value of an occupied pixel [-]."""

OCCUPIED_THRESH = 0.65
"""``map_server`` occupancy probability above which a pixel is occupied [-]."""

FREE_THRESH = 0.196
"""``map_server`` occupancy probability below which a pixel is free [-]."""

MAX_PIXELS = 25_000_000
"""Largest number of pixels of an occupancy map [-]."""

_PLAIN_YAML = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]*")


class ExportError(VpboError):
    """An export destination cannot be written."""


# --------------------------------------------------------------------------
# occupancy map


@dataclass(frozen=True, eq=False)
class OccupancyMap:
    """A ROS ``map_server`` occupancy image of a track.

    Attributes
    ----------
    image
        (H, W) uint8 gray values, :data:`FREE` (254) on the track and
        :data:`OCCUPIED` (0) elsewhere. Row 0 is the top of the map (largest
        y), column 0 the left (smallest x), as ``map_server`` reads images.
    resolution
        Edge length of a pixel [m/pixel].
    origin
        ``(x, y, yaw)`` of the map in the world [m, m, rad]: ``(x, y)`` is
        the lower-left corner of the lower-left pixel; ``yaw`` is 0.

    Notes
    -----
    Pixel ``(row, col)`` covers ``x in [ox + col r, ox + (col + 1) r)`` and
    ``y in [oy + (H - 1 - row) r, oy + (H - row) r)``, with ``r`` the
    resolution; its centre is at ``ox + (col + 0.5) r``,
    ``oy + (H - row - 0.5) r``.
    """

    image: np.ndarray
    resolution: float
    origin: tuple[float, float, float]

    def __post_init__(self) -> None:
        img = np.array(self.image, dtype=np.uint8)
        if img.ndim != 2 or img.size == 0:
            raise ValueError(f"image must have shape (H, W) with H, W >= 1, got {img.shape}")
        img.flags.writeable = False
        object.__setattr__(self, "image", img)
        res = float(self.resolution)
        if not (math.isfinite(res) and res > 0.0):
            raise ValueError(f"resolution must be positive and finite, got {self.resolution}")
        object.__setattr__(self, "resolution", res)
        origin = tuple(float(v) for v in self.origin)
        if len(origin) != 3 or not all(math.isfinite(v) for v in origin):
            raise ValueError(f"origin must be three finite numbers (x, y, yaw), got {self.origin}")
        object.__setattr__(self, "origin", origin)

    @property
    def height(self) -> int:
        """Number of pixel rows H [-]."""
        return int(self.image.shape[0])

    @property
    def width(self) -> int:
        """Number of pixel columns W [-]."""
        return int(self.image.shape[1])

    @property
    def free(self) -> np.ndarray:
        """(H, W) bool, True where the pixel is free (on the track)."""
        return self.image == FREE

    def pixel_to_world(self, rows: ArrayLike, cols: ArrayLike) -> np.ndarray:
        """World position of pixel centres.

        Parameters
        ----------
        rows, cols
            Pixel row (0 at the top) and column (0 at the left), broadcastable
            to a common shape (...); need not lie inside the image.

        Returns
        -------
        numpy.ndarray
            (..., 2) centre positions ``(x, y)`` [m].
        """
        r, c = np.broadcast_arrays(np.asarray(rows, dtype=float), np.asarray(cols, dtype=float))
        ox, oy, _ = self.origin
        x = ox + (c + 0.5) * self.resolution
        y = oy + (self.height - r - 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def world_to_pixel(self, points: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Pixel that contains each world position.

        Parameters
        ----------
        points
            (..., 2) positions ``(x, y)`` [m].

        Returns
        -------
        rows, cols : numpy.ndarray
            (...) int row (0 at the top) and column (0 at the left); may lie
            outside the image, see :meth:`contains`.
        """
        p = np.asarray(points, dtype=float)
        if p.shape[-1:] != (2,):
            raise ValueError(f"points must have shape (..., 2), got {p.shape}")
        ox, oy, _ = self.origin
        cols = np.floor((p[..., 0] - ox) / self.resolution).astype(int)
        rows = self.height - 1 - np.floor((p[..., 1] - oy) / self.resolution).astype(int)
        return rows, cols

    def contains(self, rows: ArrayLike, cols: ArrayLike) -> np.ndarray:
        """Whether pixel indices lie inside the image.

        Parameters
        ----------
        rows, cols
            Integer pixel indices, broadcastable to a common shape (...).

        Returns
        -------
        numpy.ndarray
            (...) bool.
        """
        r, c = np.broadcast_arrays(np.asarray(rows), np.asarray(cols))
        return (r >= 0) & (r < self.height) & (c >= 0) & (c < self.width)

    def is_free(self, points: ArrayLike) -> np.ndarray:
        """Whether world positions fall on free pixels.

        Parameters
        ----------
        points
            (..., 2) positions ``(x, y)`` [m].

        Returns
        -------
        numpy.ndarray
            (...) bool; False outside the image.
        """
        rows, cols = self.world_to_pixel(points)
        inside = self.contains(rows, cols)
        out = np.zeros(rows.shape, dtype=bool)
        out[inside] = self.image[rows[inside], cols[inside]] == FREE
        return out

    def png_bytes(self) -> bytes:
        """The image encoded as an 8-bit grayscale PNG.

        Returns
        -------
        bytes
            PNG file contents, H rows of W pixels, mode ``L``.
        """
        from PIL import Image

        buf = io.BytesIO()
        Image.fromarray(np.ascontiguousarray(self.image)).save(buf, format="PNG")
        return buf.getvalue()

    def yaml_text(self, image: str) -> str:
        """The ``map_server`` YAML description of the map.

        Parameters
        ----------
        image
            Image file name as written in the YAML, relative to the YAML
            file's folder.

        Returns
        -------
        str
            YAML with ``image``, ``mode`` (trinary), ``resolution`` [m/pixel],
            ``origin`` [m, m, rad], ``negate`` (0), ``occupied_thresh`` and
            ``free_thresh``.
        """
        name = image if _PLAIN_YAML.fullmatch(image) else json.dumps(image)
        ox, oy, yaw = self.origin
        lines = [
            f"image: {name}",
            "mode: trinary",
            f"resolution: {self.resolution!r}",
            f"origin: [{ox!r}, {oy!r}, {yaw!r}]",
            "negate: 0",
            f"occupied_thresh: {OCCUPIED_THRESH!r}",
            f"free_thresh: {FREE_THRESH!r}",
        ]
        return "\n".join(lines) + "\n"


def _check_positive(value: float, what: str, unit: str, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ConfigError(f"{what} must be a number [{unit}], got {value!r}")
    v = float(value)
    ok = math.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{what} must be a finite number {bound} [{unit}], got {value!r}")
    return v


def _boundary_polygons(track: Track) -> tuple[np.ndarray, np.ndarray]:
    """Left and right boundary, (n, 2) each [m], four points per centerline node."""
    c = track.centerline
    n = 4 * len(c.s)
    s = np.arange(n) * (c.length / n)
    return c.to_cartesian(s, track.width_left(s)), c.to_cartesian(s, -track.width_right(s))


def occupancy_grid(track: Track, resolution: float = 0.05, margin: float = 1.0) -> OccupancyMap:
    """Rasterise a track into an occupancy map.

    Parameters
    ----------
    track
        The track.
    resolution
        Pixel edge length [m/pixel], > 0.
    margin
        Occupied border [m], >= 0, between the bounding box of the track
        boundaries and the edge of the image.

    Returns
    -------
    OccupancyMap
        A pixel is free when its centre lies in the corridor between the
        left and the right boundary, occupied otherwise. The origin is
        snapped to a multiple of the resolution, so that pixel edges fall on
        multiples of it.

    Raises
    ------
    ConfigError
        For a resolution or margin that is not a positive (non-negative)
        finite number, or a map of more than :data:`MAX_PIXELS` pixels.

    Notes
    -----
    The boundaries are the closed polygons through
    ``position(s) +- w(s) normal(s)`` at four points per centerline node.
    Each pixel row is filled by the even-odd rule over the edges of both
    polygons: a pixel centre is free when a ray from it to the left crosses
    an odd number of edges, which for two nested loops is the corridor
    between them. Each edge counts for the rows whose centre height lies in
    ``[min(y_a, y_b), max(y_a, y_b))``, so a vertex is counted once where the
    boundary passes through a row and never at a horizontal tangent.
    """
    res = _check_positive(resolution, "resolution", "m/pixel")
    pad = _check_positive(margin, "margin", "m", allow_zero=True)
    left, right = _boundary_polygons(track)
    pts = np.vstack([left, right])
    lo = pts.min(axis=0) - pad
    hi = pts.max(axis=0) + pad
    ox = round(math.floor(lo[0] / res) * res, 9)
    oy = round(math.floor(lo[1] / res) * res, 9)
    width = max(1, int(math.ceil((hi[0] - ox) / res)))
    height = max(1, int(math.ceil((hi[1] - oy) / res)))
    if width * height > MAX_PIXELS:
        raise ConfigError(
            f"resolution {res!r} m/pixel gives a {width} x {height} pixel map "
            f"(more than {MAX_PIXELS:,} pixels); use a coarser resolution"
        )

    a = np.vstack([left, right])
    b = np.vstack([np.roll(left, -1, axis=0), np.roll(right, -1, axis=0)])
    y_lo = np.minimum(a[:, 1], b[:, 1])
    y_hi = np.maximum(a[:, 1], b[:, 1])
    k_start = np.clip(np.ceil((y_lo - oy) / res - 0.5), 0, height).astype(np.int64)
    k_end = np.clip(np.ceil((y_hi - oy) / res - 0.5), 0, height).astype(np.int64)
    count = np.maximum(k_end - k_start, 0)
    edge = np.repeat(np.arange(len(a)), count)
    first = np.repeat(np.cumsum(count) - count, count)
    k = k_start[edge] + (np.arange(len(edge)) - first)
    y = oy + (k + 0.5) * res
    ax, ay, bx, by = a[edge, 0], a[edge, 1], b[edge, 0], b[edge, 1]
    x_cross = ax + (y - ay) * (bx - ax) / (by - ay)
    col = np.clip(np.floor((x_cross - ox) / res - 0.5).astype(np.int64) + 1, 0, width)
    toggles = np.zeros((height, width + 1), dtype=np.uint8)
    np.add.at(toggles, (k, col), 1)
    inside = (np.cumsum(toggles, axis=1, dtype=np.uint8)[:, :width] & 1).astype(bool)
    image = np.where(inside[::-1], FREE, OCCUPIED).astype(np.uint8)
    return OccupancyMap(image=image, resolution=res, origin=(ox, oy, 0.0))


# --------------------------------------------------------------------------
# CSV text


def _wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angle [rad] wrapped into ``(-pi, pi]``."""
    return math.pi - np.mod(math.pi - a, 2.0 * math.pi)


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
        psi = _wrap_angle(np.asarray(raceline.psi, dtype=float) - 0.5 * math.pi)
        convention = "psi = heading from the +y axis (north), counter-clockwise, in (-pi, pi] (TUM convention)"
    else:
        raise ConfigError(f"unknown psi convention {psi_zero!r} (allowed: east, north)")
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


# --------------------------------------------------------------------------
# writing


def check_output_directory(directory: str | os.PathLike[str]) -> Path:
    """Check that a directory can hold output files, without creating it.

    Parameters
    ----------
    directory
        Folder to write into; it and missing parents are created on writing.

    Returns
    -------
    pathlib.Path
        ``directory`` as a path.

    Raises
    ------
    ExportError
        If ``directory`` or its nearest existing parent is not a directory.
    """
    p = Path(directory)
    for q in (p, *p.parents):
        if q.exists():
            if not q.is_dir():
                if q == p:
                    raise ExportError(f"{p}: exists and is not a directory")
                raise ExportError(f"{p}: cannot create the directory, {q} is not a directory")
            break
    return p


def _missing_dirs(directory: Path) -> list[Path]:
    """The folders ``mkdir(parents=True)`` would create, outermost first."""
    missing = []
    for q in (directory, *directory.parents):
        if q.exists():
            break
        missing.append(q)
    return missing[::-1]


def _write_files(files: Sequence[tuple[Path, bytes]]) -> None:
    """Write several files atomically as a group.

    Every file is first written to a temporary file beside it and synced;
    only then are all renamed into place. On a failure before the renames,
    the temporary files and any folder created here are removed.

    Raises
    ------
    ExportError
        If a destination is a directory or cannot be written.
    """
    targets = [(Path(p), data) for p, data in files]
    for p, _ in targets:
        check_output_directory(p.parent)
        if p.is_dir():
            raise ExportError(f"{p}: is a directory")
    umask = os.umask(0)
    os.umask(umask)
    created: list[Path] = []
    temps: list[str] = []
    where = targets[0][0] if targets else Path()
    try:
        for p, _ in targets:
            where = p.parent
            missing = _missing_dirs(p.parent)
            p.parent.mkdir(parents=True, exist_ok=True)
            created.extend(missing)
        for p, data in targets:
            where = p
            fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=p.parent)
            temps.append(tmp)
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(tmp, 0o666 & ~umask)
        for (p, _), tmp in zip(targets, temps, strict=True):
            where = p
            os.replace(tmp, p)
    except BaseException as exc:
        for tmp in temps:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
        for d in reversed(created):
            try:
                d.rmdir()
            except OSError:
                pass
        if isinstance(exc, OSError):
            raise ExportError(f"{where}: cannot write ({exc.strerror or exc})") from None
        raise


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
    _write_files([(p, f1tenth_raceline_text(raceline, psi_zero).encode("utf-8"))])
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
    _write_files([(p, f1tenth_centerline_text(track).encode("utf-8"))])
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
    _write_files(
        [
            (r_path, f1tenth_raceline_text(raceline, psi_zero).encode("utf-8")),
            (c_path, f1tenth_centerline_text(track).encode("utf-8")),
        ]
    )
    return r_path, c_path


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
        raise ExportError(f"track name {name!r} cannot be used as a file name")
    return text


def export_track(
    track: Track,
    raceline: Raceline,
    directory: str | os.PathLike[str],
    resolution: float = 0.05,
    margin: float = 1.0,
    psi_zero: PsiZero = "east",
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
    folder = check_output_directory(directory)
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
    _write_files(
        [
            (result.map_image, grid.png_bytes()),
            (result.map_yaml, grid.yaml_text(result.map_image.name).encode("utf-8")),
            (result.centerline_csv, f1tenth_centerline_text(track).encode("utf-8")),
            (result.raceline_csv, raceline_text.encode("utf-8")),
        ]
    )
    return result
