"""Seeded circuit layouts with the features of real racing circuits at 1:10.

:func:`generate_circuit` draws a closed layout from a seed out of the pieces
real circuits are made of, scaled to 1:10: straights of 8-45 m, fast
sweepers (R 10-19 m, taken at 10-13 m/s), medium corners (R 5-10 m),
hairpins (R 3.5-5 m, 140-180°), right-handers against the direction of the
loop and left-right chicanes (R 5-8 m), with the width changing between
1.5 and 3 m along the lap. It is 300-700 m long. The layout is closed by
solving for two of its straights (:func:`~vpbo.track.generate.centerline_from_segments`)
and redrawn until the track is valid (no self-intersection, no folding
boundary). :func:`circuit_suite` is the development suite of such
circuits, seeds 1-8 by default.
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np

from vpbo._config import Integer, check_value
from vpbo.errors import TrackError
from vpbo.track.generate import Straight, Turn, centerline_from_segments
from vpbo.track.model import Track

LENGTH_RANGE: tuple[float, float] = (300.0, 700.0)
"""Lap length of a generated circuit [m]."""

WIDTH_RANGE: tuple[float, float] = (1.5, 3.0)
"""Total width of a generated circuit [m]."""

SUITE_SEEDS: tuple[int, ...] = tuple(range(1, 9))
"""Seeds of the development suite (:func:`circuit_suite`)."""


def _corner(rng: np.random.Generator, kind: str, sign: float) -> Turn:
    """One corner of ``kind`` (``"hairpin"``, ``"medium"``, ``"sweeper"``) turning to ``sign``."""
    if kind == "hairpin":
        return Turn(sign * math.radians(rng.uniform(140.0, 180.0)), rng.uniform(3.5, 5.0), ramp=2.0)
    if kind == "medium":
        return Turn(sign * math.radians(rng.uniform(50.0, 110.0)), rng.uniform(5.0, 10.0), ramp=3.0)
    return Turn(sign * math.radians(rng.uniform(30.0, 90.0)), rng.uniform(10.0, 19.0), ramp=5.0)


def _draw_segments(rng: np.random.Generator) -> list[Straight | Turn]:
    """Pieces of one candidate layout (a counter-clockwise loop, heading changes adding up to 2π)."""
    n_corners = int(rng.integers(7, 12))
    kinds = list(rng.choice(["hairpin", "medium", "sweeper"], size=n_corners, p=[0.25, 0.4, 0.35]))
    kinds[int(rng.integers(n_corners))] = "hairpin"
    kinds[int(rng.integers(n_corners))] = "sweeper"
    signs = np.where(rng.random(n_corners) < 0.25, -1.0, 1.0)
    signs[0] = 1.0
    corners = [_corner(rng, k, s) for k, s in zip(kinds, signs)]
    net = sum(c.angle for c in corners)
    left = sum(c.angle for c in corners if c.angle > 0)
    right = net - left
    if left <= 0.0:
        raise ValueError("no left-hand corner")
    # Scale the left-handers so that the loop turns exactly once.
    factor = (2.0 * math.pi - right) / left
    if not 0.5 <= factor <= 1.6:
        raise ValueError("corner angles do not make a loop")
    corners = [Turn(c.angle * factor, c.radius, c.ramp) if c.angle > 0 else c for c in corners]
    if any(abs(c.angle) > math.radians(185.0) for c in corners):
        raise ValueError("a corner turns more than a hairpin")
    segments: list[Straight | Turn] = []
    for corner in corners:
        segments.append(Straight(float(rng.uniform(8.0, 45.0))))
        if rng.random() < 0.3:
            angle = math.radians(rng.uniform(25.0, 45.0))
            radius = rng.uniform(5.0, 8.0)
            first = 1.0 if rng.random() < 0.5 else -1.0
            segments += [Turn(first * angle, radius, 1.5), Straight(float(rng.uniform(0.0, 3.0))),
                         Turn(-first * angle, radius, 1.5), Straight(float(rng.uniform(6.0, 20.0)))]
        segments.append(corner)
    return segments


def _closing_straights(segments: list[Straight | Turn]) -> tuple[int, int]:
    """Two straights about 90° apart in heading, the pair best suited to close the loop."""
    heading = np.cumsum([p.angle if isinstance(p, Turn) else 0.0 for p in segments])
    straights = [i for i, p in enumerate(segments) if isinstance(p, Straight) and p.length >= 6.0]
    best, pair = -1.0, (straights[0], straights[-1])
    for a in straights:
        for b in straights:
            if b <= a:
                continue
            score = abs(math.sin(heading[b] - heading[a]))
            if score > best:
                best, pair = score, (a, b)
    return pair


def _widths(rng: np.random.Generator, xy: np.ndarray, curvature: np.ndarray) -> np.ndarray:
    """Total width along the centerline [m], (K,): smooth changes, narrowed where the line is tight."""
    n = len(xy)
    seg = np.linalg.norm(np.diff(np.vstack([xy, xy[:1]]), axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
    length = float(seg.sum())
    n_knots = max(int(length // 40.0), 4)
    knots = np.linspace(0.0, length, n_knots, endpoint=False)
    values = rng.uniform(*WIDTH_RANGE, n_knots)
    # Periodic raised-cosine interpolation between knots.
    ext_k = np.concatenate([knots - length, knots, knots + length])
    ext_v = np.tile(values, 3)
    idx = np.searchsorted(ext_k, s, side="right") - 1
    t = (s - ext_k[idx]) / (ext_k[idx + 1] - ext_k[idx])
    w = ext_v[idx] + (ext_v[idx + 1] - ext_v[idx]) * 0.5 * (1.0 - np.cos(math.pi * t))
    # Keep each boundary clear of folding over: half width < 0.8 R.
    radius = 1.0 / np.maximum(np.abs(curvature), 1e-9)
    return cast("np.ndarray", np.clip(np.minimum(w, 1.6 * radius), WIDTH_RANGE[0], WIDTH_RANGE[1])[:n])


def generate_circuit(seed: int, *, max_attempts: int = 200) -> Track:
    """A circuit layout at 1:10, deterministic for a given seed (see the module docstring).

    Parameters
    ----------
    seed
        Seed of :func:`numpy.random.default_rng`.
    max_attempts
        Number of draws before giving up.

    Returns
    -------
    Track
        Named ``circuit_<seed>``, source ``"generated:circuit:seed=<seed>"``,
        :data:`LENGTH_RANGE` long, counter-clockwise, starting on a straight.

    Raises
    ------
    TrackError
        No valid layout within ``max_attempts`` draws.
    """
    check_value(max_attempts, Integer(1), "generate: max_attempts", error=TrackError)
    rng = np.random.default_rng(seed)
    for _ in range(max_attempts):
        try:
            segments = _draw_segments(rng)
            pts = centerline_from_segments(segments, spacing=0.5, close_with=_closing_straights(segments))
        except ValueError:
            continue
        length = float(np.sum(np.linalg.norm(np.diff(np.vstack([pts, pts[:1]]), axis=0), axis=1)))
        if not LENGTH_RANGE[0] <= length <= LENGTH_RANGE[1]:
            continue
        try:
            rough = Track.from_arrays(f"circuit_{seed}", pts, 0.5, 0.5, source="draft")
            c = rough.centerline
            s_pts = np.interp(np.arange(len(pts)), [0, len(pts)], [0.0, c.length])
            width = _widths(rng, pts, c.curvature(s_pts))
            track = Track.from_arrays(
                f"circuit_{seed}", pts, 0.5 * width, 0.5 * width,
                source=f"generated:circuit:seed={seed}",
                description=f"generated circuit at 1:10, seed {seed}: {length:.0f} m",
            )
        except TrackError:
            continue
        return track
    raise TrackError(f"generate: no valid circuit for seed {seed} in {max_attempts} attempts")


def circuit_suite(seeds: tuple[int, ...] = SUITE_SEEDS) -> list[Track]:
    """The development suite: one :func:`generate_circuit` per seed."""
    return [generate_circuit(seed) for seed in seeds]
