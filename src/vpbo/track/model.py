"""Race tracks: a closed centerline with a width to each side.

A :class:`Track` couples a :class:`~vpbo.geometry.ClosedCurve` centerline
with the distance from it to the left and right boundary. Tracks load
strictly from YAML or from the common ``x,y,w_right,w_left`` CSV format, are
validated (closed, no self-intersection of the centerline or of either
boundary; where a boundary would fold over in a corner the width there is
clipped to what the corner allows, with a warning, :mod:`vpbo.track.widths`)
and offer the Frenet
projection and the track-limit tests the simulator and the planner use.

File formats and built-in tracks: :mod:`vpbo.track.io`; loading by name
or path: :func:`load_track`.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike

from vpbo._config import Range, atomic_write_text, check_value
from vpbo._format import fmt, html_table
from vpbo.errors import TrackError, TrackWarning, show
from vpbo.geometry.curve import ClosedCurve
from vpbo.geometry.footprint import footprint_points
from vpbo.geometry.polyline import first_self_intersection
from vpbo.geometry.smoothing import input_arc_lengths, smooth_loop, spline_bowing
from vpbo.track.io import TrackData, check_track_name, read_track_csv, read_track_yaml, track_yaml_text
from vpbo.track.widths import check_boundaries, check_width_scale, clip_message, clip_widths

if TYPE_CHECKING:
    from matplotlib.axes import Axes

_MIN_POINTS = 4

MAX_NODES = 200_000
"""Most centerline points read, and most nodes of the resampled centerline [-] (20 km at 0.1 m)."""

MAX_COORDINATE = 1e7
"""Largest magnitude of a centerline coordinate or a width [m] (beyond any place on Earth in a projected frame)."""

_POSITIVE = Range(0.0, closed="neither")


@dataclass(frozen=True, eq=False)
class Track:
    """A closed race track.

    Attributes
    ----------
    name
        Track name.
    centerline
        Closed centerline, arc-length parameterised.
    w_left
        (M,) distance from the centerline to the left boundary at the
        centerline nodes ``centerline.s`` [m].
    w_right
        (M,) distance from the centerline to the right boundary [m].
    source
        Where the track came from: a file path, ``"builtin:<name>"`` or a
        free label for tracks built in memory.
    description
        Free text, may be empty.
    smooth
        The smoothing tolerance the centerline was fitted with [m], or ``None`` (interpolated).
    """

    name: str
    centerline: ClosedCurve
    w_left: np.ndarray
    w_right: np.ndarray
    source: str = "<memory>"
    description: str = ""
    smooth: float | None = None

    def __post_init__(self) -> None:
        check_track_name(self.name, self.source)
        m = len(self.centerline.s)
        for attr in ("w_left", "w_right"):
            w = np.array(getattr(self, attr), dtype=float).reshape(-1)
            if w.size == 1:
                w = np.full(m, float(w[0]))
            if w.shape != (m,):
                raise TrackError(f"{self.source}: {attr} must have {m} values, got {w.size}")
            w.flags.writeable = False
            object.__setattr__(self, attr, w)

    # --------------------------------------------------------------- queries
    @property
    def length(self) -> float:
        """Length of the centerline [m]."""
        return self.centerline.length

    def width_left(self, s: ArrayLike) -> np.ndarray:
        """Distance to the left boundary at arc length ``s``.

        Parameters
        ----------
        s
            Arc length [m], any shape, wrapped modulo the length.

        Returns
        -------
        numpy.ndarray
            Width [m], same shape; periodic linear interpolation of ``w_left``.
        """
        return self.centerline.interp(self.w_left, s)

    def width_right(self, s: ArrayLike) -> np.ndarray:
        """Distance to the right boundary at arc length ``s``.

        Parameters
        ----------
        s
            Arc length [m], any shape, wrapped modulo the length.

        Returns
        -------
        numpy.ndarray
            Width [m], same shape; periodic linear interpolation of ``w_right``.
        """
        return self.centerline.interp(self.w_right, s)

    def boundaries(self) -> tuple[np.ndarray, np.ndarray]:
        """Left and right boundary at the centerline nodes.

        Returns
        -------
        left, right : numpy.ndarray
            (M, 2) boundary points [m].
        """
        c = self.centerline
        n = c.normal(c.s)
        return c.xy + self.w_left[:, None] * n, c.xy - self.w_right[:, None] * n

    def project(
        self, points: ArrayLike, s_hint: ArrayLike | None = None, window: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Frenet projection onto the centerline.

        Parameters
        ----------
        points
            (..., 2) positions [m].
        s_hint
            Optional (...) arc lengths [m] near which to search.
        window
            Half width of the local search around ``s_hint`` [m].

        Returns
        -------
        s, d : numpy.ndarray
            (...) arc length in ``[0, length)`` [m] and signed lateral
            offset [m], positive to the left. See
            :meth:`vpbo.geometry.ClosedCurve.project`.
        """
        return self.centerline.project(points, s_hint=s_hint, window=window)

    def is_inside(
        self, points: ArrayLike, s_hint: ArrayLike | None = None, margin: float = 0.0
    ) -> np.ndarray:
        """Whether points lie on the track.

        Parameters
        ----------
        points
            (..., 2) positions [m].
        s_hint
            Optional (...) arc lengths [m] near which to project.
        margin
            Distance [m] the points must keep from the boundaries.

        Returns
        -------
        numpy.ndarray
            (...) bool, ``-w_right(s) + margin <= d <= w_left(s) - margin``.
        """
        s, d = self.project(points, s_hint=s_hint)
        return cast("np.ndarray", (d <= self.width_left(s) - margin) & (d >= -self.width_right(s) + margin))

    def footprint_inside(
        self,
        x: float,
        y: float,
        psi: float,
        length: float,
        width: float,
        s_hint: float | None = None,
    ) -> bool:
        """Whether a car's rectangular footprint lies on the track.

        Parameters
        ----------
        x, y
            Centre of the rectangle [m].
        psi
            Heading of the rectangle's long axis [rad].
        length, width
            Size of the rectangle [m].
        s_hint
            Optional arc length [m] near which to project.

        Returns
        -------
        bool
            True when the four corners and the four edge midpoints are all
            inside the boundaries.
        """
        pts = footprint_points(x, y, psi, length, width)
        hint = None if s_hint is None else np.full(len(pts), float(s_hint))
        return bool(np.all(self.is_inside(pts, s_hint=hint)))

    # --------------------------------------------------------------- loading
    @classmethod
    def from_arrays(
        cls,
        name: str,
        xy: ArrayLike,
        w_left: ArrayLike,
        w_right: ArrayLike,
        spacing: float = 0.1,
        source: str = "<arrays>",
        description: str = "",
        smooth: float | None = None,
    ) -> Track:
        """Build and validate a track from centerline points and widths.

        Parameters
        ----------
        name
            Track name.
        xy
            (K, 2) centerline points [m] of the closed loop, in the direction
            of travel; the last may repeat the first.
        w_left, w_right
            Widths [m] to the left / right boundary: one number or (K,).
        spacing
            Node spacing of the resampled centerline [m].
        source
            Label used in error messages and stored on the track.
        description
            Free text.
        smooth
            ``None``: the centerline is the periodic spline through the points.
            A tolerance [m] > 0: the periodic smoothing spline whose
            root-mean-square distance from the points is at most that
            (:func:`vpbo.geometry.smoothing.smooth_loop`); the widths are
            carried over at each point's projection onto it.

        Raises
        ------
        TrackError
            When the geometry is invalid (see the module docstring).

        Warns
        -----
        TrackWarning
            When the spline departs more than
            :data:`~vpbo.geometry.smoothing.BOW_TOLERANCE` from the straight
            line over a gap between sparse points (between the smoothed
            points when smoothing); when a boundary would fold over in a
            corner and its width there is clipped
            (:func:`vpbo.track.widths.clip_widths`, one line for the track).
        """
        pts = np.asarray(xy, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise TrackError(f"{source}: centerline must be a list of [x, y] points")
        k = len(pts)
        wl = _width_array(w_left, k, "width_left", source)
        wr = _width_array(w_right, k, "width_right", source)
        if not np.all(np.isfinite(pts)):
            raise TrackError(f"{source}: centerline has non-finite coordinates")
        far = np.abs(pts) > MAX_COORDINATE
        if far.any():
            i = int(np.argmax(far.any(axis=1)))
            raise TrackError(
                f"{source}: centerline point {i} ({show(pts[i, 0])}, {show(pts[i, 1])}) is beyond the "
                f"{MAX_COORDINATE:g} m accepted for a coordinate"
            )
        check_value(spacing, _POSITIVE, f"{source}: spacing [m]", error=TrackError)
        if k > MAX_NODES:
            raise TrackError(f"{source}: centerline has {k} points, more than the {MAX_NODES} accepted")
        nodes = float(np.sum(np.linalg.norm(np.diff(pts, axis=0, append=pts[:1]), axis=1))) / spacing
        if nodes > MAX_NODES:
            raise TrackError(
                f"{source}: a centerline of {nodes * spacing:.4g} m at spacing {spacing:g} m would have "
                f"{nodes:.3g} nodes, more than the {MAX_NODES} accepted; use a larger spacing"
            )
        # Drop consecutive duplicates, including a repeated closing point.
        nxt = np.roll(pts, -1, axis=0)
        keep = np.linalg.norm(nxt - pts, axis=1) > 1e-9
        pts, wl, wr = pts[keep], wl[keep], wr[keep]
        if len(pts) < _MIN_POINTS:
            raise TrackError(
                f"{source}: centerline needs at least {_MIN_POINTS} distinct points, got {len(pts)}"
            )
        where = first_self_intersection(np.vstack([pts, pts[:1]]))
        if where is not None:
            raise TrackError(
                f"{source}: centerline is self-intersecting near ({where[0]:.2f}, {where[1]:.2f})"
            )
        smooth = _check_smooth(smooth, source)
        try:
            fitted = pts if smooth is None else smooth_loop(pts, smooth).xy
            curve = ClosedCurve.from_points(fitted, spacing=float(spacing))
        except ValueError as exc:
            raise TrackError(f"{source}: cannot fit the centerline ({exc})") from None
        bow = spline_bowing(fitted, curve.position(np.linspace(0.0, curve.length, 8 * len(pts) + len(curve.s),
                                                            endpoint=False)))
        if bow is not None:
            warnings.warn(
                f"{source}: the centerline spline bows {bow.deviation:.2f} m off the straight line between "
                f"points {bow.index} and {(bow.index + 1) % len(pts)} (near ({bow.where[0]:.2f}, "
                f"{bow.where[1]:.2f})); add points along that stretch if it is straight",
                TrackWarning, stacklevel=2)
        where = first_self_intersection(np.vstack([curve.xy, curve.xy[:1]]))
        if where is not None:
            raise TrackError(
                f"{source}: centerline is self-intersecting near ({where[0]:.2f}, {where[1]:.2f})"
            )
        s_in = input_arc_lengths(curve, pts)
        s_ext = np.append(s_in, curve.length)
        wl_nodes = np.interp(curve.s, s_ext, np.append(wl, wl[0]))
        wr_nodes = np.interp(curve.s, s_ext, np.append(wr, wr[0]))
        check_width_scale(curve, wl_nodes, wr_nodes, source)
        wl_nodes, wr_nodes, clip = clip_widths(curve, wl_nodes, wr_nodes)
        if clip is not None:
            warnings.warn(clip_message(source, clip), TrackWarning, stacklevel=2)
        track = cls(
            name=name,
            centerline=curve,
            w_left=wl_nodes,
            w_right=wr_nodes,
            source=source,
            description=description,
            smooth=smooth,
        )
        track._validate_boundaries()
        return track

    def _validate_boundaries(self) -> None:
        check_boundaries(self.centerline, self.w_left, self.w_right, self.source)

    @classmethod
    def _from_data(cls, data: TrackData) -> Track:
        """Build and validate a track from the contents of a track file.

        Parameters
        ----------
        data
            Name, points, widths, spacing, source and description, see
            :class:`vpbo.track.io.TrackData`.

        Raises
        ------
        TrackError
            When the geometry is invalid (see the module docstring).
        """
        return cls.from_arrays(
            data.name,
            data.xy,
            data.w_left,
            data.w_right,
            spacing=data.spacing,
            source=data.source,
            description=data.description,
            smooth=data.smooth,
        )

    @classmethod
    def from_file(cls, path: str | os.PathLike[str]) -> Track:
        """Load a track file, YAML (``.yaml``/``.yml``) or CSV (``.csv``).

        Parameters
        ----------
        path
            Track file.

        Raises
        ------
        TrackError
            Unknown suffix, unreadable file or invalid track.
        """
        p = Path(path)
        suffix = p.suffix.lower()
        if suffix in (".yaml", ".yml"):
            return cls.from_yaml(p)
        if suffix == ".csv":
            return cls.from_csv(p)
        raise TrackError(
            f"{p}: unknown track file type {show(p.suffix)} (expected .yaml, .yml or .csv)"
        )

    @classmethod
    def from_yaml(cls, path: str | os.PathLike[str]) -> Track:
        """Load a track from a YAML file (format in :mod:`vpbo.track.io`).

        Parameters
        ----------
        path
            YAML file.

        Raises
        ------
        TrackError
            Unreadable file, invalid YAML, unknown or missing keys, or an
            invalid track; the message names the file.
        """
        return cls._from_data(read_track_yaml(path))

    @classmethod
    def from_csv(cls, path: str | os.PathLike[str]) -> Track:
        """Load a track from a CSV file with columns ``x,y,w_right,w_left``.

        One point per line, metres; a header line of column names, ``#``
        comments and blank lines are allowed (see
        :func:`~vpbo.track.io.read_track_csv`). The track name is the file stem.

        Parameters
        ----------
        path
            CSV file.

        Raises
        ------
        TrackError
            Unreadable file, malformed line, or an invalid track.
        """
        return cls._from_data(read_track_csv(path))

    # ---------------------------------------------------------------- saving
    def _to_data(self) -> TrackData:
        """The track as the contents of a track file.

        Returns
        -------
        TrackData
            The centerline nodes, the widths at the nodes and the node
            spacing [m], so that :meth:`_from_data` gives back the same nodes.
        """
        c = self.centerline
        return TrackData(
            name=self.name,
            xy=np.asarray(c.xy),
            w_left=self.w_left,
            w_right=self.w_right,
            spacing=c.length / len(c.s),
            source=self.source,
            description=self.description,
        )

    def to_yaml(self, path: str | os.PathLike[str]) -> None:
        """Write the track as YAML, atomically.

        The centerline nodes are written with the node spacing, so loading
        the file gives back the same nodes.

        Parameters
        ----------
        path
            Destination file.
        """
        atomic_write_text(path, track_yaml_text(self._to_data()))

    # --------------------------------------------------------------- display
    def summary(self) -> dict[str, Any]:
        """Headline numbers of the track.

        Returns
        -------
        dict
            ``name``, ``source``, ``length`` [m], ``min_width`` and
            ``max_width`` (total width, left plus right) [m],
            ``min_radius`` (smallest centerline radius at the nodes) [m] and
            ``nodes`` (centerline nodes) [-].
        """
        c = self.centerline
        total = self.w_left + self.w_right
        kmax = float(np.max(np.abs(c.curvature(c.s))))
        return {
            "name": self.name,
            "source": self.source,
            "length": self.length,
            "min_width": float(total.min()),
            "max_width": float(total.max()),
            "min_radius": 1.0 / kmax if kmax > 0 else math.inf,
            "nodes": len(c.s),
        }

    def __repr__(self) -> str:
        s = self.summary()
        width = _width_text(s["min_width"], s["max_width"])
        return (f"Track({self.name!r}, {s['length']:.2f} m, width {width}, "
                f"min radius {s['min_radius']:.2f} m, {s['nodes']} nodes, source {self.source!r})")

    def _repr_html_(self) -> str:
        s = self.summary()
        rows = [("length", fmt(s["length"], 2, "m")), ("width", _width_text(s["min_width"], s["max_width"])),
                ("min radius", fmt(s["min_radius"], 2, "m")), ("nodes", s["nodes"]), ("source", self.source)]
        if self.description:
            rows.append(("description", self.description))
        return html_table(f"Track {self.name}", rows)

    def plot(self, ax: Axes | None = None, *, centerline: bool = True) -> Axes:
        """Draw the track: boundaries, centerline and direction of travel.

        Parameters
        ----------
        ax
            Axes to draw onto; a new pyplot figure when ``None``.
        centerline
            Also draw the centerline and the arrow from the start in the
            direction of travel (:func:`vpbo.viz.track.plot_track`).

        Returns
        -------
        matplotlib.axes.Axes
            The axes, equal aspect, metres on both axes.
        """
        from vpbo.viz.track import plot_track

        return plot_track(self, ax, centerline, pyplot=True)


# ---------------------------------------------------------------- helpers
def _width_text(lo: float, hi: float) -> str:
    """Total width [m] as text: one value, or the range when it varies."""
    return f"{lo:.2f} m" if hi - lo < 5e-3 else f"{lo:.2f}-{hi:.2f} m"


def _width_array(value: ArrayLike, k: int, key: str, source: str) -> np.ndarray:
    w = np.asarray(value, dtype=float)
    if w.ndim == 0:
        w = np.full(k, float(w))
    elif w.shape != (k,):
        raise TrackError(
            f"{source}: {key} has {w.size} values but the centerline has {k} points "
            "(give one number or one value per point)"
        )
    if not np.all(np.isfinite(w)):
        raise TrackError(f"{source}: {key} has non-finite values")
    bad = (w <= 0) | (w > MAX_COORDINATE)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise TrackError(
            f"{source}: {key} must be in (0, {MAX_COORDINATE:g}] m, got {show(w[i])} at point {i}"
        )
    return w.copy()


def _check_smooth(value: float | None, source: str) -> float | None:
    if value is None:
        return None
    check_value(value, _POSITIVE, f"{source}: smooth [m]", error=TrackError)
    return float(value)


# --------------------------------------------------------------- built-ins
