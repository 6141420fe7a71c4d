"""Track construction: layouts from straights and turns, and random tracks.

:func:`centerline_from_segments` turns a list of :class:`Straight` and
:class:`Turn` pieces into centerline points; each turn has smooth
(raised-cosine) curvature transitions, so the curvature is continuous and
peaks at exactly ``1 / radius``. The built-in tracks were laid out this way.

:func:`generate_track` draws a random closed track from a seed: random radii
at sorted random angles around a centre, joined by a periodic spline and
smoothed, and rejected until the track is valid and no tighter than the
allowed radius.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from vpbo._config import Integer, Range, check_value
from vpbo.errors import TrackError
from vpbo.geometry.curve import ClosedCurve
from vpbo.track.model import Track

_SMOOTH_SIGMA = 1.5
"""Standard deviation of the Gaussian smoothing of random centerlines [m]."""


@dataclass(frozen=True)
class Straight:
    """A straight piece of centerline.

    Attributes
    ----------
    length
        Length [m].
    """

    length: float


@dataclass(frozen=True)
class Turn:
    """A turn of constant peak curvature with smooth entry and exit.

    Attributes
    ----------
    angle
        Heading change [rad], positive for a left turn.
    radius
        Smallest radius, reached in the middle of the turn [m].
    ramp
        Length of each raised-cosine curvature transition [m] (shortened
        when the turn is too short for two of them).
    """

    angle: float
    radius: float
    ramp: float = 1.0


def _turn_profile(turn: Turn, step: float) -> tuple[np.ndarray, float]:
    """Curvature samples (midpoints of cells of width ~``step``) of one turn."""
    if not (turn.radius > 0 and math.isfinite(turn.radius) and math.isfinite(turn.angle)):
        raise ValueError(f"invalid turn {turn}")
    kappa0 = math.copysign(1.0 / turn.radius, turn.angle)
    arc = abs(turn.angle) * turn.radius
    ramp = min(max(turn.ramp, 0.0), arc)
    total = arc + ramp
    n = max(int(math.ceil(total / step)), 2)
    u = (np.arange(n) + 0.5) * (total / n)
    k = np.full(n, kappa0)
    if ramp > 0:
        up = u < ramp
        down = u > total - ramp
        k[up] = kappa0 * 0.5 * (1.0 - np.cos(math.pi * u[up] / ramp))
        k[down] = kappa0 * 0.5 * (1.0 - np.cos(math.pi * (total - u[down]) / ramp))
    # Make the heading change exact despite the discretisation.
    k *= turn.angle / (np.sum(k) * (total / n))
    return k, total / n


def centerline_from_segments(
    segments: Sequence[Straight | Turn],
    spacing: float = 0.5,
    close_with: tuple[int, int] | None = None,
    step: float = 0.002,
) -> np.ndarray:
    """Centerline points of a closed layout made of straights and turns.

    Parameters
    ----------
    segments
        Pieces in the order of travel, starting at the origin heading along
        +x. Their heading changes must add up to +-2 pi.
    spacing
        Approximate spacing of the returned points [m].
    close_with
        Indices of two non-parallel :class:`Straight` pieces whose lengths
        are solved for so that the layout closes; their given lengths are
        ignored. ``None``: the layout must close as given.
    step
        Integration step [m].

    Returns
    -------
    numpy.ndarray
        (K, 2) points [m], evenly spaced in arc length, closing point not
        repeated.

    Raises
    ------
    ValueError
        Heading changes not adding up to a full turn, an unclosable layout,
        or a solved straight length that is negative.
    """
    total_angle = sum(p.angle for p in segments if isinstance(p, Turn))
    if abs(abs(total_angle) - 2.0 * math.pi) > 1e-9:
        raise ValueError(f"turn angles add up to {math.degrees(total_angle):.3f} deg, not +-360")
    lengths = [p.length if isinstance(p, Straight) else 0.0 for p in segments]

    def build(lengths: list[float]) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray]:
        ds_list, k_list = [], []
        for p, length in zip(segments, lengths, strict=True):
            if isinstance(p, Straight):
                if length < 0:
                    raise ValueError(f"negative straight length {length:.3f} m")
                n = max(int(math.ceil(length / step)), 1) if length > 0 else 0
                ds_list.append(np.full(n, length / n) if n else np.zeros(0))
                k_list.append(np.zeros(n))
            else:
                k, ds_turn = _turn_profile(p, step)
                ds_list.append(np.full(len(k), ds_turn))
                k_list.append(k)
        ds = np.concatenate(ds_list)
        k = np.concatenate(k_list)
        heading_end = np.cumsum(k * ds)
        heading_mid = heading_end - 0.5 * k * ds
        return (
            ds_list,
            k_list,
            np.column_stack([ds * np.cos(heading_mid), ds * np.sin(heading_mid)]),
        )

    if close_with is not None:
        ia, ib = close_with
        if not (isinstance(segments[ia], Straight) and isinstance(segments[ib], Straight)):
            raise ValueError("close_with must name two Straight pieces")
        base = list(lengths)
        base[ia] = base[ib] = 0.0
        gap = -build(base)[2].sum(axis=0)
        heading = np.cumsum([p.angle if isinstance(p, Turn) else 0.0 for p in segments])
        ua = np.array([math.cos(heading[ia]), math.sin(heading[ia])])
        ub = np.array([math.cos(heading[ib]), math.sin(heading[ib])])
        mat = np.column_stack([ua, ub])
        if abs(np.linalg.det(mat)) < 1e-6:
            raise ValueError("the two closing straights are parallel")
        la, lb = np.linalg.solve(mat, gap)
        lengths = list(base)
        lengths[ia], lengths[ib] = float(la), float(lb)
    steps = build(lengths)[2]
    pos = np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)])
    miss = float(np.linalg.norm(pos[-1]))
    if miss > 1e-4:
        raise ValueError(f"layout does not close (end is {miss:.4f} m from the start)")
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(steps, axis=1))])
    n = max(int(round(s[-1] / spacing)), 4)
    targets = np.arange(n) * (s[-1] / n)
    return np.column_stack([np.interp(targets, s, pos[:, 0]), np.interp(targets, s, pos[:, 1])])


def generate_track(
    seed: int,
    *,
    n_control: int = 10,
    mean_radius: float = 10.0,
    width: float = 1.8,
    min_radius: float = 2.0,
    max_attempts: int = 100,
) -> Track:
    """Random closed track, deterministic for a given seed.

    Control points are drawn at jittered, sorted random angles around the
    origin with random distances ``mean_radius * U(0.65, 1.35)``; the
    periodic spline through them, smoothed by a circular Gaussian filter of
    1.5 m standard deviation along the arc, is the centerline, which runs
    counter-clockwise or clockwise at random and starts on its straightest
    5 m. A draw is rejected when the track is invalid (self-intersection,
    boundaries folding over) or the centerline is tighter than
    ``min_radius`` or than ``width / 2 / 0.9`` somewhere; the next draw comes
    from the same seeded generator.

    Parameters
    ----------
    seed
        Seed of :func:`numpy.random.default_rng`.
    n_control
        Number of control points (>= 4).
    mean_radius
        Mean distance of the control points from the centre [m]; the track
        is roughly ``2 pi mean_radius`` long.
    width
        Total track width [m], split evenly to both sides.
    min_radius
        Smallest centerline radius allowed [m].
    max_attempts
        Number of draws before giving up.

    Returns
    -------
    Track
        Named ``random_<seed>``, source ``"generated:seed=<seed>"``.

    Raises
    ------
    TrackError
        Invalid arguments, or no valid track within ``max_attempts`` draws.
    """
    check_value(n_control, Integer(4), "generate: n_control", error=TrackError)
    for name, value in (("mean_radius", mean_radius), ("width", width), ("min_radius", min_radius)):
        check_value(value, Range(0.0, closed="neither"), f"generate: {name} [m]", error=TrackError)
    check_value(max_attempts, Integer(1), "generate: max_attempts", error=TrackError)
    rng = np.random.default_rng(seed)
    half = 0.5 * width
    r_allowed = max(min_radius, half / 0.9)
    source = f"generated:seed={seed}"
    for _ in range(max_attempts):
        base = np.arange(n_control) * (2.0 * math.pi / n_control)
        jitter = rng.uniform(-0.3, 0.3, n_control) * (2.0 * math.pi / n_control)
        angles = np.sort(base + jitter + rng.uniform(0.0, 2.0 * math.pi))
        radii = mean_radius * rng.uniform(0.65, 1.35, n_control)
        ctrl = np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])
        if rng.random() < 0.5:
            ctrl = ctrl[::-1]
        try:
            curve = ClosedCurve.from_points(ctrl, spacing=0.1)
            h = curve.length / len(curve.s)
            smooth = gaussian_filter1d(curve.xy, _SMOOTH_SIGMA / h, axis=0, mode="wrap")
            curve = ClosedCurve.from_points(smooth, spacing=0.1)
            if float(np.max(np.abs(curve.curvature(curve.s)))) * r_allowed > 1.0:
                continue
            # Start on the straightest stretch, points every ~0.5 m.
            n_pts = max(int(round(curve.length / 0.5)), 16)
            start = _straightest_start(curve)
            pts = curve.position(start + np.arange(n_pts) * (curve.length / n_pts))
            track = Track.from_arrays(
                f"random_{seed}",
                pts,
                half,
                half,
                source=source,
                description=f"random track, seed {seed}",
            )
        except (TrackError, ValueError):
            continue
        c = track.centerline
        s = np.arange(4 * len(c.s)) * (c.length / (4 * len(c.s)))
        if float(np.max(np.abs(c.curvature(s)))) * r_allowed <= 1.0:
            return track
    raise TrackError(f"generate: no valid track for seed {seed} in {max_attempts} attempts")


def _straightest_start(c: ClosedCurve) -> float:
    """Arc length [m] at the start of the lowest-curvature 5 m stretch of ``c``."""
    k = np.abs(c.curvature(c.s))
    n = len(k)
    win = max(1, min(n - 1, int(round(5.0 / (c.length / n)))))
    ext = np.concatenate([k, k[:win]])
    csum = np.concatenate([[0.0], np.cumsum(ext)])
    score = csum[win : win + n] - csum[:n]
    return float(c.s[int(np.argmin(score))])


@dataclass(frozen=True)
class Layout:
    """A track layout made of straights and turns.

    Attributes
    ----------
    segments
        Pieces in the order of travel (see :func:`centerline_from_segments`).
    close_with
        Indices of the two straights solved for to close the loop, or None.
    half_width
        Width to each side of the centerline [m].
    """

    segments: tuple[Straight | Turn, ...]
    close_with: tuple[int, int] | None
    half_width: float

    def points(self, spacing: float = 0.25) -> np.ndarray:
        """(K, 2) centerline points [m], about ``spacing`` apart."""
        return centerline_from_segments(self.segments, spacing=spacing, close_with=self.close_with)


def builtin_layouts() -> dict[str, Layout]:
    """The layouts of the built-in tracks.

    The packaged ``four_corners``, ``oval`` and ``technical`` YAML files hold
    ``Layout.points(0.25)`` of these, rounded to 0.1 mm.

    Returns
    -------
    dict of str to Layout
        A new dictionary on every call.
    """
    d = math.radians
    return {
        "four_corners": Layout(
            (
                Straight(14.0),
                Turn(d(50), 2.4, 1.5),
                Straight(10.0),
                Turn(d(130), 2.0, 1.5),
                Straight(0.0),
                Turn(d(40), 2.2, 1.5),
                Straight(0.0),
                Turn(d(140), 1.3, 1.5),
            ),
            (4, 6),
            0.9,
        ),
        "oval": Layout(
            (Straight(10.0), Turn(math.pi, 4.5, 1.5), Straight(10.0), Turn(math.pi, 4.5, 1.5)),
            None,
            1.0,
        ),
        "technical": Layout(
            (
                Straight(12.0),
                Turn(d(90), 3.0, 1.5),
                Straight(5.5),
                Turn(d(-40), 2.5, 1.2),
                Straight(1.2),
                Turn(d(40), 2.5, 1.2),
                Straight(3.0),
                Turn(d(90), 3.5, 1.5),
                Straight(22.0),
                Turn(math.pi, 1.6, 1.5),
                Straight(0.0),
                Turn(d(-90), 3.0, 1.5),
                Straight(0.0),
                Turn(d(90), 3.0, 1.5),
            ),
            (10, 12),
            0.85,
        ),
    }
